"""Publishing latency and memory: the EDAT24 samples replayed as jAER UDP, every sink on.

Design notes: docs/design.md, Export and inference; the figures are in docs/publishing.md.

    python benches/bench_publish.py --model MODEL.onnx [--seconds 60] [--qos 1]

The four EDAT24 samples are joined end to end (each one's clock continued from the last) and
repeated to last `--seconds`, written as one AEDAT 2.0 file and sent in real time by
``dmt22 replay`` (another process). This process runs the live loop (``dmt22.run.live.run``) with
four sinks at once: a JSON-lines file, UDP datagrams to a plain socket here, MQTT to a mosquitto
broker started for the run (on a free loopback port), and an MCAP file. Printed: per sink,
what it sent and dropped and the reception -> published latency (median, p99, max over every
decision a packet decided); what the UDP socket and an MQTT subscriber received; the resident
memory of this process every 10 s (psutil).
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from broker import Broker, Subscriber  # noqa: E402
from dmt22.run import live  # noqa: E402
from dmt22.run.infer import Classifier  # noqa: E402
from dmt22.run.publish import open_sink  # noqa: E402

SAMPLES = ("idle", "pick", "place", "screw")


def joined(seconds: float) -> dmt22.Events:
    """The EDAT24 samples end to end, repeated to last at least `seconds`."""
    parts = [dmt22.io.read(ROOT / "data" / "edat24" / f"{n}_example_events.npy") for n in SAMPLES]
    xs, ys, ts, ps = [], [], [], []
    t0 = 0
    while t0 < seconds * 1e6:
        for e in parts:
            xs.append(e.x)
            ys.append(e.y)
            ts.append(e.t - e.t[0] + t0)
            ps.append(e.p)
            t0 = int(ts[-1][-1]) + 1000
    return dmt22.Events(
        np.concatenate(xs), np.concatenate(ys), np.concatenate(ts), np.concatenate(ps), 240, 180
    )


class _FromFirst:
    """A source whose idle time counts from its first packet (the replay reads and encodes the
    whole recording before it sends)."""

    def __init__(self, source: live.JaerUdpSource) -> None:
        self.source = source
        self.width, self.height, self.address = source.width, source.height, source.address

    def packets(self, timeout_s: float) -> Any:
        started = False
        for item in self.source.packets(timeout_s):
            started = started or item is not None
            if started:
                yield item

    def counts(self) -> dict[str, int]:
        return self.source.counts()

    def close(self) -> None:
        self.source.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--qos", type=int, default=1, choices=(0, 1))
    ap.add_argument("--json", metavar="FILE", help="also write the figures here")
    ap.add_argument(
        "--switch-interval-ms",
        type=float,
        default=5.0,
        help="the interpreter's thread switch interval during the run (CPython's default: 5)",
    )
    a = ap.parse_args()
    clf = Classifier(a.model)
    proc = psutil.Process()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        recording = tmp / "edat24_joined.aedat"
        events = joined(a.seconds)
        dmt22.io.write(recording, events)
        n_events, length_s = len(events), events.t[-1] / 1e6
        del events  # the memory figures are the live loop's, not this array's
        broker = Broker(tmp)
        broker.start()
        robot = Subscriber(broker.port, "cell/decisions")
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.2)
        grams = [0]

        def drain() -> None:
            while rx.fileno() >= 0:
                try:
                    rx.recv(65536)
                    grams[0] += 1
                except TimeoutError:
                    continue
                except OSError:
                    return

        threading.Thread(target=drain, daemon=True).start()
        specs = [
            f"jsonl:{tmp / 'd.jsonl'}",
            f"udp://127.0.0.1:{rx.getsockname()[1]}",
            f"mqtt://127.0.0.1:{broker.port}/cell/decisions?qos={a.qos}",
            f"mcap:{tmp / 'd.mcap'}",
        ]
        source = _FromFirst(live.JaerUdpSource("127.0.0.1", 0))
        rss: list[tuple[float, int]] = []
        done = threading.Event()

        def sample() -> None:
            start = time.monotonic()
            while not done.wait(10.0 if rss else 0.0):
                rss.append((time.monotonic() - start, proc.memory_info().rss))

        threading.Thread(target=sample, daemon=True).start()
        result: list[Any] = []
        runner = threading.Thread(
            target=lambda: result.append(
                live.run(
                    clf,
                    source,
                    idle_timeout_s=3.0,
                    publish=[open_sink(s) for s in specs],
                    switch_interval_s=a.switch_interval_ms / 1e3,
                )
            )
        )
        runner.start()
        host, port = source.address
        replay = [sys.executable, "-m", "dmt22.cli", "replay", str(recording), "--udp"]
        subprocess.run([*replay, f"{host}:{port}"], check=True)
        runner.join()
        done.set()
        summary = result[0]
        time.sleep(1.0)
        rx.close()
        robot.close()
        broker.stop()
        mcap_bytes = (tmp / "d.mcap").stat().st_size
    print(f"{clf}; {n_events:,} events, {length_s:.1f} s replayed in real time")
    print(f"thread switch interval {a.switch_interval_ms:g} ms")
    print(f"network: {summary.counts}; {summary.steps} steps decided")
    decided = {"median_ms": summary.latency_ms(50), "p99_ms": summary.latency_ms(99)}
    print(
        f"received -> decided (per packet, before any sink): median {decided['median_ms']:.2f} ms"
        f", p99 {decided['p99_ms']:.2f} ms"
    )
    figures: dict[str, Any] = {
        "steps": summary.steps,
        "counts": summary.counts,
        "decided": decided,
        "switch_interval_ms": a.switch_interval_ms,
        "sinks": {},
    }
    for sink in summary.sinks:
        row = {**sink.counts(), **sink.latencies.summary_ms()}
        figures["sinks"][sink.name.split(":")[0]] = row
        print(
            f"{sink.name}: {sink.counts()}; received -> published median "
            f"{row['median_ms']:.2f} ms, p99 {row['p99_ms']:.2f} ms, max {row['max_ms']:.2f} ms"
        )
    mqtt_seqs = {json.loads(m)["seq"] for m in robot.received}
    print(f"received: UDP socket {grams[0]} datagrams, MQTT subscriber {len(mqtt_seqs)} seqs")
    print(f"MCAP file {mcap_bytes:,} bytes")
    mib = [(round(t), round(r / 2**20, 1)) for t, r in rss]
    print(f"resident memory (s, MiB): {mib}")
    figures.update(udp_received=grams[0], mqtt_received=len(mqtt_seqs), rss_mib=mib)
    if a.json:
        Path(a.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
