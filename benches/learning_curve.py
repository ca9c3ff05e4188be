"""Fine-tuning on a new bench against training from scratch: the learning curve.

    python benches/learning_curve.py CORPUS --bench subject4/right --k 1,2,4 --seeds 0,1,2
    python benches/learning_curve.py /tmp/heldout --bench 1 --setup right

For each k and seed: k labelled recordings of the bench (drawn by the seed) train two models
for the same epochs, one fine-tuned from the built-in model (``--init``, default
builtin:rn-roi) and one from scratch with the same configuration otherwise (the built-in
model's recipe: features, augmentation, hidden size); both are scored on the bench's other
recordings (per-step accuracy). A bench is a corpus.json ``bench`` of a recording, else its
subject and setup. Prints a Markdown table; ``--json OUT`` writes the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from dmt22 import io
from dmt22.labels import read_labels, step_labels
from dmt22.learn.builtin import RECIPES
from dmt22.learn.corpus import Recording, discover
from dmt22.learn.export import fold_checkpoint
from dmt22.learn.train import Trainer, load_model, predict
from transfer import benches_of


def subset(root: Path, recordings: list[Recording], out: Path) -> Path:
    """A corpus folder at `out` holding only `recordings` of `root` (hard links, else copies)."""
    for rec in recordings:
        for src in (rec.path, rec.labels):
            dst = out / src.relative_to(root)
            dst.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(src, dst)
            except OSError:
                shutil.copyfile(src, dst)
    manifest = root / "corpus.json"
    if manifest.is_file():  # the same manifest, listing only these recordings
        info = json.loads(manifest.read_text())
        wanted = {r.path.relative_to(root).as_posix() for r in recordings}
        info["recordings"] = [e for e in info["recordings"] if e.get("path") in wanted]
        (out / "corpus.json").write_text(json.dumps(info))
    return out


_STEPS: dict[tuple[str, str], tuple[Any, Any]] = {}


def accuracy(run: Path, tests: list[Recording]) -> float:
    """Per-step accuracy of a run's best model on `tests`."""
    model, pipe, _ = load_model(fold_checkpoint(run))
    right = total = 0
    for rec in tests:
        key = (pipe.cache_key(), str(rec.path))
        if key not in _STEPS:  # the same recordings are scored again and again
            times, feats = pipe.steps(io.read(rec.path))
            _STEPS[key] = feats, step_labels(times, pipe.step_us, read_labels(rec.labels))
        feats, truth = _STEPS[key]
        got = predict(model, feats, pipe).argmax(-1)
        mask = truth >= 0
        right += int((got[mask] == truth[mask]).sum())
        total += int(mask.sum())
    return right / max(total, 1)


def main(argv: list[str] | None = None) -> int:
    """Run the learning curve; see the module docs."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("corpus", type=Path)
    ap.add_argument("--bench", required=True, help="the new bench (see the module docs)")
    ap.add_argument("--setup", help="only this setup's recordings of the bench (right, left)")
    ap.add_argument("--init", default="builtin:rn-roi", help="the model to fine-tune")
    ap.add_argument("--k", default="1,2,4", help="labelled recordings, comma-separated")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path, metavar="OUT")
    args = ap.parse_args(argv)
    names = benches_of(args.corpus)
    recs = [
        r
        for r in discover(args.corpus)
        if names.get(r.id, f"subject{r.subject}/{r.setup}") == args.bench
        and args.setup in (None, r.setup)
    ]
    if len(recs) < 2:
        ap.error(f"bench {args.bench!r} has {len(recs)} recordings; need at least 2")
    base = dataclasses.replace(RECIPES["rn-roi"].config, epochs=args.epochs, patience=args.epochs)
    rows: list[dict[str, Any]] = []
    print("| k | seed | from scratch % | fine-tuned % | test recordings |\n|---|---|---|---|---|")
    for k in (int(v) for v in args.k.split(",")):
        for seed in (int(v) for v in args.seeds.split(",")):
            order = np.random.default_rng([seed, 17]).permutation(len(recs))
            train = [recs[i] for i in order[:k]]
            tests = [recs[i] for i in order[k:]]
            if not tests:
                continue
            with tempfile.TemporaryDirectory(prefix="dmt22-curve-") as tmp:
                corpus = subset(args.corpus, train, Path(tmp) / "corpus")
                row: dict[str, Any] = {"k": k, "seed": seed, "tests": len(tests)}
                for label, init in (("scratch", None), ("finetuned", args.init)):
                    cfg = dataclasses.replace(base, seed=seed, init=init)
                    run = Path(tmp) / label
                    Trainer(corpus, run, cfg, threads=args.threads, progress=False).run()
                    row[label] = accuracy(run, tests)
            rows.append(row)
            print(
                f"| {k} | {seed} | {100 * row['scratch']:.1f} | {100 * row['finetuned']:.1f} "
                f"| {len(tests)} |",
                flush=True,
            )
    print("\n| k | from scratch % (mean) | fine-tuned % (mean) |\n|---|---|---|")
    for k in sorted({r["k"] for r in rows}):
        mine = [r for r in rows if r["k"] == k]
        s = 100 * np.mean([r["scratch"] for r in mine])
        f = 100 * np.mean([r["finetuned"] for r in mine])
        print(f"| {k} | {s:.1f} | {f:.1f} |")
    if args.json:
        args.json.write_text(json.dumps({"bench": args.bench, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
