"""Inference with onnxruntime: the Classifier, its stream, the CLI, and live jAER UDP input."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from helpers import require
from hypothesis import given, settings
from hypothesis import strategies as st

require("torch", "dmt22[train]")
onnx = require("onnx", "dmt22[onnx]")

import itertools

from dmt22 import io
from dmt22.learn.corpus import discover
from dmt22.run import live
from dmt22.run.infer import Classifier, Prediction

pytestmark = [pytest.mark.torch, pytest.mark.onnx]


@pytest.fixture(scope="module")
def model(rn_roi_run: Path) -> Path:
    """The session's trained RN-ROI model (test_learning.py checks that it learned)."""
    return rn_roi_run / "model.onnx"


@pytest.fixture(scope="module")
def recording(tiny_corpus: Path) -> dmt22.Events:
    return io.read(discover(tiny_corpus)[0].path)


def test_importing_infer_does_not_import_torch() -> None:
    code = "import sys, dmt22.run.infer, dmt22.run.live; assert 'torch' not in sys.modules, 'torch'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_predict_and_segments(model: Path, recording: dmt22.Events) -> None:
    clf = Classifier(model)
    assert "rn-roi" in repr(clf)
    assert "filters on" in repr(clf)
    pred = clf.predict(recording)
    times, _ = clf.pipeline.steps(recording)
    np.testing.assert_array_equal(pred.times, times)
    np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(pred.labels, pred.probabilities.argmax(axis=1))
    segs = pred.segments()
    assert segs[0].start_us == times[0]
    assert segs[-1].end_us == times[-1] + 30_000
    assert all(a.end_us == b.start_us and a.label != b.label for a, b in itertools.pairwise(segs))
    assert sum((s.end_us - s.start_us) // 30_000 for s in segs) == len(pred)


def _tampered(model: Path, tmp_path: Path, change: dict[str, str | None]) -> Path:
    proto = onnx.load(str(model))
    meta = {p.key: p.value for p in proto.metadata_props}
    for k, v in change.items():
        if v is None:
            meta.pop(k, None)
        else:
            meta[k] = v
    del proto.metadata_props[:]
    for k, v in meta.items():
        e = proto.metadata_props.add()
        e.key, e.value = k, v
    out = tmp_path / "tampered.onnx"
    onnx.save(proto, str(out))
    return out


def test_metadata_and_shape_are_checked(model: Path, tmp_path: Path) -> None:
    main_meta = json.loads({p.key: p.value for p in onnx.load(str(model)).metadata_props}["dmt22"])
    with pytest.raises(ValueError, match="not a dmt22 model"):
        Classifier(_tampered(model, tmp_path, {"dmt22": None}))
    with pytest.raises(ValueError, match="metadata format 9"):
        Classifier(_tampered(model, tmp_path, {"dmt22": json.dumps({**main_meta, "format": 9})}))
    as_tbr = {
        **main_meta,
        "pipeline": {**main_meta["pipeline"], "kind": "tbr", "mean": [0.0], "std": [1.0]},
    }
    with pytest.raises(ValueError, match=r"input shape .* does not match"):
        Classifier(_tampered(model, tmp_path, {"dmt22": json.dumps(as_tbr)}))
    three = {**main_meta, "classes": ["a", "b", "c"]}
    with pytest.raises(ValueError, match="gives 5 classes"):
        Classifier(_tampered(model, tmp_path, {"dmt22": json.dumps(three)}))
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    with pytest.raises(ValueError, match="not a readable ONNX model"):
        Classifier(tmp_path / "junk.onnx")
    with pytest.raises(FileNotFoundError):
        Classifier(tmp_path / "missing.onnx")


@settings(max_examples=10, deadline=None)
@given(
    cuts=st.lists(st.integers(0, 400_000), max_size=6),
    context=st.integers(2, 60),
    lookahead=st.integers(0, 1),
)
def test_stream_labels_do_not_depend_on_the_packets(
    model: Path, recording: dmt22.Events, cuts: list[int], context: int, lookahead: int
) -> None:
    clf = Classifier(model)
    lookahead = min(lookahead * 5, context - 1)
    bounds = sorted({0, len(recording), *(min(c, len(recording)) for c in cuts)})

    def run(edges: list[int]) -> Prediction:
        s = clf.stream(context, lookahead)
        parts = [s.push(recording[a:b]) for a, b in itertools.pairwise(edges)]
        return Prediction.join([*parts, s.finish()])

    a, b = run(bounds), run([0, len(recording)])
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-5)


