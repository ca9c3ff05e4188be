"""dmt22.features.tonic beside tonic's own transforms on the same tonic structured arrays.

    python benches/transforms.py [--runs 7] [--events 2000000]

The stream is the four real EDAT24 samples back to back, repeated (shifted in time) up to
`--events` events, as tonic's structured array (x, y, t, p int64). Pairs, each a transform a
tonic user would put at the same place of a ``Compose``:

- noise filter: ``dmt22.features.tonic.Filter()`` (the paper's chain of four filters) vs
  ``tonic.transforms.Denoise(filter_time=1500)`` (a background-activity filter, 1.5 ms support as
  the chain's);
- frames: ``dmt22.features.tonic.ToTbr()`` (30 ms frames of 8 bins) vs
  ``tonic.transforms.ToFrame(sensor_size, time_window=30000)`` (30 ms count frames);
- ``dmt22.features.tonic.ToRoi()`` alone (tonic has none).

Each is timed `runs` times (after one warm-up), interleaved so that a shared machine's load hits
both alike; printed: the median seconds, events per second and tonic's median / dmt22's.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import tonic
from dmt22.features.tonic import Filter, ToRoi, ToTbr

EDAT24 = Path(__file__).resolve().parents[1] / "data" / "edat24"
DTYPE = np.dtype([("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])
SENSOR = (240, 180, 2)


def stream(n_events: int) -> np.ndarray:
    parts, offset, total = [], 0, 0
    samples = [
        dmt22.io.read(EDAT24 / f"{s}_example_events.npy")
        for s in ("idle", "pick", "place", "screw")
    ]
    while total < n_events:
        for ev in samples:
            a = np.zeros(len(ev), DTYPE)
            a["x"], a["y"], a["p"] = ev.x, ev.y, ev.p
            a["t"] = ev.t + offset
            offset = int(a["t"][-1]) + 30_000
            parts.append(a)
            total += len(a)
    return np.concatenate(parts)[:n_events]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--events", type=int, default=2_000_000)
    args = ap.parse_args()
    events = stream(args.events)
    pairs: list[tuple[str, Callable[[Any], Any], Callable[[Any], Any] | None]] = [
        ("noise filter", Filter(), tonic.transforms.Denoise(filter_time=1500)),
        ("frames (30 ms)", ToTbr(), tonic.transforms.ToFrame(SENSOR, time_window=30_000)),
        ("ROI features", ToRoi(), None),
    ]
    span = (events["t"][-1] - events["t"][0]) / 1e6
    print(f"{len(events):,} events, {span:.1f} s of EDAT24 recordings; {args.runs} runs each\n")
    print("| transform | dmt22 s | dmt22 Mev/s | tonic s | tonic Mev/s | tonic / dmt22 |")
    print("|---|---|---|---|---|---|")
    for name, ours, theirs in pairs:
        times: dict[str, list[float]] = {"ours": [], "theirs": []}
        for run in range(args.runs + 1):
            for key, fn in (("ours", ours), ("theirs", theirs)):
                if fn is None:
                    continue
                start = time.perf_counter()
                fn(events)
                if run:  # the first run warms up
                    times[key].append(time.perf_counter() - start)
        a = statistics.median(times["ours"])
        row = f"| {name} | {a:.3f} | {len(events) / a / 1e6:.1f} |"
        if times["theirs"]:
            b = statistics.median(times["theirs"])
            row += f" {b:.3f} | {len(events) / b / 1e6:.1f} | {b / a:.1f}x |"
        else:
            row += " - | - | - |"
        print(row, flush=True)


if __name__ == "__main__":
    main()
