"""Classification speed: a 25 s recording end to end, and live per packet.

Design notes: docs/design.md, Performance targets.

    python benches/bench_classify.py --model dmt22-demo/rn_roi.onnx [--tbr-model lrcn.onnx]
        [--recording FILE] [--runs 7]

- end to end: read the file, filter, features, ONNX BiLSTM over all steps (Classifier.predict
  on io.read), median and min over runs;
- live: the recording pushed in 30 ms packets through Classifier.stream(100, 5): time per
  push (packet in -> its steps decided), median / p99 / max over every packet of every run;
- live over jAER UDP on loopback: datagram received -> label decided, replayed in real time by
  another process (``dmt22 replay``);
- LRCN-TBR (with --tbr-model): per 30 ms packet with context 16, the cost per decided step.

The default recording is a synthetic 25 s one (``dmt22 synth`` subject 1, written to a temporary
folder as AEDAT 2.0, as a DAVIS240C recording would be).
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from dmt22 import io, synth
from dmt22.run import live
from dmt22.run.infer import Classifier
from dmt22.run.latency import Latencies


def _recording(folder: Path) -> Path:
    subject = synth.Subject.make(1, np.random.default_rng([0, 99]))
    rec = synth.make_recording(subject, "right", "wii_remote", 1, seed=0, duration_s=25.0)
    path = folder / "wii_remote_1.aedat"
    io.write(path, rec.events)
    return path


def _packets(events, us=30_000):  # type: ignore[no-untyped-def]
    edges = np.searchsorted(events.t, np.arange(events.t[0], events.t[-1] + us, us)).tolist()
    edges.append(len(events))
    return [events[a:b] for a, b in itertools.pairwise(edges)]


def end_to_end(clf: Classifier, path: Path, runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        clf.predict(io.read(path))
        times.append(time.perf_counter() - start)
    return times


def live_packets(
    clf: Classifier, path: Path, runs: int, context: int, lookahead: int
) -> list[float]:
    events = io.read(path)
    packets = _packets(events)
    per_push = []
    for _ in range(runs):
        stream = clf.stream(context, lookahead)
        for p in packets:
            start = time.perf_counter()
            stream.push(p)
            per_push.append(time.perf_counter() - start)
    return per_push


def live_udp(clf: Classifier, path: Path) -> Latencies:
    """The sender is another process (`dmt22 replay`), as jAER would be."""
    source = live.JaerUdpSource("127.0.0.1", 0)
    cmd = [sys.executable, "-m", "dmt22.cli", "replay", str(path)]
    sender = subprocess.Popen(
        [*cmd, "--udp", f"127.0.0.1:{source.address[1]}"], stdout=subprocess.DEVNULL
    )
    summary = live.run(clf, source, idle_timeout_s=1.5)
    sender.wait()
    return summary.latencies


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", required=True, help="an RN-ROI model (dmt22 export)")
    ap.add_argument("--tbr-model", help="an LRCN-TBR model")
    ap.add_argument("--recording", help="default: a synthetic 25 s AEDAT 2.0 recording")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--no-udp", action="store_true", help="skip the loopback UDP run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.recording) if args.recording else _recording(Path(tmp))
        info = io.info(path)
        clf = Classifier(args.model)
        clf.predict(io.read(path))  # warm up
        e2e = np.array(end_to_end(clf, path, args.runs)) * 1e3
        print(f"{path.name}: {info['events']:,} events, {info['duration_us'] / 1e6:.1f} s")
        print(
            f"end to end (read + filter + ROI + ONNX BiLSTM): median {np.median(e2e):.1f} ms, "
            f"min {e2e.min():.1f} ms over {args.runs} runs"
        )
        push = np.array(live_packets(clf, path, args.runs, 100, 5)) * 1e3
        print(
            f"live, per 30 ms packet (push -> decided; context 100, look-ahead 5): median "
            f"{np.median(push):.3f} ms, p99 {np.percentile(push, 99):.3f} ms, max "
            f"{push.max():.3f} ms over {len(push)} packets"
        )
        if not args.no_udp:
            lat = live_udp(clf, path)
            print(
                f"live over jAER UDP on loopback (datagram received -> decided): median "
                f"{lat.percentile(50) * 1e3:.3f} ms, p99 {lat.percentile(99) * 1e3:.3f} ms over "
                f"{lat.count} packets"
            )
        if args.tbr_model:
            tbr = Classifier(args.tbr_model)
            push = np.array(live_packets(tbr, path, 1, 16, 2)) * 1e3
            print(
                f"LRCN-TBR live, per 30 ms packet (context 16, look-ahead 2): median "
                f"{np.median(push):.2f} ms, p99 {np.percentile(push, 99):.2f} ms"
            )
            t = np.array(end_to_end(tbr, path, 2)) * 1e3
            steps = len(tbr.pipeline.steps(io.read(path))[0])
            print(
                f"LRCN-TBR offline: {np.median(t):.0f} ms for {steps} steps = "
                f"{np.median(t) / steps:.2f} ms per step"
            )


if __name__ == "__main__":
    main()
