"""The denoising benchmark behind ``dmt22 denoise-bench`` (docs/design.md, Denoising benchmark).

Every method is scored the same way on the same data.

Inputs are a synthetic corpus folder or a dmt22 ``.npz`` with an ``origin`` column (ground
truth from the origins), or any other event file (a real recording: leak and shot noise are
injected and labelled, DND21's protocol, and its MESR is measured without labels). For each
labelled case and method: the ROC curve and AUC over the method's main parameter, the scores
at the default parameters (TPR, TNR, precision, BR, SNR dB), the MESR of the kept events, and
the throughput of ``keep_mask`` on one thread. dv-processing's BackgroundActivityNoiseFilter
joins as ``dv-ba`` when dv-processing is installed.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, io
from dmt22._atomic import atomic_files, atomic_text
from dmt22._paths import each_once, load_npy, open_input
from dmt22._progress import Progress
from dmt22._schema import check_corpus_manifest, has_manifest
from dmt22.denoise import metrics
from dmt22.errors import BadEventsError, Dmt22Error, utf8_name
from dmt22.events import Events
from dmt22.filters import baselines
from dmt22.filters.chain import keep_mask
from dmt22.io.npz import read_npz
from dmt22.io.reader import ReadOptions
from dmt22.synth import inject

#: dv-processing's BackgroundActivityNoiseFilter: its parameter and sweep (us).
DV_SWEEP = [30, 100, 300, 1000, 2000, 3000, 10_000, 30_000, 100_000]
DV_DEFAULT_US = 2000


@dataclass(frozen=True)
class Variant:
    """One method with fixed options; `name` is how tables and plots call it."""

    name: str
    method: str
    params: dict[str, Any] = field(default_factory=dict)


def dv_available() -> bool:
    """Say whether dv-processing can be imported."""
    try:
        import dv_processing  # noqa: F401
    except ImportError:
        return False
    return True


def variants(methods: Sequence[str], subsamples: Sequence[int]) -> list[Variant]:
    """List the variants of `methods` ("chain" once per subsample; "dv-ba" when installed)."""
    out: list[Variant] = []
    _args.distinct(subsamples, "subsamples")
    for m in _args.distinct(methods, "methods"):
        if m == "chain":
            out += [Variant(f"chain s={s}", "chain", {"subsample": s}) for s in subsamples]
        elif m == "dv-ba":
            if not dv_available():
                raise ImportError("method dv-ba needs dv-processing: pip install 'dmt22[bench]'")
            out.append(Variant("dv-ba", "dv-ba"))
        else:
            baselines.check_method(m)
            out.append(Variant(m, m))
    if not out:
        raise Dmt22Error("no methods to run")
    return out


@dataclass
class Case:
    """One recording to score: `origin` per event (None: label-free, MESR only)."""

    name: str
    dataset: str
    events: Events
    origin: npt.NDArray[np.uint8] | None


def _npz_origin(path: Path) -> npt.NDArray[np.uint8] | None:
    if io.detect_format(path) != "npz":
        return None
    with open_input(path) as f:
        data = read_npz(path, file=f)
    return np.asarray(data["origin"], dtype=np.uint8) if "origin" in data else None


def _corpus_files(root: Path) -> list[tuple[str, Path, Path | None]]:
    """(id, events path, origin path or None for an npz column) of a corpus's recordings."""
    if not has_manifest(root):
        raise Dmt22Error(f"{root}: a folder input must be a synthetic corpus (no corpus.json)")
    out = []
    # the manifest's paths are checked to stay inside the corpus, as discover() checks them
    for r in check_corpus_manifest(root):
        name = str(r["path"].relative_to(root).with_suffix(""))
        out.append((name, r["path"], r.get("origin")))
    return out


def plan(inputs: Sequence[str | os.PathLike[str]]) -> list[tuple[str, Path, Path | None, bool]]:
    """(name, path, origin path, labelled) of every recording named by `inputs`."""
    items: list[tuple[str, Path, Path | None, bool]] = []
    for raw in inputs:
        path = Path(raw)
        if path.is_dir():
            items += [(n, p, o, True) for n, p, o in _corpus_files(path)]
        elif not path.exists():
            raise FileNotFoundError(f"{path}: no such file or folder")
        else:
            items.append((path.stem, path, None, _npz_origin(path) is not None))
    if not items:
        raise Dmt22Error("no inputs")
    each_once([p for _, p, _, _ in items], "recording")  # else scored and counted twice
    # two files of one name (dA/x.npz, dB/x.npz) are told apart by their paths
    names = [n for n, *_ in items]
    return [(str(p) if names.count(n) > 1 else n, p, o, lab) for n, p, o, lab in items]


