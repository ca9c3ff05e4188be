"""A long live run keeps flat memory: latency histograms, no per-step records unless asked,
sinks whose queues and clients stay bounded, an MCAP file that streams to disk in chunks.

The latency histogram is checked against numpy's exact percentiles (hypothesis); the live loop
is run for many steps with every sink on and its traced memory (tracemalloc, which numpy reports
to) measured once warm and again many steps later.
"""

from __future__ import annotations

import itertools
import math
import socket
import time
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import dmt22
import numpy as np
import pytest
from broker import Broker, wait_for
from dmt22.events import Events
from dmt22.labels import CLASSES
from dmt22.run import live
from dmt22.run.decision import Decisions
from dmt22.run.infer import Prediction
from dmt22.run.latency import BINS, HIGH, LOW, Latencies
from dmt22.run.publish import open_sink
from dmt22.run.sinks import QUEUE, Sink
from helpers import edat24_path, require
from hypothesis import given, settings
from hypothesis import strategies as st

STEP = 30_000

# ---------------------------------------------------------------- the latency histogram


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.floats(min_value=LOW, max_value=HIGH * 0.999, allow_nan=False), min_size=1, max_size=300
    ),
    st.floats(min_value=0, max_value=100),
)
def test_a_percentile_is_the_exact_ones_within_1_percent(values: list[float], q: float) -> None:
    lat = Latencies()
    for v in values:
        lat.add(v)
    exact = float(np.percentile(values, q, method="inverted_cdf"))
    assert math.isclose(lat.percentile(q), exact, rel_tol=0.01), (lat.percentile(q), exact)
    assert lat.count == len(values) == len(lat)
    assert (lat.min_s, lat.max_s) == (min(values), max(values))
    assert math.isclose(lat.mean(), float(np.mean(values)), rel_tol=1e-9)
    assert lat.counts.shape == (BINS + 2,)  # fixed, whatever was added
    assert int(lat.counts.sum()) == len(values)


def test_the_histogram_is_fixed_and_says_what_it_cannot_hold() -> None:
    lat = Latencies()
    assert math.isnan(lat.percentile(50))
    assert math.isnan(lat.mean())
    assert math.isnan(lat.summary_ms()["max_ms"])
    size = lat.counts.nbytes
    for k in range(100_000):
        lat.add((k % 997) * 1e-5)  # 0 included: the bin below LOW
    assert lat.counts.nbytes == size < 20_000
    assert lat.percentile(0) == 0.0
    lat.add(5_000.0)  # above HIGH: the last bin, read back as the exact maximum
    assert lat.percentile(100) == 5_000.0
    s = lat.summary_ms()
    assert s["count"] == 100_001
    assert s["max_ms"] == 5e6
    for bad in (-1e-3, math.nan):
        with pytest.raises(ValueError, match="latency"):
            lat.add(bad)
    with pytest.raises(ValueError, match="percentile"):
        lat.percentile(101)


# ---------------------------------------------------------------- the live loop, many steps


class _Pipeline:
    width, height, step_us = 240, 180, STEP


class _OneStepStream:
    """Decides one step per packet, labels cycling, probabilities and ROI of that step."""

    def __init__(self) -> None:
        self.n = self.events_in = self.events_kept = 0

    def push(self, packet: Events) -> Prediction:
        k = self.n % len(CLASSES)
        probs = np.full((1, len(CLASSES)), 0.1, np.float32)
        probs[0, k] = 0.6
        rois = np.array([[120.5, 90.5, 40.0]], np.float32)
        pred = Prediction(np.array([self.n * STEP]), np.array([k]), probs, CLASSES, STEP, rois)
        self.n += 1
        self.events_in += len(packet)
        return pred

    def finish(self) -> Prediction:
        return Prediction(
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            np.zeros((0, len(CLASSES)), np.float32),
            CLASSES,
            STEP,
            np.zeros((0, 3), np.float32),
        )


class _Classifier:
    def __init__(self) -> None:
        self.pipeline = _Pipeline()

    def stream(self, context_steps: int, lookahead_steps: int) -> _OneStepStream:
        return _OneStepStream()


