"""Benchmark of one decision's send in each inline sink, and of the MCAP messages' encoding
beside mcap-ros2-support's general CDR encoder, in the same run.

    python benches/bench_sinks.py [--decisions 3000] [--runs 3]

Each sink (a JSON-lines file, UDP to a socket here, MCAP) is sent `--decisions` decisions of
five classes and a hand ROI, one after another; the CPU time of each send (``thread_time``)
is taken, and the median and p99 are printed per run. The MCAP encoding is timed alone too:
``dmt22.run.ros2.classification_cdr`` + ``detection_cdr`` against mcap-ros2-support's encoder
of the same message definitions (the reference, ``dmt22[dev]``), with the ratio. MQTT is left
out: its send is paho's, and needs a broker (``benches/bench_publish.py`` has one).
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from dmt22.run import ros2
from dmt22.run.decision import Decision, Roi
from dmt22.run.sinks import JsonlSink, Sink, UdpSink

SCORES = {"PickUp": 0.05, "Place": 0.1, "Screw": 0.7, "Hold": 0.1, "Idle": 0.05}


def _decisions(n: int) -> list[Decision]:
    now = time.perf_counter()
    return [
        Decision(i, 30_000 * i, "Screw", SCORES, Roi(120.5, 90.5, 40.0), now, time.time())
        for i in range(n)
    ]


def _percentiles(times: list[float]) -> tuple[float, float]:
    times = sorted(times)
    return times[len(times) // 2] * 1e3, times[int(len(times) * 0.99)] * 1e3


def _sends(sink: Sink, decisions: list[Decision]) -> list[float]:
    sink.start()
    out = []
    for d in decisions:
        t = time.thread_time()
        sink.offer(d.stamped())
        out.append(time.thread_time() - t)
    sink.close()
    return out


def _encodes(fn: Callable[[Decision], object], decisions: list[Decision]) -> list[float]:
    out = []
    for d in decisions:
        t = time.thread_time()
        fn(d)
        out.append(time.thread_time() - t)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=int, default=3000)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    from mcap_ros2._dynamic import serialize_dynamic

    theirs = {
        t: serialize_dynamic(t, ros2.schema_text(t))[t]
        for t in ("vision_msgs/msg/Classification", "vision_msgs/msg/Detection2D")
    }

    def reference(d: Decision) -> None:
        theirs["vision_msgs/msg/Classification"](ros2.classification(d))
        theirs["vision_msgs/msg/Detection2D"](ros2.detection(d))

    def ours(d: Decision) -> None:
        ros2.classification_cdr(d)
        ros2.detection_cdr(d)

    decisions = _decisions(args.decisions)
    with (
        tempfile.TemporaryDirectory() as tmp,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
    ):
        rx.bind(("127.0.0.1", 0))
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        print(f"{args.decisions} decisions a run, CPU time per decision (ms): median / p99")
        for run in range(args.runs):
            sinks: dict[str, Sink] = {
                "jsonl file": JsonlSink(str(Path(tmp, f"d{run}.jsonl"))),
                "udp": UdpSink("127.0.0.1", rx.getsockname()[1]),
                "mcap": ros2.McapSink(Path(tmp, f"d{run}.mcap")),
            }
            line = []
            for name, sink in sinks.items():
                med, p99 = _percentiles(_sends(sink, decisions))
                line.append(f"{name} {med:.3f} / {p99:.3f}")
            a = _percentiles(_encodes(ours, decisions))[0]
            b = _percentiles(_encodes(reference, decisions))[0]
            line.append(f"MCAP encoding: dmt22 {a:.3f}, mcap-ros2-support {b:.3f} ({b / a:.1f}x)")
            print(f"run {run + 1}: " + ", ".join(line))


if __name__ == "__main__":
    main()