def test_stream_equals_predict_with_the_whole_recording_in_context(
    model: Path, recording: dmt22.Events
) -> None:
    clf = Classifier(model)
    offline = clf.predict(recording)
    n = len(offline)
    s = clf.stream(context_steps=n + 1, lookahead_steps=n)
    parts = [s.push(recording[i : i + 50_000]) for i in range(0, len(recording), 50_000)]
    assert sum(len(p) for p in parts) == 0  # nothing can be decided before the end
    streamed = Prediction.join([*parts, s.finish()])
    np.testing.assert_array_equal(streamed.labels, offline.labels)
    np.testing.assert_allclose(streamed.probabilities, offline.probabilities, atol=1e-6)
    # the live default decides each step 5 steps later, from 100 steps of context
    s = clf.stream()
    parts = [s.push(c) for c in _packets(recording)]
    live_pred = Prediction.join([*parts, s.finish()])
    np.testing.assert_array_equal(live_pred.times, offline.times)
    assert (live_pred.labels == offline.labels).mean() > 0.7
    with pytest.raises(ValueError, match="lookahead_steps"):
        clf.stream(context_steps=5, lookahead_steps=5)


def _packets(events: dmt22.Events, us: int = 30_000) -> list[dmt22.Events]:
    edges = np.searchsorted(events.t, np.arange(events.t[0], events.t[-1] + us, us))
    edges = [*edges.tolist(), len(events)]
    return [events[a:b] for a, b in itertools.pairwise(edges)]


