"""A mutation run of the analysis code: does a realistic bug make a test fail?

Each mutant is one textual change (file, old text, new text) to the package's Python source:
a likely wrong neighbour of the right formula (a flipped sign, swapped axes, the sample std for
the population std, an off-by-one window, a refusal removed). They are applied one at a time;
for each, the topic's tests run, and the mutant is *killed* when they fail. The source is
restored after every mutant, also on Ctrl-C or SIGTERM. Needs the package built (``maturin
develop``) and the test dependencies; the core is not rebuilt, since only Python is mutated.

    python benches/mutate.py                 # every mutant; a table on stdout
    python benches/mutate.py --list          # the mutants, not run
    python benches/mutate.py --only auc      # the mutants whose name contains "auc"
    python benches/mutate.py --markdown docs/mutation-results.md

A documented command, not a CI step (about ten minutes on two cores). The result and the
equivalent mutants are in docs/mutation.md.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

ROOT = Path(__file__).resolve().parent.parent
PKG = "python/dmt22/"

# the tests each topic runs: the topic's test folder, or its fast files where the folder also
# trains models (tests/learn, tests/run); slow-marked tests are left out
DENOISE = ["tests/denoise"]
SYNTH = ["tests/synth"]
EVALUATE = ["tests/learn/test_values.py", "tests/learn/test_table.py", "tests/learn/test_corpus.py"]
DATA = ["tests/learn/test_normalisation.py", "tests/learn/test_data.py"]
PIPELINE = ["tests/features/test_pipeline_values.py", "tests/learn/test_corpus.py"]
LIVE = ["tests/run/test_live_values.py", "tests/run/test_live_bounds.py"]
NPZ = ["tests/test_hostile.py", "-k", "npz"]


@dataclass(frozen=True)
class Mutant:
    """One change: `old` (found exactly once in `file`) replaced by `new`."""

    name: str
    file: str
    old: str
    new: str
    tests: list[str]
    #: Why the change cannot be seen (an equivalent mutant), when it cannot.
    equivalent: str = ""


M = Mutant
MUTANTS = [
    # ---- denoise/metrics: the scores of a keep mask (docs/design.md, Denoising benchmark)
    M("snr-sign", "denoise/metrics.py", "log10(self.tp / self.fp)", "log10(self.fp / self.tp)",
      DENOISE),
    M("auc-by-tpr", "denoise/metrics.py", "np.lexsort((r, f))", "np.lexsort((f, r))", DENOISE),
    M("auc-unsorted", "denoise/metrics.py", "order = np.lexsort((r, f))",
      "order = np.arange(len(f))", DENOISE),
    M("auc-ties-downward", "denoise/metrics.py", "np.lexsort((r, f))", "np.lexsort((-r, f))",
      DENOISE),
    M("br-arithmetic-mean", "denoise/metrics.py", "2 * r * p / (r + p)", "(r + p) / 2", DENOISE),
    M("tnr-over-fn", "denoise/metrics.py", "self.tn / (self.tn + self.fp) if",
      "self.tn / (self.tn + self.fn) if", DENOISE),
    M("precision-is-recall", "denoise/metrics.py", "self.tp / (self.tp + self.fp) if",
      "self.tp / (self.tp + self.fn) if", DENOISE),
    M("fpr-from-tpr", "denoise/metrics.py", "return 1.0 - self.tnr", "return 1.0 - self.tpr",
      DENOISE),
    M("tn-minus-tp", "denoise/metrics.py", "tn=len(keep) - n_sig - fp", "tn=len(keep) - n_sig - tp",
      DENOISE),
    M("leak-counts-as-signal", "denoise/metrics.py", "np.asarray(arr == 0, dtype=np.bool_)",
      "np.asarray(arr <= 1, dtype=np.bool_)", DENOISE),
    # ---- denoise/scoring: per-origin scores
    M("origin-range-off-by-one", "denoise/scoring.py", "arr.max() >= len(ORIGINS)",
      "arr.max() > len(ORIGINS)", DENOISE),
    M("origin-range-unchecked", "denoise/scoring.py", "    origin = _origin(mask.shape, origin)\n",
      "", DENOISE),
    M("per-origin-inverted", "denoise/scoring.py", "(k / n if code == 0 else 1 - k / n)",
      "(1 - k / n if code == 0 else k / n)", DENOISE),
    # ---- synth/inject: DND21's noise injection
    M("leak-on-inverted", "synth/inject.py", "leak_on_fraction=leak_on_fraction,",
      "leak_on_fraction=1 - leak_on_fraction,", SYNTH),
    M("shot-per-square-sensor", "synth/inject.py", "shot_hz * ev.width * ev.height",
      "shot_hz * ev.width * ev.width", SYNTH),
    M("noise-half-span", "synth/inject.py", "duration_us=t1 - t0 + 1,",
      "duration_us=(t1 - t0 + 1) // 2,", SYNTH),
    M("noise-not-shifted", "synth/inject.py", 'nt = noise["t"] + t0', 'nt = noise["t"]', SYNTH),
    # ---- learn/evaluate and learn/table
    M("macro-f1-present-only", "learn/evaluate.py",
      "vals = [v for v in self.f1 if not math.isnan(v)]",
      "vals = [v for v, n in zip(self.f1, self.support, strict=True) if n > 0]", EVALUATE),
    M("f1-nan-when-absent", "learn/evaluate.py", "np.where((pred_n == 0) & (true_n == 0),",
      "np.where((true_n == 0),", EVALUATE),
    M("confusion-transposed", "learn/evaluate.py", "np.bincount(t * k + p,",
      "np.bincount(p * k + t,", EVALUATE),
    M("accuracy-over-all-steps", "learn/evaluate.py", "tp.sum() / max(len(t), 1)",
      "tp.sum() / max(len(keep), 1)", EVALUATE),
    M("run-sample-std", "learn/evaluate.py", '"accuracy_std": float(acc.std()),',
      '"accuracy_std": float(acc.std(ddof=1)),', EVALUATE),
    M("run-macro-f1-sample-std", "learn/evaluate.py", '"macro_f1_std": float(np.nanstd(mf1)),',
      '"macro_f1_std": float(np.nanstd(mf1, ddof=1)),', EVALUATE),
    M("table-sample-std", "learn/table.py", "float(acc.std()),", "float(acc.std(ddof=1)),",
      EVALUATE),
    M("table-macro-f1-sample-std", "learn/table.py", "float(np.nanstd(mf1)),",
      "float(np.nanstd(mf1, ddof=1)),", EVALUATE),
    # ---- learn/corpus.folds: the protocols
    M("random-repeats-equal", "learn/corpus.py", "np.random.default_rng([seed, k, 3])",
      "np.random.default_rng([seed, 0, 3])", EVALUATE),
    M("val-split-ignores-fold", "learn/corpus.py", "np.random.default_rng([seed, k, 7])",
      "np.random.default_rng([seed, 0, 7])", EVALUATE),
    M("random-test-20-percent", "learn/corpus.py", "_split(ids, 0.15,", "_split(ids, 0.2,",
      EVALUATE),
    M("held-out-floored", "learn/corpus.py", "max(1, round(fraction * len(ids)))",
      "max(1, int(fraction * len(ids)))", EVALUATE),
    M("loso-tests-left-hand", "learn/corpus.py", "test = [r.id for r in right if r.subject == k]",
      "test = [r.id for r in recordings if r.subject == k]", EVALUATE),
    M("s5-trains-on-left-hand", "learn/corpus.py",
      "train = [r.id for r in right if r.subject != last]",
      "train = [r.id for r in recordings if r.subject != last]", EVALUATE),
    # ---- learn/data: normalisation and windows
    M("normalise-on-own-split", "learn/data.py", 'fold_sources(chosen, "train", steps, cfg.mirror)',
      "fold_sources(chosen, split, steps, cfg.mirror)", DATA),
    M("feature-sample-std", "learn/data.py", "x.std(axis=0)", "x.std(axis=0, ddof=1)", DATA),
    M("grey-variance-for-std", "learn/data.py", "max(var**0.5, 1e-3)", "max(var, 1e-3)", DATA),
    M("windows-times-std", "learn/data.py", "x[:n] /= self._std\n", "x[:n] *= self._std\n", DATA),
    M("tile-empty-last-window", "learn/data.py", "if starts[-1] + length < n:",
      "if starts[-1] + length <= n:", DATA),
    # ---- features/pipeline: crop and normalisation
    M("crop-shape-swapped", "features/pipeline.py",
      "w, h = self.tbr_crop or (self.width, self.height)",
      "h, w = self.tbr_crop or (self.height, self.width)", PIPELINE),
    M("core-crop-swapped", "features/pipeline.py",
      'tbr_crop=p.tbr_crop if p.kind == "tbr" else None,',
      'tbr_crop=p.tbr_crop[::-1] if p.kind == "tbr" and p.tbr_crop else None,', PIPELINE),
    M("crop-frames-swapped", "features/accumulators.py", "tw, th = size", "th, tw = size",
      PIPELINE),
    M("normalise-minus-after", "features/pipeline.py", '(x - mean) / std if self.kind == "roi"',
      'x / std - mean if self.kind == "roi"', PIPELINE),
    # ---- run/live: the bounded queue and the live loop
    M("overflow-counts-incoming", "run/live.py", "self._overflow_events += dropped",
      "self._overflow_events += n", LIVE),
    M("queue-bound-inclusive", "run/live.py", "self._queued_events + n > self._max_events",
      "self._queued_events + n >= self._max_events", LIVE),
    M("last-label-never-set", "run/live.py", "                last_label = name\n",
      "                pass\n", LIVE),
    M("latency-of-the-flush", "run/live.py",
      "        if received is not None:\n            summary.latencies.add(latency)",
      "        summary.latencies.add(latency)", LIVE),
    # ---- run/infer: the classifier stream's windows
    M("window-one-short", "run/infer.py", "np.maximum(0, ends - self.context_steps)",
      "np.maximum(0, ends - self.context_steps + 1)", LIVE),
    M("lookahead-one-short", "run/infer.py", "np.minimum(steps + 1 + self.lookahead_steps, total)",
      "np.minimum(steps + self.lookahead_steps, total)", LIVE),
    M("drop-every-decided-step", "run/infer.py",
      "keep = max(0, self._decided - self.context_steps)",
      "keep = max(0, self._decided)", LIVE),
    M("keep-one-step-less", "run/infer.py", "keep = max(0, self._decided - self.context_steps)",
      "keep = max(0, self._decided - self.context_steps + 1)", LIVE,
      equivalent="every later window starts at or after decided + 1 + lookahead - context_steps, "
      "so the step at decided - context_steps is never read again"),
    # ---- io/npz: the checked reader's refusals
    M("npz-object-unchecked", "io/npz.py", "if dtype.hasobject:", "if False:", NPZ),
    M("npz-any-version-as-1", "io/npz.py", "if version == (1, 0):", "if version != (2, 0):", NPZ),
    M("npz-members-unbounded", "io/npz.py", "if len(infos) > MAX_MEMBERS:",
      "if len(infos) > MAX_MEMBERS + 1:", NPZ),
]  # fmt: skip


def _run_tests(tests: list[str], timeout_s: float) -> tuple[bool, str]:
    """Run pytest on `tests`; return (failed, the last line of its output)."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow"]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    try:
        proc = subprocess.run(
            [*cmd, *tests],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env=env,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return True, f"timed out after {timeout_s:g} s"
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    return proc.returncode != 0, lines[-1] if lines else proc.stderr[-200:]


class _Applied:
    """A mutant written into its file; the original text and times come back on exit."""

    def __init__(self, m: Mutant) -> None:
        self.path = ROOT / PKG / m.file
        self.original = self.path.read_text()
        count = self.original.count(m.old)
        if count != 1:
            raise SystemExit(f"mutant {m.name}: its text occurs {count} times in {m.file}")
        self.stat = self.path.stat()
        self.mutated = self.original.replace(m.old, m.new)

    def __enter__(self) -> _Applied:
        self.path.write_text(self.mutated)
        return self

    def __exit__(self, *exc: object) -> None:
        self.path.write_text(self.original)
        # the original's times, so cached bytecode of the original stays valid
        os.utime(self.path, ns=(self.stat.st_atime_ns, self.stat.st_mtime_ns))


def _sigterm(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the mutants; print a table; return 1 when a mutant that is not equivalent survived."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    ap.add_argument("--only", default="", help="run the mutants whose name contains this")
    ap.add_argument("--timeout", type=float, default=300, help="seconds per mutant's tests")
    ap.add_argument("--markdown", type=Path, help="also write the table to this file")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if args.only in m.name]
    if args.list:
        for m in chosen:
            print(f"{m.name:28} {m.file:26} {' '.join(m.tests)}")
        return 0
    signal.signal(signal.SIGTERM, _sigterm)
    rows: list[tuple[Mutant, str, str, float]] = []
    try:
        for m in chosen:
            start = time.perf_counter()
            with _Applied(m):
                failed, last = _run_tests(m.tests, args.timeout)
            verdict = "killed" if failed else ("equivalent" if m.equivalent else "SURVIVED")
            rows.append((m, verdict, last, time.perf_counter() - start))
            print(f"{verdict:10} {m.name:28} {time.perf_counter() - start:6.1f} s  {last}",
                  flush=True)  # fmt: skip
    except KeyboardInterrupt:
        print("interrupted; the source is restored", file=sys.stderr)
        return 130
    killed = sum(v == "killed" for _, v, _, _ in rows)
    equivalent = sum(v == "equivalent" for _, v, _, _ in rows)
    scored = len(rows) - equivalent
    score = 100 * killed / scored if scored else 100.0
    summary = (
        f"{len(rows)} mutants, {killed} killed, {equivalent} equivalent, "
        f"{scored - killed} survived: score {score:.1f} % of the {scored} non-equivalent"
    )
    print(summary)
    if args.markdown is not None:
        lines = ["| mutant | module | tests | result |", "|---|---|---|---|"]
        for m, verdict, _, _ in rows:
            note = f" ({m.equivalent})" if m.equivalent else ""
            tests = " ".join(t for t in m.tests if t.startswith("tests/"))
            lines.append(f"| `{m.name}` | `{m.file}` | {tests} | {verdict}{note} |")
        args.markdown.write_text("\n".join([*lines, "", summary, ""]))
    return 0 if killed == scored else 1


if __name__ == "__main__":
    sys.exit(main())
