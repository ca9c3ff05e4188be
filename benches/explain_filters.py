"""Why the filters change RN-ROI's accuracy: the ROI features per class with and without them.

    python benches/explain_filters.py CORPUS [--cache DIR] [--report RUNS/report/metrics.json]

For the right-sided recordings of a corpus, per class: the share of 30 ms windows with no ROI
(fewer than 50 events, or no edge: side 0) and the median jump of the ROI centre x between
consecutive steps, filtered and unfiltered; with --tbr, the median number of lit pixels of a
TBR frame per class; with --report, the pooled confusion matrices (row %) of the evaluated runs.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from dmt22.features.pipeline import Pipeline
from dmt22.labels import CLASSES
from dmt22.learn.corpus import FeatureStore, discover


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("corpus")
    ap.add_argument("--cache", help="feature cache (as dmt22 train --cache)")
    ap.add_argument("--report", help="metrics.json written by dmt22 evaluate")
    ap.add_argument("--tbr", action="store_true", help="also the TBR frames' lit pixels")
    args = ap.parse_args()
    recs = [r for r in discover(args.corpus) if r.setup == "right"]
    print(f"{len(recs)} right-sided recordings")
    print(f"{'class':<8} {'filters':<8} {'no ROI %':>9} {'median |d centre x| px':>24}")
    for filters in (True, False):
        pipe = Pipeline("roi") if filters else Pipeline("roi", filters=None)
        store = FeatureStore(pipe, args.cache)
        side, jump = [[] for _ in CLASSES], [[] for _ in CLASSES]
        for r in recs:
            s = store.load(r)
            dx = np.abs(np.diff(s.features[:, 0]))
            for k in range(len(CLASSES)):
                m = s.labels == k
                side[k].append(s.features[m, 2])
                jump[k].append(dx[m[1:]])
        for k, name in enumerate(CLASSES):
            no_roi = 100 * float((np.concatenate(side[k]) == 0).mean())
            med = float(np.median(np.concatenate(jump[k])))
            print(f"{name:<8} {'on' if filters else 'off':<8} {no_roi:9.1f} {med:24.1f}")
    if args.tbr:
        print(f"\n{'class':<8} {'filters':<8} {'median lit pixels per 30 ms frame':>34}")
        for filters in (True, False):
            pipe = Pipeline("tbr") if filters else Pipeline("tbr", filters=None)
            store = FeatureStore(pipe, args.cache)
            lit: list[list[np.ndarray]] = [[] for _ in CLASSES]
            for r in recs:
                s = store.load(r)
                n = (s.features > 0).reshape(len(s.features), -1).sum(axis=1)
                for k in range(len(CLASSES)):
                    lit[k].append(n[s.labels == k])
            for k, name in enumerate(CLASSES):
                med = float(np.median(np.concatenate(lit[k])))
                print(f"{name:<8} {'on' if filters else 'off':<8} {med:34.0f}")
    if args.report:
        with open(args.report) as f:
            report = json.load(f)
        for r in report:
            c = np.array(r["pooled"]["confusion"], float)
            pct = 100 * c / c.sum(axis=1, keepdims=True)
            print(
                f"\n{r['method']} {r['protocol']} filters {'on' if r['filters'] else 'off'} "
                "(rows true, columns predicted, %):"
            )
            print("        " + " ".join(f"{c:>7}" for c in CLASSES))
            for name, row in zip(CLASSES, pct, strict=True):
                print(f"{name:<8}" + " ".join(f"{v:7.1f}" for v in row))


if __name__ == "__main__":
    main()
