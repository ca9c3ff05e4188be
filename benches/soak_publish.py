"""A long run at real time with every sink on: does `dmt22 live` keep flat memory?

Design notes: docs/design.md, Export and inference; the result is in docs/publishing.md.

    nice python benches/soak_publish.py [--model builtin:rn-roi] [--seconds 600]

The four EDAT24 samples, joined end to end, are sent by ``dmt22 replay --repeat N`` (another
process) as jAER UDP in real time to ``dmt22 live`` (a third process) publishing to a JSON-lines
file, UDP datagrams to a socket here, MQTT (QoS 1) to a mosquitto broker started for the run
and an MCAP file. Halfway, the broker is stopped for `--broker-down` seconds and started again.
Every `--every` seconds the live process's resident memory (psutil) and CPU time are sampled.
At the end: the slope of resident memory over time from the first minute to the replay's end
(least squares, in MiB/min), what each sink sent, dropped and failed (their sum must be the
decisions), what the UDP socket and an MQTT subscriber received, and the live command's
latency lines; written to `--json` and drawn to `--plot`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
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

from broker import Broker, Subscriber, free_udp_port, udp_bound, wait_for  # noqa: E402
from dmt22 import _figures  # noqa: E402
from dmt22.run.decision import decode  # noqa: E402

SAMPLES = ("idle", "pick", "place", "screw")
TOPIC = "cell/decisions"
#: Samples in the first this many seconds are left out of the slope (imports, first windows).
WARM_S = 60.0


def joined() -> dmt22.Events:
    """The four EDAT24 samples end to end (each one's clock continued from the last)."""
    parts = [dmt22.io.read(ROOT / "data" / "edat24" / f"{n}_example_events.npy") for n in SAMPLES]
    ts, t0 = [], 0
    for e in parts:
        ts.append(e.t - e.t[0] + t0)
        t0 = int(ts[-1][-1]) + 1000
    cat = np.concatenate
    return dmt22.Events(
        cat([e.x for e in parts]), cat([e.y for e in parts]), cat(ts), cat([e.p for e in parts]),
        240, 180,
    )  # fmt: skip


class UdpCounter:
    """A plain socket that counts the decision datagrams it receives and the gaps in seq."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.received = self.gaps = 0
        self._last = -1
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            try:
                seq = decode(self.sock.recv(65536))["seq"]
            except TimeoutError:
                continue
            except OSError:
                return
            self.received += 1
            self.gaps += seq != self._last + 1
            self._last = seq

    def close(self) -> None:
        self.sock.close()
        self._thread.join(2)


def slope_mib_per_min(samples: list[dict[str, float]], end_s: float) -> float:
    """Least-squares slope of resident memory (MiB) over time (min), from WARM_S to `end_s`."""
    late = [s for s in samples if WARM_S <= s["t_s"] <= end_s]
    if len(late) < 2:
        return math.nan
    t = np.array([s["t_s"] / 60 for s in late])
    m = np.array([s["rss_mib"] for s in late])
    return float(np.polyfit(t, m, 1)[0])


def _sink_counts(text: str) -> dict[str, dict[str, int]]:
    """The 'published to NAME: sent S of O, dropped D, failed F, ...' lines of dmt22 live."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"published to (\S+): sent (\d+) of (\d+), dropped (\d+), failed (\d+)", line)
        if m:
            name = m.group(1).split(":")[0]
            sent, offered, dropped, failed = (int(m.group(k)) for k in range(2, 6))
            row = {"sent": sent, "offered": offered, "dropped": dropped, "failed": failed}
            for key in ("connects", "disconnects", "refused", "unacked"):
                extra = re.search(rf"{key} (\d+)", line)
                if extra:
                    row[key] = int(extra.group(1))
            lat = re.search(r"median ([\d.]+) ms, p99 ([\d.]+) ms", line)
            if lat:
                row["median_ms"], row["p99_ms"] = float(lat.group(1)), float(lat.group(2))
            out[name] = row
    return out


def plot(result: dict[str, Any], path: Path) -> None:
    plt = _figures.pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    t = [s["t_s"] / 60 for s in result["samples"]]
    ax.plot(t, [s["rss_mib"] for s in result["samples"]], lw=1.5, label="dmt22 live, resident")
    down, up = result["broker_down_s"]
    ax.axvspan(down / 60, up / 60, color="0.85", label="MQTT broker stopped")
    ax.set_xlabel("minutes")
    ax.set_ylabel("MiB")
    ax.set_ylim(bottom=0)
    ax.set_title(
        f"{result['seconds']:.0f} s at real time, 4 sinks: {result['slope_mib_per_min']:+.3f} "
        "MiB/min (least squares, minute 1 to the end of the replay)",
        fontsize=10,
    )
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    _figures.save(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="builtin:rn-roi")
    ap.add_argument("--seconds", type=float, default=600.0, help="of real time (default 600)")
    ap.add_argument("--every", type=float, default=5.0, help="seconds between samples")
    ap.add_argument("--broker-down", type=float, default=3.0, help="seconds, halfway")
    ap.add_argument("--json", default=str(ROOT / "docs" / "soak-publish.json"))
    ap.add_argument("--plot", default=str(ROOT / "docs" / "figures" / "soak_publish.png"))
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        events = joined()
        recording = tmp / "edat24_joined.aedat"
        dmt22.io.write(recording, events)
        length_s = (int(events.t[-1]) - int(events.t[0])) / 1e6
        repeat = math.ceil(a.seconds / length_s)
        broker = Broker(tmp)
        broker.start()
        robot = Subscriber(broker.port, TOPIC)
        rx = UdpCounter()
        port = free_udp_port()
        dmt22_cmd = [sys.executable, "-m", "dmt22.cli"]
        live_cmd = [
            *dmt22_cmd, "live", a.model, "--udp", f"127.0.0.1:{port}", "--idle-timeout", "20",
            "--publish", f"jsonl:{tmp / 'd.jsonl'}",
            "--publish", f"udp://127.0.0.1:{rx.port}",
            "--publish", f"mqtt://127.0.0.1:{broker.port}/{TOPIC}?qos=1",
            "--publish", f"mcap:{tmp / 'd.mcap'}",
        ]  # fmt: skip
        log = (tmp / "live.txt").open("w")
        live = subprocess.Popen(live_cmd, stdout=log, stderr=subprocess.STDOUT)
        proc = psutil.Process(live.pid)
        wait_for(lambda: udp_bound(port), "dmt22 live to listen", limit_s=120)
        replay = subprocess.Popen(
            [*dmt22_cmd, "replay", str(recording), "--udp", f"127.0.0.1:{port}",
             "--repeat", str(repeat)],
            stdout=subprocess.DEVNULL,
        )  # fmt: skip
        start = time.monotonic()
        samples: list[dict[str, float]] = []
        restart_at, down = a.seconds / 2, (math.nan, math.nan)
        restarted = False
        load = []
        replay_end = math.inf
        while live.poll() is None:
            now = time.monotonic() - start
            if replay_end == math.inf and replay.poll() is not None:
                replay_end = now
            try:
                cpu = proc.cpu_times()
                rss = proc.memory_info().rss
            except psutil.NoSuchProcess:
                break
            samples.append(
                {
                    "t_s": round(now, 2),
                    "rss_mib": round(rss / 2**20, 2),
                    "cpu_s": round(cpu.user + cpu.system, 2),
                    "mcap_part_bytes": sum(p.stat().st_size for p in tmp.glob("*.part")),
                }
            )
            load.append(os.getloadavg()[0])
            if not restarted and now >= restart_at:
                broker.stop()
                t_down = time.monotonic() - start
                time.sleep(a.broker_down)
                broker.start()
                down, restarted = (t_down, time.monotonic() - start), True
                continue
            time.sleep(max(0.0, a.every - (time.monotonic() - start - now)))
        replay.wait()
        live.wait()
        log.close()
        text = (tmp / "live.txt").read_text()
        time.sleep(1.0)
        robot.close()
        rx.close()
        broker.stop()
        lines = (tmp / "d.jsonl").read_bytes().splitlines()
        mcap_bytes = (tmp / "d.mcap").stat().st_size if (tmp / "d.mcap").exists() else 0
    steps = re.search(r"^(\d+) steps", text, re.M)
    decisions = int(steps.group(1)) if steps else -1
    sinks = _sink_counts(text)
    mqtt_seqs = {decode(m)["seq"] for m in list(robot.received)}
    result: dict[str, Any] = {
        "command": f"nice python benches/soak_publish.py --seconds {a.seconds:g}",
        "model": a.model,
        "seconds": a.seconds,
        "recording_s": length_s,
        "repeat": repeat,
        "decisions": decisions,
        "sinks": sinks,
        "counts_add_up": all(
            s["sent"] + s["dropped"] + s["failed"] == s["offered"] == decisions
            for s in sinks.values()
        ),
        "udp_received": rx.received,
        "udp_gaps": rx.gaps,
        "jsonl_lines": len(lines),
        "mqtt_subscriber_distinct": len(mqtt_seqs),
        "mcap_bytes": mcap_bytes,
        "broker_down_s": down,
        "replay_end_s": replay_end,
        "slope_mib_per_min": slope_mib_per_min(samples, replay_end),
        "rss_mib_first_last_max": [
            samples[0]["rss_mib"],
            samples[-1]["rss_mib"],
            max(s["rss_mib"] for s in samples),
        ],
        "load_average_median": float(np.median(load)),
        "cpu_count": os.cpu_count(),
        "live_output": text.splitlines(),
        "samples": samples,
    }
    Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    plot(result, Path(a.plot))
    print(json.dumps({k: v for k, v in result.items() if k not in ("samples",)}, indent=1))


if __name__ == "__main__":
    main()
