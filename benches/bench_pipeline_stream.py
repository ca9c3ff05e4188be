"""The pipeline stream, live-style in 30 ms packets: the core's one step per packet
(``dmt22.features.PipelineStream``: filters, features and crop in one call) beside the Python
composition it replaced (chain push, kept events back in numpy, accumulator push, crop in numpy;
the oracle of ``tests/features/test_pipeline_stream_core.py``), in the same run.

    python benches/bench_pipeline_stream.py [--runs 7]

Prints, per recording and pipeline, the median wall time of each over `runs` interleaved runs
and their ratio (old / new: above 1 means the core step is faster).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "features"))
import dmt22
from dmt22.features import Pipeline
from test_pipeline_stream_core import OldStream

ROOT = Path(__file__).resolve().parents[1]


def packets(ev: dmt22.Events, step_us: int = 30_000) -> list[dmt22.Events]:
    """`ev` cut into consecutive packets of `step_us` from its first event."""
    t0 = int(ev.t[0])
    ends = np.searchsorted(ev.t, np.arange(t0 + step_us, int(ev.t[-1]) + step_us + 1, step_us))
    starts = np.concatenate([[0], ends[:-1]])
    return [ev[int(a) : int(b)] for a, b in zip(starts, ends, strict=True)]


def once(make: Any, pkts: list[dmt22.Events]) -> float:
    stream = make()
    start = time.perf_counter()
    for p in pkts:
        stream.push(p)
    stream.finish()
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = 2_000_000
    synthetic = dmt22.Events(
        rng.integers(0, 240, n),
        rng.integers(0, 180, n),
        np.sort(rng.integers(0, 10_000_000, n)),
        rng.random(n) < 0.5,
        240,
        180,
    )
    place = dmt22.io.read(ROOT / "data" / "edat24" / "place_example_events.npy")
    pipes = [
        Pipeline("roi"),
        Pipeline("tbr", tbr_crop=(227, 227)),
        Pipeline("roi", filters=None),
        Pipeline("tbr", filters=None),
    ]
    print("recording, pipeline, old ms, new ms, old / new (medians)")
    for name, ev in (("uniform 2 M events, 10 s", synthetic), ("EDAT24 place", place)):
        pkts = packets(ev)
        for pipe in pipes:
            old, new = [], []
            for _ in range(args.runs):
                old.append(once(lambda pipe=pipe: OldStream(pipe), pkts))
                new.append(once(pipe.stream, pkts))
            mo, mn = statistics.median(old), statistics.median(new)
            what = f"{pipe.kind} filters {'on' if pipe.filters else 'off'} crop {pipe.tbr_crop}"
            print(f"{name}, {what}, {mo * 1e3:.1f}, {mn * 1e3:.1f}, {mo / mn:.2f}x")


if __name__ == "__main__":
    main()
