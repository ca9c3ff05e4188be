"""Benchmark of reading ROS bags of dvs_msgs/EventArray (ROS 1 and ROS 2): dmt22 beside
rosbags' own deserializer, in the same run.

    python benches/bench_ros.py [--runs 3] [--sample pick]

The bags are an EDAT24 sample in 30 ms messages, written by rosbags' ROS 1 writer and its
ROS 2 writer (MCAP storage). The reference is what a user of rosbags writes:
``AnyReader.deserialize`` of each message and its events gathered into numpy columns.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import tempfile
import time
from pathlib import Path

import dmt22
import numpy as np
from dmt22.io import ros
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

ROOT = Path(__file__).resolve().parents[1]


def write_bag(path: Path, ev: dmt22.Events, ros2: bool = False) -> None:
    ts = ros.typestore() if ros2 else ros.typestore("ros1_noetic")
    t = ts.types
    kind = "dvs_msgs/msg/EventArray"
    writer = Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) if ros2 else Writer(path)
    with writer as w:
        conn = w.add_connection("/dvs/events", kind, typestore=ts)
        cuts = np.searchsorted(ev.t, np.arange(ev.t[0], ev.t[-1] + 30_000, 30_000))
        for k, (a, b) in enumerate(itertools.pairwise(cuts)):
            time_of = lambda us: t["builtin_interfaces/msg/Time"](  # noqa: E731
                sec=int(us) // 1_000_000, nanosec=int(us) % 1_000_000 * 1000
            )
            events = [
                t["dvs_msgs/msg/Event"](
                    x=int(ev.x[i]), y=int(ev.y[i]), ts=time_of(ev.t[i]), polarity=bool(ev.p[i])
                )
                for i in range(a, b)
            ]
            stamp = int(ev.t[max(a, b - 1)])
            if ros2:
                header = t["std_msgs/msg/Header"](stamp=time_of(stamp), frame_id="dvs")
            else:
                header = t["std_msgs/msg/Header"](seq=k, stamp=time_of(stamp), frame_id="dvs")
            msg = t[kind](header=header, height=ev.height, width=ev.width, events=events)
            raw = ts.serialize_cdr(msg, kind) if ros2 else ts.serialize_ros1(msg, kind)
            w.write(conn, stamp * 1000, raw)


def rosbags_read(path: Path) -> int:
    n = 0
    with AnyReader([path], default_typestore=ros.typestore()) as reader:
        for conn, _, raw in reader.messages():
            evs = reader.deserialize(raw, conn.msgtype).events
            x = np.fromiter((e.x for e in evs), np.uint16, len(evs))
            t = np.fromiter((e.ts.sec * 1_000_000 + e.ts.nanosec // 1000 for e in evs), np.int64)
            assert len(t) == len(x)
            n += len(x)
    return n


def median_s(fn, runs: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--sample", default="pick", help="EDAT24 sample (idle, pick, place, screw)")
    args = ap.parse_args()
    src = dmt22.io.read(ROOT / "data" / "edat24" / f"{args.sample}_example_events.npy")
    n = len(src)
    for name, ros2 in (("ROS 1 .bag", False), ("ROS 2 .mcap", True)):
        with tempfile.TemporaryDirectory() as d:
            bag = Path(d) / ("rec" if ros2 else "rec.bag")
            write_bag(bag, src, ros2)
            assert len(dmt22.io.read(bag)) == rosbags_read(bag) == len(src)
            ours = median_s(lambda: dmt22.io.read(bag), args.runs)  # noqa: B023
            ref = median_s(lambda: rosbags_read(bag), args.runs)  # noqa: B023
        print(f"{n:,} events, {name} in 30 ms messages: median of {args.runs}")
        print(f"  dmt22.io.read               {ours:.3f} s  {n / ours / 1e6:.2f} Mev/s")
        print(f"  rosbags deserialize + numpy {ref:.3f} s  {n / ref / 1e6:.2f} Mev/s")
        print(f"  ratio {ref / ours:.1f}x")


if __name__ == "__main__":
    main()
