"""Python benchmark of the features: dmt22's TBR frames and ROI features beside numba versions
of the same algorithms, in the same run, on the seeded 20 M-event stream.

    pip install numba
    python benches/bench_features.py [--runs 5]

Each run is timed on the wall clock and on the process's CPU time (steadier on a shared
machine for 1-thread cases); TBR and ROI on 1 and 2 threads.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import dmt22
from bench_filters import round_robin
from stream import make_stream


@numba.njit(cache=True, nogil=True)
def numba_tbr(x, y, t, width, height, dt_bin, bits):  # type: ignore[no-untyped-def]
    t0 = t[0]
    span = dt_bin * bits
    n = (t[-1] - t0) // span + 1
    frames = np.zeros((n, height, width), np.uint8)
    for i in range(len(t)):
        rel = t[i] - t0
        f = rel // span
        frames[f, y[i], x[i]] |= np.uint8(1 << ((rel - f * span) // dt_bin))
    return frames


@numba.njit(cache=True, nogil=True)
def _span(counts, total, edge):  # type: ignore[no-untyped-def]
    n = len(counts)
    first, last, run = -1, -1, 0
    for i in range(n):
        if counts[i] * n > total:
            run += 1
        else:
            run = 0
        if run >= edge:
            if first < 0:
                first = i + 1 - edge
            last = i
    return first, last


@numba.njit(cache=True, nogil=True)
def _densest(counts, lo, hi, length):  # type: ignore[no-untyped-def]
    s = 0
    for i in range(lo, lo + length):
        s += counts[i]
    best, at = s, lo
    for i in range(lo + length, hi + 1):
        s += counts[i] - counts[i - length]
        if s > best:
            best, at = s, i + 1 - length
    return at


@numba.njit(cache=True, nogil=True)
def numba_roi(x, y, t, width, height, dt, edge, min_events):  # type: ignore[no-untyped-def]
    t0 = t[0]
    n = (t[-1] - t0) // dt + 1
    out = np.zeros((n, 4), np.float32)
    stamp = np.zeros(width * height, np.int64)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    i = 0
    for k in range(n):
        cols = np.zeros(width, np.int64)
        rows = np.zeros(height, np.int64)
        end = t0 + (k + 1) * dt
        count = 0
        while i < len(t) and t[i] < end:
            cols[x[i]] += 1
            rows[y[i]] += 1
            stamp[y[i] * width + x[i]] = k + 1
            count += 1
            i += 1
        out[k, 0], out[k, 1] = cx, cy
        if count < max(min_events, 1):
            continue
        x0, x1 = _span(cols, count, edge)
        y0, y1 = _span(rows, count, edge)
        if x0 < 0 or y0 < 0:
            continue
        # the square: the shorter extent's side, at the densest run of the longer one
        side = min(x1 - x0, y1 - y0) + 1
        if x1 - x0 + 1 > side:
            x0 = _densest(cols, x0, x1, side)
        if y1 - y0 + 1 > side:
            y0 = _densest(rows, y0, y1, side)
        x1, y1 = x0 + side - 1, y0 + side - 1
        active = 0
        for yy in range(y0, y1 + 1):
            for xx in range(x0, x1 + 1):
                if stamp[yy * width + xx] == k + 1:
                    active += 1
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = cx, cy, side, 100.0 * active / (side * side)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    x, y, t, p = make_stream()
    events = dmt22.Events(x, y, t, p)
    n = len(events)
    cases = {
        "dmt22 tbr 1t": lambda: dmt22.features.tbr(events, threads=1)[1],
        "dmt22 tbr 2t": lambda: dmt22.features.tbr(events, threads=2)[1],
        "numba tbr": lambda: numba_tbr(x, y, t, 240, 180, 3750, 8),
        "dmt22 roi 1t": lambda: dmt22.features.roi(events, threads=1)[1],
        "dmt22 roi 2t": lambda: dmt22.features.roi(events, threads=2)[1],
        "numba roi": lambda: numba_roi(x, y, t, 240, 180, 30_000, 2, 50),
    }
    np.testing.assert_array_equal(cases["dmt22 tbr 1t"](), cases["numba tbr"]())
    np.testing.assert_array_equal(cases["dmt22 tbr 2t"](), cases["numba tbr"]())
    for threads in ("1t", "2t"):
        np.testing.assert_allclose(
            cases[f"dmt22 roi {threads}"](), cases["numba roi"](), rtol=1e-6, atol=1e-4
        )
    wall, cpu = round_robin(cases, args.runs)
    print(
        f"stream: {n:,} events, 240 x 180; dmt22 {dmt22.__version__}, numba {numba.__version__}; "
        f"{args.runs} runs each, in turn; outputs checked equal"
    )
    for clock, times in (("wall", wall), ("CPU", cpu)):
        med = {k: n / statistics.median(v) / 1e6 for k, v in times.items()}
        print(f"{clock} clock (medians, best):")
        for name in cases:
            print(f"  {name:<13} {med[name]:7.1f} Mev/s, best {n / min(times[name]) / 1e6:7.1f}")
        print(
            f"  tbr: {med['dmt22 tbr 1t'] / med['numba tbr']:.2f}x numba on 1 thread, "
            f"{med['dmt22 tbr 2t'] / med['numba tbr']:.2f}x on 2 "
            f"({med['dmt22 tbr 2t'] / med['dmt22 tbr 1t']:.2f}x its 1 thread); "
            f"roi: {med['dmt22 roi 1t'] / med['numba roi']:.2f}x numba on 1 thread, "
            f"{med['dmt22 roi 2t'] / med['numba roi']:.2f}x on 2 "
            f"({med['dmt22 roi 2t'] / med['dmt22 roi 1t']:.2f}x its 1 thread)"
        )
    print("(on CPU time a 2-thread case counts both threads: its ratio is the work, not the speed)")


if __name__ == "__main__":
    main()
