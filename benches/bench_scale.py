"""Filter throughput against sensor size and subsample.

Design notes: docs/design.md, Performance targets, "scale".

    python benches/bench_scale.py [--runs 3] [--events 4e6]

For each sensor (240 x 180 to 1280 x 720) and subsample s, a seeded stream of about `--events`
events (stream.make_stream, background rate scaled so every sensor gets about as many events) is
filtered by dmt22 keep_mask and apply on one thread and by the numba mask loop. Throughput is on
process CPU time (steadier than the wall clock on a shared machine), median of `--runs`. The
state is ceil(w / s) * ceil(h / s) cells of 16 bytes: at 1280 x 720, s = 1 it is 14.7 MB, far
out of L2, and every event is a cache miss. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import dmt22
import numba_filters
from stream import make_stream

SENSORS = [(240, 180), (346, 260), (640, 480), (1280, 720)]


def cpu_times(fn, runs: int) -> list[float]:  # type: ignore[no-untyped-def]
    """Process CPU seconds of `runs` calls of `fn` (after one warm-up call)."""
    fn()
    out = []
    for _ in range(runs):
        c0 = time.process_time()
        fn()
        out.append(time.process_time() - c0)
    return out


def cases(events: dmt22.Events, s: int) -> dict[str, Callable[[], object]]:
    """The three timed calls on one stream at subsample `s`."""
    x, y, t, w, h = events.x, events.y, events.t, events.width, events.height
    return {
        "mask": lambda: dmt22.filters.keep_mask(events, threads=1, subsample=s),
        "apply": lambda: dmt22.filters.apply(events, threads=1, subsample=s),
        "numba": lambda: numba_filters.keep_mask(x, y, t, w, h, s),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--events", type=float, default=4e6, help="about this many events per stream")
    ap.add_argument("--subsamples", default="1,2,4,8")
    args = ap.parse_args()
    subsamples = [int(s) for s in args.subsamples.split(",")]
    print(f"dmt22 {dmt22.__version__}, {os.cpu_count()} cores, {args.runs} runs, CPU-time medians")
    print(
        "| sensor | s | cells | state | events | dmt22 keep_mask 1t | dmt22 apply 1t "
        "| numba mask | keep_mask / numba |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for w, h in SENSORS:
        duration = 25.0 * args.events / 20e6
        x, y, t, p = make_stream(w, h, duration_s=duration, noise_hz=3.0 * 240 * 180 / (w * h))
        events = dmt22.Events(x, y, t, p, w, h)
        n = len(events)
        for s in subsamples:
            cfg = {"subsample": s}
            cells = -(-w // s) * -(-h // s)
            ref = numba_filters.keep_mask(x, y, t, w, h, s)
            assert np.array_equal(dmt22.filters.keep_mask(events, threads=1, **cfg), ref)
            rates = {
                name: n / statistics.median(cpu_times(fn, args.runs)) / 1e6
                for name, fn in cases(events, s).items()
            }
            print(
                f"| {w} x {h} | {s} | {cells:,} | {cells * 16 / 1e6:.2f} MB | {n / 1e6:.1f} M "
                f"| {rates['mask']:.0f} M/s | {rates['apply']:.0f} M/s | {rates['numba']:.0f} M/s "
                f"| {rates['mask'] / rates['numba']:.2f}x |",
                flush=True,
            )


if __name__ == "__main__":
    main()