def cases(
    item: tuple[str, Path, Path | None, bool],
    *,
    leak_hz: float,
    shot_hz: Sequence[float],
    seed: int,
    read: ReadOptions | None = None,
) -> Iterator[Case]:
    """Yield the cases of one input.

    A labelled input is one case; a real one is itself unlabelled plus one injected case per
    shot-noise rate (leak at `leak_hz` on top; rates in Hz per pixel).
    """
    name, path, origin_path, labelled = item
    events = io.read(path, **(read or {}))
    if labelled:
        origin = load_npy(origin_path) if origin_path is not None else _npz_origin(path)
        if origin is None or len(origin) != len(events):
            raise Dmt22Error(f"{path}: the origin column does not match the events")
        yield Case(name, "synthetic", events, np.asarray(origin, dtype=np.uint8))
        return
    yield Case(name, "real, no labels", events, None)
    for k, shot in enumerate(shot_hz):
        inj = inject.inject_noise(events, leak_hz=leak_hz, shot_hz=shot, seed=seed + k)
        yield Case(
            f"{name} +noise {shot:g} Hz",
            f"real + {leak_hz:g} Hz leak + {shot:g} Hz shot",
            inj.events,
            inj.origin,
        )


def _dv_mask(ev: Events, duration_us: int, store: Any = None) -> npt.NDArray[np.bool_]:
    """Run dv-processing's BackgroundActivityNoiseFilter as a keep mask.

    Kept events are matched back to the input by (t, x, y, p).
    """
    import datetime

    import dv_processing as dv

    f = dv.noise.BackgroundActivityNoiseFilter(
        (ev.width, ev.height),
        backgroundActivityDuration=datetime.timedelta(microseconds=duration_us),
    )
    f.accept(store if store is not None else dv_store(ev))
    kept = f.generateEvents().numpy()
    return _match(ev, kept["timestamp"], kept["x"], kept["y"], kept["polarity"])


def dv_store(ev: Events) -> Any:
    """Copy the events into a dv-processing EventStore."""
    import dv_processing as dv

    s = dv.EventStore()
    rows = zip(ev.x.tolist(), ev.y.tolist(), ev.t.tolist(), ev.p.tolist(), strict=True)
    for i, (xi, yi, ti, pi) in enumerate(rows):
        try:
            s.push_back(ti, xi, yi, pi)
        except (IndexError, ValueError, TypeError, OverflowError) as e:
            # dv-processing has rules of its own (its store refuses some times dmt22 takes)
            raise BadEventsError(
                f"dv-processing (the dv-ba variant) refused event {i} (t = {ti} us; it refuses "
                f"negative times): {e}",
                column="t",
                index=i,
            ) from None
    return s


def _key(t: Any, x: Any, y: Any, p: Any, width: int, height: int) -> npt.NDArray[np.int64]:
    pix = np.asarray(y, np.int64) * width + np.asarray(x, np.int64)
    return (np.asarray(t, np.int64) * (width * height) + pix) * 2 + np.asarray(p, np.int64)


def _match(ev: Events, t: Any, x: Any, y: Any, p: Any) -> npt.NDArray[np.bool_]:
    """Mask of the input events equal to the given kept ones (a multiset match)."""
    keys = _key(ev.t, ev.x, ev.y, ev.p, ev.width, ev.height)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    want = np.sort(_key(t, x, y, p, ev.width, ev.height), kind="stable")
    rank = np.arange(len(want)) - np.searchsorted(want, want, side="left")
    pos = np.searchsorted(sorted_keys, want, side="left") + rank
    if len(pos) and (pos.max() >= len(keys) or np.any(sorted_keys[pos] != want)):
        raise RuntimeError("dv-processing returned events that are not in the input")
    mask = np.zeros(len(ev), dtype=np.bool_)
    mask[order[pos]] = True
    return mask