class _Source:
    """`steps` packets of 10 events; at packets `marks` it waits for the sinks to empty their
    queues and takes the traced memory."""

    width, height = 240, 180

    def __init__(self, steps: int, marks: tuple[int, ...], sinks: list[Sink]) -> None:
        self.steps, self.marks, self.sinks = steps, marks, sinks
        self.memory: list[int] = []
        self.queued: list[int] = []

    def packets(self, timeout_s: float) -> Iterator[tuple[Events, float] | None]:
        ev = Events(np.zeros(10, int), np.zeros(10, int), np.arange(10), np.ones(10, int), 240, 180)
        for k in range(self.steps):
            self.queued.append(max(len(s._queue) for s in self.sinks))
            if k in self.marks:
                wait_for(lambda: all(s.sent + s.failed == s.offered for s in self.sinks), "sinks")
                self.memory.append(tracemalloc.get_traced_memory()[0])
            elif k % 64 == 0:  # let the sinks keep up (a drop is counted, but not the point)
                wait_for(lambda: max(len(s._queue) for s in self.sinks) < QUEUE // 2, "sinks")
            yield ev, time.perf_counter()

    def counts(self) -> dict[str, int]:
        return {}

    def close(self) -> None:
        pass


def test_a_long_live_run_with_every_sink_keeps_flat_memory(tmp_path: Path) -> None:
    """8,000 steps (4 min of 30 ms steps) with JSON lines, UDP, MQTT QoS 1 to a real broker,
    MCAP and a callback: between step 2,000 and step 8,000 the traced memory grows by less
    than the MCAP writer's one chunk in the making (1 MiB) and 0.5 MiB; with ``keep=True``
    (what every run did before) it grows by 4.5 MB here (0.76 kB a step)."""
    require("paho.mqtt.client", "dmt22[mqtt]")
    require("mcap", "dmt22[mcap]")
    broker = Broker(tmp_path)
    broker.start()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))  # never read: the kernel drops what overflows its buffer
    steps, marks = 8_000, (2_000, 7_999)
    sinks = [
        open_sink(s)
        for s in (
            f"jsonl:{tmp_path / 'd.jsonl'}",
            f"udp://127.0.0.1:{rx.getsockname()[1]}",
            f"mqtt://127.0.0.1:{broker.port}/cell/decisions?qos=1",
            f"mcap:{tmp_path / 'd.mcap'}",
        )
    ]
    seen = [0]
    source = _Source(steps, marks, sinks)
    tracemalloc.start()
    try:
        summary = live.run(
            _Classifier(),  # type: ignore[arg-type]
            source,
            publish=sinks,
            on_decision=lambda d: seen.__setitem__(0, seen[0] + 1),
        )
    finally:
        tracemalloc.stop()
        rx.close()
        broker.stop()
    warm, late = source.memory
    assert late - warm < 1536 << 10, f"grew {(late - warm) / 1024:.0f} kB over 6,000 steps"
    assert summary.steps == steps
    assert summary.label_changes == steps  # the label changes every step
    assert summary.predictions == []  # not asked to keep them
    assert summary.changes == []
    assert summary.latencies.count == steps
    assert max(source.queued) <= QUEUE
    for s in summary.sinks:  # what each was offered is accounted for
        c = s.counts()
        assert c["offered"] == steps, s.name
        assert c["sent"] + c["dropped"] + c["failed"] == steps, (s.name, c)
        assert s.latencies.count <= c["sent"]
    assert seen[0] == summary.sinks[-1].sent
    lines = (tmp_path / "d.jsonl").read_bytes().count(b"\n")
    assert lines == summary.sinks[0].sent


def test_keep_keeps_every_step_and_change() -> None:
    summary = live.run(_Classifier(), _NoWait(50), keep=True)  # type: ignore[arg-type]
    assert len(Prediction.join(summary.predictions)) == summary.steps == 50
    assert [label for _, label, _ in summary.changes] == [CLASSES[k % 5] for k in range(50)]


class _NoWait(_Source):
    def __init__(self, steps: int) -> None:
        super().__init__(steps, (), [])

    def packets(self, timeout_s: float) -> Iterator[tuple[Events, float] | None]:
        ev = Events(np.zeros(3, int), np.zeros(3, int), np.arange(3), np.ones(3, int), 240, 180)
        for _ in range(self.steps):
            yield ev, time.perf_counter()


# ---------------------------------------------------------------- the MCAP file streams


