"""Publishing latency and memory: the EDAT24 samples replayed as jAER UDP, every sink on.

Design notes: docs/design.md, Export and inference; the figures are in docs/publishing.md.

    python benches/bench_publish.py [--model builtin:rn-roi] [--seconds 60] [--qos 1] [--stages]
        [--nice N]

The four EDAT24 samples are joined end to end (each one's clock continued from the last) and
repeated to last `--seconds`, written as one AEDAT 2.0 file and sent in real time by
``dmt22 replay`` (another process). This process runs the live loop (``dmt22.run.live.run``) with
four sinks at once: a JSON-lines file, UDP datagrams to a plain socket, MQTT to a mosquitto
broker started for the run (on a free loopback port), and an MCAP file. The robot (the UDP
socket and an MQTT subscriber) is a third process, as a robot program is. Printed: per sink,
what it sent and dropped and the reception -> published latency (median, p99, max over every
decision a packet decided); what the robot's UDP socket and MQTT subscriber received; the resident
memory of this process every 10 s (psutil); the CPU time of the run's threads.

``--stages`` also times each stage of the path from a datagram's reception to each sink's
send, wall clock (``perf_counter``) and the CPU time of the thread doing it (``thread_time``),
by wrapping the objects of the run (the decoder, the pipeline stream, the network call, the
publisher, each sink's send): median and p99 per stage. A stage's wall time beyond its CPU time
is time spent waiting for a core or for the interpreter lock.

``--nice N`` runs the live process's threads at nice value N (the replay, the robot and the
broker at 0), as a cell that gives the classifier the cores first would (``nice -n -10 dmt22
live ...``); below 0 needs root or CAP_SYS_NICE.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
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
from dmt22.run.sinks import Publisher, Sink  # noqa: E402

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


class Stages:
    """The timeline of each decision on the live path, wall and thread CPU (see the module docs).

    Per packet: when it was received and taken by the classify thread, its decoding, its
    ``stream.push`` (of which the core's filters + features and the network calls). Per
    decision: when it was offered to the sinks, and per sink when its thread began the send and
    how long the send took. Every stage of one decision is measured on that decision, so its
    stages add up to its received -> sent.
    """

    def __init__(self) -> None:
        self.packet: dict[str, float] = {}
        self.decode = (0.0, 0.0)
        self.offered: dict[int, dict[str, float]] = {}  # seq -> its packet's stages + offered
        self.sends: list[tuple[str, dict[str, float], float, float, float]] = []

    def instrument(self, clf: Classifier, source: live.JaerUdpSource, sinks: list[Sink]) -> None:
        """Wrap the run's objects (before live.run starts) so that each stage is timed."""
        st = self
        decoder = source._decoder

        class Decoder:
            def decode(self, grams: Any) -> Any:
                w, c = time.perf_counter(), time.thread_time()
                out = decoder.decode(grams)
                st.decode = (time.perf_counter() - w, time.thread_time() - c)
                return out

            def counts(self) -> Any:
                return decoder.counts()

        source._decoder = Decoder()
        packets = source.packets

        def timed_packets(timeout_s: float) -> Any:
            for item in packets(timeout_s):
                if item is not None:
                    st.packet = {
                        "received": item[1],
                        "taken": time.perf_counter(),
                        "taken_cpu": time.thread_time(),
                        "decode_wall": st.decode[0],
                        "decode_cpu": st.decode[1],
                        "core_wall": 0.0,
                        "core_cpu": 0.0,
                        "net_wall": 0.0,
                        "net_cpu": 0.0,
                    }
                yield item

        source.packets = timed_packets  # type: ignore[method-assign]

        def adding(key: str, fn: Any) -> Any:
            def wrapper(*args: Any, **kw: Any) -> Any:
                w, c = time.perf_counter(), time.thread_time()
                try:
                    return fn(*args, **kw)
                finally:
                    st.packet[f"{key}_wall"] = st.packet.get(f"{key}_wall", 0.0) + (
                        time.perf_counter() - w
                    )
                    st.packet[f"{key}_cpu"] = st.packet.get(f"{key}_cpu", 0.0) + (
                        time.thread_time() - c
                    )

            return wrapper

        clf._run = adding("net", clf._run)  # type: ignore[method-assign]
        make_stream = clf.stream

        def stream(*args: Any) -> Any:
            s = make_stream(*args)
            s._pipe.push = adding("core", s._pipe.push)
            push = s.push

            def timed_push(packet: Any) -> Any:
                w, c = time.perf_counter(), time.thread_time()
                out = push(packet)
                st.packet["push_start"], st.packet["push_start_cpu"] = w, c
                st.packet["pushed"] = time.perf_counter()
                st.packet["pushed_cpu"] = time.thread_time()
                st.packet["push_cpu"] = st.packet["pushed_cpu"] - c
                return out

            s.push = timed_push
            return s

        clf.stream = stream  # type: ignore[method-assign]
        publish = Publisher.publish

        def timed_publish(publisher: Publisher, decision: Any) -> None:
            if decision.received is not None and "pushed" in st.packet:
                st.offered[decision.seq] = {
                    **st.packet,
                    "offered": time.perf_counter(),
                    "offered_cpu": time.thread_time(),
                }
            publish(publisher, decision)

        Publisher.publish = timed_publish  # type: ignore[method-assign]
        for sink in sinks:
            name = sink.name.split(":")[0]
            send = sink._send

            def timed_send(decision: Any, send: Any = send, name: str = name) -> None:
                w, c = time.perf_counter(), time.thread_time()
                send(decision)
                at = st.offered.get(decision.seq)
                if at is not None:
                    st.sends.append((name, at, w, time.perf_counter(), time.thread_time() - c))

            sink._send = timed_send  # type: ignore[method-assign]

    def table(self) -> list[dict[str, Any]]:
        """Per stage, over the decisions: wall and CPU median and p99 (ms)."""
        rows: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
        for name, p, begun, ended, send_cpu in self.sends:
            decode_end = p["taken"]
            waited = decode_end - p["received"] - p["decode_wall"]
            rest_wall = p["pushed"] - p["push_start"] - p["core_wall"] - p["net_wall"]
            rest_cpu = p["push_cpu"] - p["core_cpu"] - p["net_cpu"]
            for stage, wall, cpu in (
                ("1 received -> taken by the classify thread", waited, 0.0),
                ("2 decode (jAER datagrams -> events)", p["decode_wall"], p["decode_cpu"]),
                (
                    "3 taken -> push begins",
                    p["push_start"] - decode_end,
                    p["push_start_cpu"] - p["taken_cpu"],
                ),
                ("4 filters + ROI features (core)", p["core_wall"], p["core_cpu"]),
                ("5 network (onnxruntime)", p["net_wall"], p["net_cpu"]),
                ("6 rest of push (normalise, windows, softmax)", rest_wall, rest_cpu),
                (
                    "7 push returned -> decision offered",
                    p["offered"] - p["pushed"],
                    p["offered_cpu"] - p["pushed_cpu"],
                ),
                (f"8 {name}: offered -> its thread sends", begun - p["offered"], 0.0),
                (f"9 {name}: send (encode, write)", ended - begun, send_cpu),
                (f"= {name}: received -> sent", ended - p["received"], 0.0),
                (
                    f"= {name}: CPU on the path",
                    0.0,
                    p["decode_cpu"] + p["push_cpu"] + send_cpu,
                ),
            ):
                rows[stage].append((wall, cpu))
        out = []
        for stage in sorted(rows, key=lambda k: (k.split(" ")[1] if k[0] in "89=" else "", k)):
            a = np.array(rows[stage]) * 1e3
            out.append(
                {
                    "stage": stage,
                    "n": len(a),
                    "wall_median_ms": float(np.median(a[:, 0])),
                    "wall_p99_ms": float(np.percentile(a[:, 0], 99)),
                    "cpu_median_ms": float(np.median(a[:, 1])),
                    "cpu_p99_ms": float(np.percentile(a[:, 1], 99)),
                }
            )
        return out


def robot_side(broker_port: int) -> None:
    """The robot's side, in its own process: a UDP socket and an MQTT subscriber that count.

    Prints the socket's port, then, when its standard input closes, what each heard (JSON).
    """
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.2)
    subscriber = Subscriber(broker_port, "cell/decisions")
    grams = [0]

    def drain() -> None:
        while True:
            try:
                rx.recv(65536)
                grams[0] += 1
            except TimeoutError:
                continue
            except OSError:
                return

    threading.Thread(target=drain, daemon=True).start()
    print(rx.getsockname()[1], flush=True)
    sys.stdin.read()  # until the bench closes it
    rx.close()
    subscriber.close()
    seqs = {json.loads(m)["seq"] for m in subscriber.received}
    print(json.dumps({"udp": grams[0], "mqtt": len(seqs)}), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", type=int, metavar="BROKER_PORT", help=argparse.SUPPRESS)
    ap.add_argument("--model", default="builtin:rn-roi")
    ap.add_argument("--stages", action="store_true", help="time each stage of the path")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--qos", type=int, default=1, choices=(0, 1))
    ap.add_argument("--json", metavar="FILE", help="also write the figures here")
    ap.add_argument(
        "--nice",
        type=int,
        default=0,
        metavar="N",
        help="the live process's threads at this nice value (below 0 needs root or "
        "CAP_SYS_NICE); the replay, the robot and the broker stay at 0",
    )
    ap.add_argument(
        "--switch-interval-ms",
        type=float,
        default=5.0,
        help="the interpreter's thread switch interval during the run (CPython's default: 5)",
    )
    a = ap.parse_args()
    if a.robot is not None:
        robot_side(a.robot)
        return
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
        # the robot (a UDP socket and an MQTT subscriber) is a process of its own, as a robot
        # program is: its threads never wait for this process's interpreter lock, nor it for them
        robot = subprocess.Popen(
            [sys.executable, __file__, "--robot", str(broker.port)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert robot.stdout is not None
        assert robot.stdin is not None
        robot_port = int(robot.stdout.readline())
        specs = [
            f"jsonl:{tmp / 'd.jsonl'}",
            f"udp://127.0.0.1:{robot_port}",
            f"mqtt://127.0.0.1:{broker.port}/cell/decisions?qos={a.qos}",
            f"mcap:{tmp / 'd.mcap'}",
        ]
        if a.nice:
            # Linux: the calling thread's nice value, which the threads and processes it starts
            # from now on inherit (the broker and the robot are already running)
            os.setpriority(os.PRIO_PROCESS, 0, a.nice)
        udp = live.JaerUdpSource("127.0.0.1", 0)
        sinks = [open_sink(s) for s in specs]
        stages = Stages() if a.stages else None
        if stages is not None:
            stages.instrument(clf, udp, sinks)
        source = _FromFirst(udp)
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
                    publish=sinks,
                    switch_interval_s=a.switch_interval_ms / 1e3,
                )
            )
        )
        cpu0 = proc.cpu_times()
        runner.start()
        host, port = source.address
        replay = [sys.executable, "-m", "dmt22.cli", "replay", str(recording), "--udp"]
        subprocess.run(
            [*replay, f"{host}:{port}"],
            check=True,
            preexec_fn=(lambda: os.setpriority(os.PRIO_PROCESS, 0, 0)) if a.nice else None,
        )
        runner.join()
        cpu1 = proc.cpu_times()
        done.set()
        summary = result[0]
        time.sleep(1.0)
        robot.stdin.close()
        heard = json.loads(robot.stdout.read())
        robot.wait()
        broker.stop()
        mcap_bytes = (tmp / "d.mcap").stat().st_size
    print(f"{clf}; {n_events:,} events, {length_s:.1f} s replayed in real time")
    print(f"thread switch interval {a.switch_interval_ms:g} ms; live process at nice {a.nice}")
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
        "nice": a.nice,
        "sinks": {},
    }
    for sink in summary.sinks:
        row = {**sink.counts(), **sink.latencies.summary_ms()}
        figures["sinks"][sink.name.split(":")[0]] = row
        print(
            f"{sink.name}: {sink.counts()}; received -> published median "
            f"{row['median_ms']:.2f} ms, p99 {row['p99_ms']:.2f} ms, max {row['max_ms']:.2f} ms"
        )
    print(
        f"received by the robot process: UDP socket {heard['udp']} datagrams, MQTT subscriber "
        f"{heard['mqtt']} seqs"
    )
    print(f"MCAP file {mcap_bytes:,} bytes")
    mib = [(round(t), round(r / 2**20, 1)) for t, r in rss]
    print(f"resident memory (s, MiB): {mib}")
    cpu_s = (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)
    print(
        f"CPU time of this process (live loop, sinks, sinks) during the run: "
        f"{cpu_s:.1f} s ({cpu_s / length_s:.1%} of one core)"
    )
    figures.update(udp_received=heard["udp"], mqtt_received=heard["mqtt"], rss_mib=mib, cpu_s=cpu_s)
    figures["load_average_1min"] = os.getloadavg()[0]
    print(f"load average (1 min) at the end: {figures['load_average_1min']:.1f}")
    if stages is not None:
        figures["stages"] = stages.table()
        print(f"{'stage':<50} {'wall median':>11} {'p99':>8} {'CPU median':>11} {'p99':>8} (ms)")
        for r in figures["stages"]:
            print(
                f"{r['stage']:<50} {r['wall_median_ms']:11.3f} {r['wall_p99_ms']:8.3f} "
                f"{r['cpu_median_ms']:11.3f} {r['cpu_p99_ms']:8.3f}"
            )
    if a.json:
        Path(a.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