class _Runner:
    """Keep masks of one variant on one case: at the default, over the sweep, timed."""

    def __init__(self, variant: Variant, ev: Events) -> None:
        self.v, self.ev = variant, ev
        self._store: Any = dv_store(ev) if variant.method == "dv-ba" else None

    def mask(self, value: int | None = None) -> npt.NDArray[np.bool_]:
        if self.v.method == "dv-ba":
            return _dv_mask(self.ev, DV_DEFAULT_US if value is None else value, self._store)
        params = dict(self.v.params)
        if value is not None:
            params[metrics.MAIN_PARAMETER[self.v.method]] = value
        return keep_mask(self.ev, method=self.v.method, threads=1, **params)

    def sweep(self) -> tuple[str, list[int]]:
        if self.v.method == "dv-ba":
            return "backgroundActivityDuration_us", DV_SWEEP
        return metrics.MAIN_PARAMETER[self.v.method], metrics.SWEEPS[self.v.method]

    def throughput(self, repeats: int = 3) -> float:
        """Median events per second of one default call (dv-ba: filter only, store built)."""
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            self.mask()
            times.append(time.perf_counter() - start)
        return len(self.ev) / max(statistics.median(times), 1e-9)


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def run(
    inputs: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    methods: Sequence[str] = ("chain", "stcf", "baf", "dwf"),
    subsamples: Sequence[int] = (2, 4),
    leak_hz: float = 0.2,
    shot_hz: Sequence[float] = (0.1, 1.0, 5.0),
    seed: int = 0,
    packet_events: int = 30_000,
    figures: bool = True,
    progress: bool = True,
    read: ReadOptions | None = None,
) -> dict[str, Any]:
    """Score every variant on every case; write results.json, report.md and figures to `out`.

    The outputs are written all or none (:func:`dmt22._atomic.atomic_files`, the report last):
    a failure leaves `out` as it was, never new results beside an old report.

    `read` is how each input file is read (:class:`dmt22.io.ReadOptions`: ``chip``, ``width``,
    ``height``, ``stream``).

    Returns the results (as written to results.json).
    """
    vs = variants(methods, subsamples)
    _args.distinct(shot_hz, "shot_hz")
    items = plan(inputs)
    for name, hz in (("leak_hz", leak_hz), *((f"shot_hz {s}", s) for s in shot_hz)):
        if not math.isfinite(hz) or hz < 0:
            raise Dmt22Error(f"{name} must be finite and >= 0 Hz per pixel, got {hz}")
    outdir = Path(utf8_name(out))
    rows: list[dict[str, Any]] = []
    n_real = sum(not labelled for *_, labelled in items)
    total = (len(items) - n_real + n_real * (1 + len(shot_hz))) * len(vs)
    with Progress(total, "denoise-bench", enabled=progress) as bar:
        for item in items:
            for case in cases(item, leak_hz=leak_hz, shot_hz=shot_hz, seed=seed, read=read):
                truth = None
                if case.origin is not None:
                    truth = metrics.mesr(case.events[case.origin == 0], packet_events)
                raw = metrics.mesr(case.events, packet_events)
                for v in vs:
                    rows.append(_score(v, case, raw, truth, packet_events))
                    bar.update(1, text=f"{case.name} {v.name}")
    results = {
        "config": {
            "inputs": [str(i) for i in inputs],
            "methods": [{"name": v.name, "method": v.method, "params": v.params} for v in vs],
            "defaults": {
                v.name: (
                    {"backgroundActivityDuration_us": DV_DEFAULT_US}
                    if v.method == "dv-ba"
                    else _defaults(v)
                )
                for v in vs
            },
            "leak_hz": leak_hz,
            "shot_hz": list(shot_hz),
            "seed": seed,
            "packet_events": packet_events,
        },
        "cases": rows,
        "summary": summarise(rows),
    }
    # all the outputs or none: made in a private folder, placed together, the report last
    text = report(results, figures=figures)
    outdir.mkdir(parents=True, exist_ok=True)
    with atomic_files(outdir, last=("report.md",)) as stage:
        atomic_text(
            stage / "results.json", json.dumps(results, indent=1, allow_nan=False, default=str)
        )
        if figures:
            from dmt22.denoise import plots as plots_denoise

            plots_denoise.roc_all(rows, stage / "roc.png")
            plots_denoise.mesr_bars(rows, stage / "mesr.png")
            plots_denoise.throughput_bars(rows, stage / "throughput.png")
        atomic_text(stage / "report.md", text)
    return results


def _defaults(v: Variant) -> dict[str, Any]:
    if v.method == "chain":
        return {"subsample": 4, "dt_ba_us": 1500, "dt_refr_us": 10, **v.params}
    return {k: val for k, val in baselines.config(v.method, v.params).items() if k != "method"}


def _score(
    v: Variant, case: Case, raw: float, truth: float | None, packet_events: int
) -> dict[str, Any]:
    runner = _Runner(v, case.events)
    mask = runner.mask()
    row: dict[str, Any] = {
        "case": case.name,
        "dataset": case.dataset,
        "variant": v.name,
        "events": len(case.events),
        "kept": int(np.count_nonzero(mask)),
        "mesr_raw": _finite(raw),
        "mesr_truth": None if truth is None else _finite(truth),
        "mesr_kept": _finite(metrics.mesr(case.events[mask], packet_events)),
        "throughput_ev_s": runner.throughput(),
    }
    if case.origin is not None:
        row["scores"] = {
            k: _finite(x) for k, x in metrics.scores(mask, case.origin).to_dict().items()
        }
        name, values = runner.sweep()
        sweep = [metrics.scores(runner.mask(val), case.origin) for val in values]
        fpr = [s.fpr for s in sweep]
        tpr = [s.tpr for s in sweep]
        row["roc"] = {
            "parameter": name,
            "values": values,
            "fpr": [_finite(x) for x in fpr],
            "tpr": [_finite(x) for x in tpr],
            "auc": _finite(metrics.auc(fpr, tpr)),
        }
    return row


