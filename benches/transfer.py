"""How well a model labels benches it was not trained on, and the four EDAT24 clips.

    python benches/transfer.py builtin:rn-roi --corpus /tmp/varied --edat24
    python benches/transfer.py MODEL.onnx --corpus DIR --camera=25,0,1 --camera=-20,10,0.85

For every corpus, the per-step accuracy of every bench (a corpus.json ``bench`` of a recording,
else its subject and setup) and over all; ``--camera DX,DY,S`` repeats a corpus as seen by a
moved camera: every event's x, y scaled by S about the sensor's centre, then shifted by DX, DY
pixels (events that leave the sensor dropped), labels unchanged. ``--edat24``: for each of
the four real clips in data/edat24, the majority label over the labelled span and the share of
its steps labelled right. Prints Markdown tables; ``--json OUT`` writes the figures.
Nothing here is tuned on anything: it only measures.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
from dmt22.labels import CLASSES, read_labels, step_labels
from dmt22.learn.corpus import discover
from dmt22.run.infer import Classifier

EDAT24 = Path(__file__).resolve().parents[1] / "data" / "edat24"
#: The EDAT24 clips and the class each one shows.
CLIPS = {"idle": "Idle", "pick": "PickUp", "place": "Place", "screw": "Screw"}


def moved(events: dmt22.Events, dx: float, dy: float, scale: float) -> dmt22.Events:
    """The events as a camera moved by (dx, dy) pixels and `scale` about the centre sees them."""
    cx, cy = (events.width - 1) / 2, (events.height - 1) / 2
    x = np.rint(cx + scale * (events.x - cx) + dx).astype(np.int64)
    y = np.rint(cy + scale * (events.y - cy) + dy).astype(np.int64)
    keep = (x >= 0) & (x < events.width) & (y >= 0) & (y < events.height)
    return dmt22.Events(
        x[keep].astype(np.uint16),
        y[keep].astype(np.uint16),
        events.t[keep],
        events.p[keep],
        events.width,
        events.height,
    )


def benches_of(root: Path) -> dict[str, str]:
    """Recording id -> bench name: corpus.json's ``bench`` entry, else subject and setup."""
    out: dict[str, str] = {}
    manifest = root / "corpus.json"
    if manifest.is_file():
        for r in json.loads(manifest.read_text()).get("recordings", []):
            if "bench" in r and "path" in r:
                out[Path(r["path"]).with_suffix("").as_posix()] = str(r["bench"])
    return out


def score_corpus(
    clf: Classifier, root: Path, camera: tuple[float, float, float] | None
) -> dict[str, Any]:
    """Per-bench and overall step accuracy of `clf` on every recording of `root`.

    ``all`` also holds ``confusion``: steps by true class (rows) and predicted class
    (columns), both in the order of dmt22.labels.CLASSES.
    """
    names = benches_of(root)
    right: dict[str, int] = defaultdict(int)
    total: dict[str, int] = defaultdict(int)
    confusion = np.zeros((len(CLASSES), len(CLASSES)), np.int64)
    for rec in discover(root):
        events = dmt22.io.read(rec.path)
        if camera is not None:
            events = moved(events, *camera)
        pred = clf.predict(events)
        truth = step_labels(pred.times, clf.pipeline.step_us, read_labels(rec.labels))
        mask = truth >= 0
        bench = names.get(rec.id, f"subject{rec.subject}/{rec.setup}")
        for key in (bench, "all"):
            right[key] += int((pred.labels[mask] == truth[mask]).sum())
            total[key] += int(mask.sum())
        np.add.at(confusion, (truth[mask], pred.labels[mask]), 1)
    out: dict[str, Any] = {
        k: {"steps": total[k], "accuracy": right[k] / max(total[k], 1)} for k in total
    }
    if "all" in out:
        out["all"]["confusion"] = confusion.tolist()
    return out


def score_edat24(clf: Classifier) -> dict[str, Any]:
    """Majority label and share of right steps of each EDAT24 clip, over its labelled span."""
    out = {}
    for clip, want in CLIPS.items():
        events = dmt22.io.read(EDAT24 / f"{clip}_example_events.npy")
        pred = clf.predict(events)
        start, end = np.loadtxt(EDAT24 / f"{clip}_example_labels.csv", delimiter=",", ndmin=1)
        # the label file is in absolute jAER time; ts == 0 of the events is its start
        span = (pred.times >= pred.times[0]) & (pred.times < pred.times[0] + (end - start))
        got = pred.labels[span]
        counts = np.bincount(got, minlength=len(CLASSES))
        out[clip] = {
            "truth": want,
            "majority": CLASSES[int(counts.argmax())],
            "share_right": float((got == CLASSES.index(want)).mean()),
            "steps": int(span.sum()),
            "shares": {
                c: float(n / max(len(got), 1)) for c, n in zip(CLASSES, counts, strict=True)
            },
        }
    return out


def print_confusion(confusion: list[list[int]]) -> None:
    """Print a confusion matrix as a Markdown table: % of each true class's steps."""
    print("\n| true \\ labelled | " + " | ".join(CLASSES) + " | steps |")
    print("|---" * (len(CLASSES) + 2) + "|")
    for name, row in zip(CLASSES, confusion, strict=True):
        n = max(sum(row), 1)
        cells = " | ".join(f"{100 * v / n:.0f}" for v in row)
        print(f"| {name} | {cells} | {sum(row)} |")


def _camera(text: str) -> tuple[float, float, float]:
    dx, dy, s = (float(v) for v in text.split(","))
    return dx, dy, s


def main(argv: list[str] | None = None) -> int:
    """Score a model; see the module docs."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model", help="an exported model or builtin:rn-roi")
    ap.add_argument("--corpus", action="append", default=[], type=Path, metavar="DIR")
    ap.add_argument("--camera", action="append", default=[], type=_camera, metavar="DX,DY,S")
    ap.add_argument("--edat24", action="store_true", help="score the four EDAT24 clips")
    ap.add_argument("--json", type=Path, metavar="OUT", help="write the figures here")
    args = ap.parse_args(argv)
    clf = Classifier(args.model)
    result: dict[str, Any] = {"model": args.model, "corpora": {}}
    for root in args.corpus:
        for camera in [None, *args.camera]:
            name = str(root) if camera is None else f"{root} camera {camera}"
            scores = score_corpus(clf, root, camera)
            result["corpora"][name] = scores
            print(f"\n{name}\n\n| bench | steps | accuracy % |\n|---|---|---|")
            for bench, s in sorted(scores.items(), key=lambda kv: (kv[0] == "all", kv[0])):
                print(f"| {bench} | {s['steps']} | {100 * s['accuracy']:.1f} |")
            if "all" in scores:
                print_confusion(scores["all"]["confusion"])
    if args.edat24:
        clips = score_edat24(clf)
        result["edat24"] = clips
        print("\n| clip | truth | majority | steps right % |\n|---|---|---|---|")
        for clip, c in clips.items():
            print(f"| {clip} | {c['truth']} | {c['majority']} | {100 * c['share_right']:.0f} |")
        hits = sum(c["truth"] == c["majority"] for c in clips.values())
        print(f"\n{hits} of {len(clips)} clips by majority label")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
