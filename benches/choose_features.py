"""Compare feature frames and augmentation on benches held out of a training corpus.

    python benches/choose_features.py /tmp/varied --train 1,2 --val 3 --work /tmp/choose

Trains RN-ROI with protocol ``all`` on the recordings of the `--train` benches (a corpus.json
``bench``, else subject/setup, as benches/transfer.py names them) once per variant, exports
each to WORK/<variant>.onnx and prints its per-step accuracy on the `--val` benches:

- A: the paper's features (sensor frame), no augmentation;
- B: sensor frame, shifts up to 40 px, scales 1/1.3-1.3;
- C: the motion frame with the same augmentation.

The built-in model's recipe (dmt22.learn.builtin) took the variant best on a held-out bench
of its own training corpus: never one of the benches it is measured on, never EDAT24.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from dmt22.learn.config import TrainConfig
from dmt22.learn.corpus import discover
from dmt22.learn.export import export, fold_checkpoint
from dmt22.learn.train import Trainer
from dmt22.run.infer import Classifier
from learning_curve import subset
from transfer import benches_of, score_corpus

VARIANTS: dict[str, dict[str, Any]] = {
    "A": {},
    "B": {"shift_px": 40.0, "scale": 1.3},
    "C": {"roi_frame": "motion", "shift_px": 40.0, "scale": 1.3},
}


def main(argv: list[str] | None = None) -> int:
    """Train and score every variant; see the module docs."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("corpus", type=Path)
    ap.add_argument("--train", required=True, help="benches to train on, comma-separated")
    ap.add_argument("--val", required=True, help="benches to score on, comma-separated")
    ap.add_argument("--variants", default="A,B,C")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)
    names = benches_of(args.corpus)
    recs = discover(args.corpus)

    def bench(r: Any) -> str:
        return names.get(r.id, f"subject{r.subject}/{r.setup}")

    train = [r for r in recs if bench(r) in args.train.split(",")]
    val = [r for r in recs if bench(r) in args.val.split(",")]
    if not train or not val:
        ap.error(f"{len(train)} training and {len(val)} validation recordings: need both")
    work = args.work
    if not (work / "train").is_dir():
        subset(args.corpus, train, work / "train")
        subset(args.corpus, val, work / "val")
    print("| variant | options | val accuracy % |\n|---|---|---|")
    for name in args.variants.split(","):
        cfg = TrainConfig(protocol="all", epochs=args.epochs, patience=8, **VARIANTS[name])
        run = work / f"run{name}"
        Trainer(
            work / "train",
            run,
            cfg,
            cache=work / "cache",
            threads=args.threads,
            progress=False,
            resume=(run / "run.json").is_file(),
        ).run()
        export(fold_checkpoint(run), work / f"{name}.onnx")
        scores = score_corpus(Classifier(work / f"{name}.onnx"), work / "val", None)
        print(f"| {name} | {VARIANTS[name]} | {100 * scores['all']['accuracy']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