def test_the_mcap_sink_streams_its_file_to_disk_in_chunks(tmp_path: Path) -> None:
    """5,000 decisions: the temporary file on disk holds most of them before the end (written
    chunk by chunk, not held in memory), and the finished file has all of them (rosbags)."""
    require("mcap", "dmt22[mcap]")
    require("rosbags", "dmt22[dev]")
    from rosbags.highlevel import AnyReader

    rng = np.random.default_rng(1)
    n = 5_000
    probs = rng.dirichlet(np.ones(len(CLASSES)), n).astype(np.float32)
    pred = Prediction(
        np.arange(n, dtype=np.int64) * STEP,
        probs.argmax(-1),
        probs,
        CLASSES,
        STEP,
        rng.uniform(0, 200, (n, 3)).astype(np.float32),
    )
    target = tmp_path / "d.mcap"
    sink = open_sink(f"mcap:{target}").start()
    for d in Decisions().of(pred, None):
        sink.offer(d)
        if sink.offered % 200 == 0:
            wait_for(lambda: sink.sent == sink.offered, "the MCAP sink")
    wait_for(lambda: sink.sent == n, "the MCAP sink")
    (part,) = tmp_path.iterdir()
    on_disk = part.stat().st_size
    sink.close()
    final = target.stat().st_size
    assert on_disk > final // 2, (on_disk, final)  # most of it was on disk before the end
    with AnyReader([target]) as reader:
        count = sum(1 for c, _, _ in reader.messages() if c.topic == "/dmt22/classification")
    assert count == n


# ---------------------------------------------------------------- the classifier stream


def test_a_classifier_stream_over_many_steps_holds_only_its_window() -> None:
    """The built-in model over the EDAT24 samples, joined and repeated (~1,300 steps) in 30 ms
    packets: the features held never exceed the window's, and the latencies are one count per
    push that decided steps, in a histogram whose size never changes."""
    require("onnxruntime", "dmt22[onnx]")
    from dmt22.run.infer import Classifier

    clf = Classifier("builtin:rn-roi")
    parts = [dmt22.io.read(edat24_path(n)) for n in ("idle", "pick", "place", "screw")] * 4
    t0, ts = 0, []
    for e in parts:
        ts.append(e.t - e.t[0] + t0)
        t0 = int(ts[-1][-1]) + 1_000
    events = dmt22.Events(
        np.concatenate([e.x for e in parts]),
        np.concatenate([e.y for e in parts]),
        np.concatenate(ts),
        np.concatenate([e.p for e in parts]),
        240,
        180,
    )
    context, lookahead = 100, 5
    stream = clf.stream(context, lookahead)
    size = stream.latencies.counts.nbytes
    edges = np.searchsorted(events.t, np.arange(0, int(events.t[-1]) + STEP, STEP))
    held, deciding = 0, 0
    for a, b in itertools.pairwise(edges):
        decided = len(stream.push(events[a:b]))
        deciding += decided > 0
        held = max(held, len(stream._feats), len(stream._times))
    decided_total = stream._decided
    assert decided_total > 1_200
    assert held <= context + lookahead + 2, held
    assert stream.latencies.count == deciding
    assert stream.latencies.counts.nbytes == size
    stream.finish()
    assert stream._decided == stream.steps_seen
    assert stream.latencies.count == deciding + 1


# ---------------------------------------------------------------- a long stream from a short one


def test_a_repeated_replay_is_one_stream() -> None:
    """replay_udp(repeat=3), unpaced, into a plain socket: jAER's decoder sees one stream (no
    datagram lost, time never back) whose events are the piece three times, each time's clock
    REPEAT_GAP_US after the last time's last event."""
    piece = dmt22.io.read(edat24_path("pick"))[:6_000]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(30)
        sent = live.replay_udp(piece, *rx.getsockname(), speed=0, max_events=1000, repeat=3)
        grams = [rx.recv(65536) for _ in range(sent)]
    assert sent == 18
    decoder = dmt22._core.JaerUdpDecoder()
    out = decoder.decode(grams)
    c = decoder.counts()
    assert (c["lost"], c["reordered"], c["resync"]) == (0, 0, 0)
    period = int(piece.t[-1]) - int(piece.t[0]) + live.REPEAT_GAP_US
    want_t = np.concatenate([piece.t + k * period for k in range(3)])
    np.testing.assert_array_equal(out["t"], want_t)
    np.testing.assert_array_equal(out["x"], np.tile(piece.x, 3))
    np.testing.assert_array_equal(out["p"], np.tile(piece.p, 3))
    with pytest.raises(ValueError, match="repeat"):
        live.replay_udp(piece, "127.0.0.1", 9, repeat=0)