def test_cli_classify(model: Path, tiny_corpus: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rec = discover(tiny_corpus)[0]
    args = ["classify", str(model), str(rec.path), "--labels", str(rec.labels)]
    out_csv, fig = tmp_path / "segments.csv", tmp_path / "timeline.png"
    assert main([*args, "-o", str(out_csv), "--plot", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "accuracy" in text
    assert "steps of 30 ms" in text
    segs = dmt22.labels.read_labels(out_csv)
    pred = Classifier(model).predict(io.read(rec.path))
    assert segs == pred.segments()
    assert fig.stat().st_size > 1000
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["steps"] == len(pred)
    assert 0 <= result["metrics"]["accuracy"] <= 1
    assert main([*args, "--json", "--stream"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == len(pred)
    assert main(["classify", str(tmp_path / "none.onnx"), str(rec.path)]) == 1


class _Counted:
    """A live source that ends once `expected` events came through it (so a run ends on a
    count, never on an idle timeout), and that a sender can wait on: ``wait_taken(n)`` returns
    once the consumer took n events (flow control by count, no sleeps)."""

    def __init__(self, source: live.Source, expected: int, limit_s: float = 120.0) -> None:
        self.source, self.expected, self.limit_s = source, expected, limit_s
        self.width, self.height = source.width, source.height
        self.taken = 0
        self.failed = False
        self._cond = threading.Condition()

    def packets(self, timeout_s: float) -> Iterator[tuple[dmt22.Events, float] | None]:
        idle = 0.0
        for item in self.source.packets(timeout_s):
            if item is None:
                idle += timeout_s
                if idle > self.limit_s:  # only a stuck run gets here
                    self.failed = True
                    raise AssertionError(f"{self.taken} of {self.expected} events came")
                yield None
                continue
            idle = 0.0
            with self._cond:
                self.taken += len(item[0])
                self._cond.notify_all()
            yield item
            if self.taken >= self.expected:
                return

    def wait_taken(self, n: int) -> None:
        with self._cond:
            ok = self._cond.wait_for(lambda: self.taken >= n or self.failed, self.limit_s)
        assert ok, f"the consumer took {self.taken} of {n} events"
        assert not self.failed, "the run stopped"

    def counts(self) -> dict[str, int]:
        return self.source.counts()

    def close(self) -> None:
        self.source.close()


def test_live_jaer_udp_on_loopback(model: Path, recording: dmt22.Events) -> None:
    """A sender sends the recording as jAER datagrams, at most 16 ahead of what the live loop
    took; the loop classifies every event and loses none (it ends on the count)."""
    clf = Classifier(model)
    per, window = 500, 16  # 16 datagrams of 4 kB: far below any socket buffer
    grams = dmt22._core.jaer_udp_encode(recording, max_events=per)
    source = _Counted(live.JaerUdpSource("127.0.0.1", 0), len(recording))
    address = source.source.address  # type: ignore[attr-defined]
    errors: list[BaseException] = []

    def send() -> None:
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                for k, g in enumerate(grams):
                    source.wait_taken(min((k - window) * per, len(recording)))
                    tx.sendto(g, address)
        except BaseException as e:
            errors.append(e)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    changes: list[tuple[int, str, float]] = []
    summary = live.run(clf, source, on_change=lambda *c: changes.append(c), keep=True)
    sender.join(10)
    assert not errors, errors
    assert summary.counts["lost"] == 0
    assert summary.counts["overflow"] == 0
    assert summary.counts["datagrams"] == len(grams)
    assert summary.events_in == len(recording)
    streamed = Prediction.join(summary.predictions)
    s = clf.stream()
    expected = Prediction.join([s.push(recording), s.finish()])
    np.testing.assert_array_equal(streamed.times, expected.times)
    np.testing.assert_array_equal(streamed.labels, expected.labels)
    np.testing.assert_allclose(streamed.probabilities, expected.probabilities, atol=1e-5)
    assert changes == summary.changes
    assert changes[0][0] == recording.t[0]
    assert all(latency >= 0 for _, _, latency in changes)


def test_replay_udp_sends_every_event_in_order(recording: dmt22.Events) -> None:
    """The replay sender, unpaced, into a plain socket bound to port 0: every datagram comes,
    in order, and decodes to the recording (a short piece: 8 datagrams of 8 kB, a 1 MB buffer)."""
    piece = recording[:8_000]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(30)
        sent = live.replay_udp(piece, "127.0.0.1", rx.getsockname()[1], speed=0, max_events=1000)
        grams = [rx.recv(65536) for _ in range(sent)]
    assert sent == 8
    decoder = dmt22._core.JaerUdpDecoder()
    out = decoder.decode(grams)
    x, y, t, p = (out[k] for k in "xytp")
    assert dmt22.Events(x, y, t, p).equals(piece)
    assert decoder.counts()["lost"] == 0


def test_live_counts_lost_and_reordered_datagrams(recording: dmt22.Events) -> None:
    grams = dmt22._core.jaer_udp_encode(recording[:5000], max_events=500)
    order = [0, 1, 3, 2, 5, 6, 7, 8, 9]  # 2 late (dropped), 4 lost
    decoder = dmt22._core.JaerUdpDecoder()
    out = decoder.decode([grams[i] for i in order] + [b"\x00" * 5])
    x, t = out["x"], out["t"]
    c = decoder.counts()
    assert (c["lost"], c["reordered"], c["malformed"], c["datagrams"]) == (2, 1, 1, 8)
    assert len(x) == 4000
    assert (np.diff(t) >= 0).all()


def test_parse_address() -> None:
    assert live.parse_address("8991", "0.0.0.0") == ("0.0.0.0", 8991)
    assert live.parse_address("10.0.0.2:7777", "0.0.0.0") == ("10.0.0.2", 7777)
    with pytest.raises(ValueError, match="PORT"):
        live.parse_address("host:", "x")
    with pytest.raises(ValueError, match="65535"):
        live.parse_address("70000", "x")


def _listening_ports() -> set[int]:
    """The TCP ports this process listens on (psutil: this process's own sockets only)."""
    import psutil

    me = psutil.Process()
    return {c.laddr.port for c in me.net_connections("tcp") if c.status == psutil.CONN_LISTEN}


@pytest.mark.parametrize("compression", ["NONE", "LZ4", "ZSTD"])
def test_live_from_a_dv_network_server(
    model: Path, recording: dmt22.Events, compression: str
) -> None:
    """dv-processing's NetworkWriter serves the recording in 30 ms packets over TCP, at most 32
    packets ahead of what the live loop took (its queue drops packets beyond 1024)."""
    import time

    dv = require("dv_processing", "dmt22[dev]")
    stream = dv.io.Stream.EventStream(0, "events", "DAVIS240C_test", (240, 180))
    stream.setCompression(getattr(dv.CompressionType, compression))
    before = _listening_ports()
    writer = dv.io.NetworkWriter("127.0.0.1", 0, stream)  # port 0, read back below
    (port,) = _listening_ports() - before
    short = recording[: int(np.searchsorted(recording.t, recording.t[0] + 1_500_000))]
    source = _Counted(live.DvTcpSource("127.0.0.1", port), len(short))
    assert (source.width, source.height) == (240, 180)
    assert source.source.header["compression"] == compression.lower()  # type: ignore[attr-defined]
    packets = _packets(short)
    ends = np.cumsum([len(q) for q in packets])
    errors: list[BaseException] = []

    def send(writer: Any) -> None:
        try:
            for k, packet in enumerate(packets):
                if k >= 32:
                    source.wait_taken(int(ends[k - 32]))
                store = dv.EventStore()
                cols = (packet.x.tolist(), packet.y.tolist(), packet.t.tolist(), packet.p.tolist())
                for x, y, t, p in zip(*cols, strict=True):
                    store.push_back(t, x, y, p)
                writer.writeEvents(store)
        except BaseException as e:
            errors.append(e)

    sender = threading.Thread(target=send, args=(writer,), daemon=True)
    sender.start()
    clf = Classifier(model)
    summary = live.run(clf, source, keep=True)
    sender.join(10)
    assert not errors, errors
    # the source closed its connection; the writer can go once it noticed
    deadline = time.monotonic() + 2
    while writer.getClientCount() and time.monotonic() < deadline:
        time.sleep(0.01)
    del writer
    assert summary.events_in == len(short)
    assert summary.counts["overflow"] == 0
    s = clf.stream()
    expected = Prediction.join([s.push(short), s.finish()])
    np.testing.assert_array_equal(Prediction.join(summary.predictions).labels, expected.labels)


def test_dv_source_errors() -> None:
    # a port held by a socket that does not listen: nobody else can take it, connecting fails
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        with pytest.raises(ConnectionError, match="cannot connect"):
            live.DvTcpSource("127.0.0.1", held.getsockname()[1], connect_timeout_s=0.5)
