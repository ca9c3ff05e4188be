"""Throughput of the baseline denoisers beside the paper's chain, in CPU time, on one thread.

On a shared machine wall-clock rates fall with the load; the CPU time a call uses falls less,
so this reports events per CPU-second of ``keep_mask`` (process time; the calls run on one
thread, validation included), the median of `--runs` rounds, plus the wall-clock rate beside it.
Each round times every method once, in turn, so a change of load hits all methods alike; the
ratio to the chain is the median of the per-round ratios.

    python benches/bench_baselines.py [--runs 7] [FILE ...]

Inputs: the four EDAT24 samples laid end to end, and any event files given.

DWF and FWF run AVX2 loops where the CPU has them; the "(SSE2)" rows rerun them with
``DMT22_NO_AVX2`` set, which keeps the SSE2 loops that a baseline x86-64 CPU runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import dmt22
import numpy as np

VARIANTS = [
    ("chain s=4", {"subsample": 4}),
    ("chain s=2", {"subsample": 2}),
    ("stcf", {"method": "stcf"}),
    ("baf", {"method": "baf"}),
    ("dwf", {"method": "dwf"}),
    ("fwf", {"method": "dwf", "double_window": False}),
    ("dwf (SSE2)", {"method": "dwf"}),
    ("fwf (SSE2)", {"method": "dwf", "double_window": False}),
]


def _edat24() -> dmt22.Events:
    root = Path(__file__).resolve().parents[1] / "data" / "edat24"
    parts = [dmt22.io.read(p) for p in sorted(root.glob("*_events.npy"))]
    t, off = [], 0
    for e in parts:  # laid end to end in time
        t.append(e.t - e.t[0] + off)
        off = int(t[-1][-1]) + 1
    cat = [np.concatenate([getattr(e, c) for e in parts]) for c in "xyp"]
    return dmt22.Events(cat[0], cat[1], np.concatenate(t), cat[2], 240, 180)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="event files (default: EDAT24 and a corpus file)")
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    streams = {"EDAT24 (4 samples)": _edat24()}
    for f in args.files:
        streams[Path(f).name] = dmt22.io.read(f)
    print("| stream | events | method | M ev/s per CPU-second | M ev/s wall | vs chain s=4 (CPU) |")
    print("|---|---|---|---|---|---|")
    for name, ev in streams.items():
        cpu: dict[str, list[float]] = {label: [] for label, _ in VARIANTS}
        wall: dict[str, list[float]] = {label: [] for label, _ in VARIANTS}
        for _ in range(args.runs):
            for label, cfg in VARIANTS:
                if label.endswith("(SSE2)"):
                    os.environ["DMT22_NO_AVX2"] = "1"
                c0, w0 = time.process_time(), time.perf_counter()
                dmt22.filters.keep_mask(ev, threads=1, **cfg)
                cpu[label].append(time.process_time() - c0)
                wall[label].append(time.perf_counter() - w0)
                os.environ.pop("DMT22_NO_AVX2", None)
        base = cpu[VARIANTS[0][0]]
        for label, _ in VARIANTS:
            rate = len(ev) / statistics.median(cpu[label]) / 1e6
            ratio = statistics.median(b / c for b, c in zip(base, cpu[label], strict=True))
            print(
                f"| {name} | {len(ev):,} | {label} | {rate:.0f} | "
                f"{len(ev) / statistics.median(wall[label]) / 1e6:.0f} | {ratio:.2f}x |"
            )
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