def _mean(xs: Sequence[float | None]) -> float | None:
    vals = [x for x in xs if x is not None]
    return float(np.mean(vals)) if vals else None


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per dataset and variant: means over cases of AUC, scores and MESR; median throughput."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["dataset"], r["variant"]), []).append(r)
    out = []
    for (dataset, variant), rs in groups.items():
        s: dict[str, Any] = {"dataset": dataset, "variant": variant, "cases": len(rs)}
        if "roc" in rs[0]:
            s["auc"] = _mean([r["roc"]["auc"] for r in rs])
            for k in metrics.Scores.RATES:
                s[k] = _mean([r["scores"][k] for r in rs])
        s["mesr_kept"] = _mean([r["mesr_kept"] for r in rs])
        s["mesr_raw"] = _mean([r["mesr_raw"] for r in rs])
        s["kept_percent"] = (
            100.0 * sum(r["kept"] for r in rs) / max(sum(r["events"] for r in rs), 1)
        )
        s["throughput_mev_s"] = statistics.median(r["throughput_ev_s"] for r in rs) / 1e6
        out.append(s)
    return out


def _f(v: Any, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def report(results: dict[str, Any], *, figures: bool = True) -> str:
    """Write the markdown report of :func:`run`'s results."""
    cfg = results["config"]
    lines = [
        "# Denoising benchmark",
        "",
        f"Inputs: {', '.join(cfg['inputs'])}. Real recordings get {cfg['leak_hz']:g} Hz/pixel "
        f"leak plus shot noise at {', '.join(f'{s:g}' for s in cfg['shot_hz'])} Hz/pixel "
        f"(seed {cfg['seed']}), labelled. MESR over packets of {cfg['packet_events']:,} events.",
        "",
        "Defaults of each method (the scores and MESR columns; AUC sweeps the main parameter):",
        "",
    ]
    lines += [f"- {name}: {json.dumps(d)}" for name, d in cfg["defaults"].items()]
    by_dataset: dict[str, list[dict[str, Any]]] = {}
    for s in results["summary"]:
        by_dataset.setdefault(s["dataset"], []).append(s)
    for dataset, ss in by_dataset.items():
        lines += ["", f"## {dataset} ({ss[0]['cases']} recordings)", ""]
        if "auc" in ss[0]:
            lines += [
                "| method | AUC | TPR | TNR | precision | BR | SNR dB | kept % | MESR kept "
                "(truth) | M ev/s |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            truth = _mean([r["mesr_truth"] for r in results["cases"] if r["dataset"] == dataset])
            for s in ss:
                lines.append(
                    f"| {s['variant']} | {_f(s['auc'])} | {_f(s['tpr'])} | {_f(s['tnr'])} | "
                    f"{_f(s['precision'])} | {_f(s['br'])} | {_f(s['snr_db'], '.1f')} | "
                    f"{s['kept_percent']:.1f} | {_f(s['mesr_kept'])} ({_f(truth)}) | "
                    f"{s['throughput_mev_s']:.0f} |"
                )
        else:
            lines += [
                "| method | kept % | MESR raw | MESR kept | M ev/s |",
                "|---|---|---|---|---|",
            ]
            for s in ss:
                lines.append(
                    f"| {s['variant']} | {s['kept_percent']:.1f} | {_f(s['mesr_raw'])} | "
                    f"{_f(s['mesr_kept'])} | {s['throughput_mev_s']:.0f} |"
                )
    lines += [
        "",
        "TPR: signal kept; TNR: noise removed; BR: harmonic mean of TPR and precision; SNR: "
        "10 log10(TP/FP). MESR (E-MLB): higher means more structure; 'truth' is the MESR of "
        "the labelled signal alone. Throughput: keep_mask on one thread, median of 3 calls "
        "(dv-ba: the filter call only, the EventStore built beforehand).",
    ]
    if figures:
        lines += [
            "",
            "![ROC](roc.png)",
            "",
            "![MESR](mesr.png)",
            "",
            "![throughput](throughput.png)",
        ]
    return "\n".join(lines) + "\n"
