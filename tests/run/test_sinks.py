"""Publishing decisions: the message, the sinks' queues and counts, and the real receivers.

The receivers are tools we did not write: a plain UDP socket, Debian's mosquitto broker with a
paho subscriber (stopped and started again mid-stream), rosbags reading the MCAP file. What the
published decisions must equal is computed by ``Classifier.stream()`` on the same events.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from broker import Broker, Subscriber, free_udp_port, udp_bound, wait_for
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.labels import CLASSES
from dmt22.run.decision import SCHEMA, Decision, Decisions, decode, encode
from dmt22.run.infer import Prediction
from dmt22.run.publish import open_sink
from dmt22.run.sinks import CallbackSink, JsonlSink, Publisher, Sink
from helpers import edat24_path, require
from hypothesis import given, settings
from hypothesis import strategies as st

STEP = 30_000


def _prediction(n: int, rois: bool = True, seed: int = 0) -> Prediction:
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.ones(len(CLASSES)), n).astype(np.float32)
    roi = rng.uniform(0, 200, (n, 3)).astype(np.float32) if rois else None
    times = np.arange(n, dtype=np.int64) * STEP + 1_000
    return Prediction(times, probs.argmax(-1), probs, CLASSES, STEP, roi)


def _decisions(n: int, start: int = 0) -> list[Decision]:
    now = time.perf_counter()
    return [
        Decision(i, i * STEP, "Idle", {"Idle": 1.0}, received=now) for i in range(start, start + n)
    ]


# ---------------------------------------------------------------- the message


def test_the_message_says_each_field_of_each_step() -> None:
    pred = _prediction(7)
    numbering = Decisions()
    first = list(numbering.of(_prediction(3), 12.5))
    rest = list(numbering.of(pred, None))
    assert [d.seq for d in first + rest] == list(range(10))  # consecutive across calls
    for i, d in enumerate(rest):
        msg = decode(encode(d.stamped()))
        assert msg["schema"] == SCHEMA == "dmt22.decision/1"
        assert msg["t_us"] == int(pred.times[i]) + STEP  # the step's end
        assert msg["label"] == CLASSES[int(pred.probabilities[i].argmax())]
        assert list(msg["scores"]) == list(CLASSES)
        assert [msg["scores"][c] for c in CLASSES] == pred.probabilities[i].tolist()
        x, y, side = pred.rois[i].tolist()  # type: ignore[union-attr]
        assert msg["roi"] == {"x": x, "y": y, "side": side}
        assert msg["latency_ms"] is None  # no packet decided it: the end of a stream
        assert abs(msg["wall_time"] - time.time()) < 60
    d = first[0].stamped()
    assert d.latency_ms is not None
    assert d.latency_ms > 0
    tbr = list(Decisions().of(_prediction(2, rois=False), None))
    assert decode(encode(tbr[0]))["roi"] is None
    with pytest.raises(ValueError, match="decision"):
        decode(b'{"schema": "other"}')
    with pytest.raises(ValueError, match="decision"):
        decode(b"\xff")


def test_open_sink_reads_every_spec_and_names_a_bad_one(tmp_path: Path) -> None:
    assert open_sink(f"jsonl:{tmp_path / 'a.jsonl'}").name.startswith("jsonl:")
    assert open_sink("udp://127.0.0.1:9").name == "udp://127.0.0.1:9"
    for bad in (
        "jsonl:",
        "mcap:",
        "udp://host",
        "udp://:9",
        "tcp://h:1",
        "file.jsonl",
        "mqtt://h/",
        "mqtt://h/t?qos=2",
        "mqtt://h/t?retain=1",
    ):
        with pytest.raises(ValueError, match="bad sink"):
            open_sink(bad)
    # urllib's own refusals (plain ValueError: exit 70 before) and port 0 are named too
    for bad in ("udp://[::1", "udp://h:99999", "udp://h:abc", "udp://h:0", "mqtt://h:-1/t"):
        with pytest.raises(Dmt22Error, match="bad sink"):
            open_sink(bad)
    with pytest.raises(Dmt22Error, match="NUL"):
        open_sink("jsonl:a\0b")
    require("mcap", "dmt22[mcap]")
    for missing in ("jsonl", "mcap"):  # said before the run, not in a sink's thread
        with pytest.raises(FileNotFoundError, match="no folder"):
            open_sink(f"{missing}:{tmp_path / 'none' / 'd'}")
    require("paho.mqtt.client", "dmt22[mqtt]")
    m: Any = open_sink("mqtt://robot.local/cell/1/decisions?qos=1")
    assert (m.host, m.port, m.topic, m.qos) == ("robot.local", 1883, "cell/1/decisions", 1)


# ---------------------------------------------------------------- never slower, always counted


def test_a_slow_sink_drops_the_oldest_and_counts_without_blocking() -> None:
    taken, release = threading.Event(), threading.Event()
    got: list[int] = []

    def slow(d: Decision) -> None:
        taken.set()
        release.wait(30)
        got.append(d.seq)

    sink = CallbackSink(slow, queue=4).start()
    decisions = _decisions(10)
    sink.offer(decisions[0])
    assert taken.wait(10)  # the thread holds decision 0; the queue is empty
    start = time.perf_counter()
    for d in decisions[1:]:
        sink.offer(d)  # 1..9 into a queue of 4: 1..5 are dropped, oldest first
    assert time.perf_counter() - start < 0.5  # offering never waits for the sink
    release.set()
    sink.close()
    assert got == [0, 6, 7, 8, 9]
    assert sink.counts() == {"offered": 10, "sent": 5, "dropped": 5, "failed": 0}


def test_a_failing_or_unopenable_sink_counts_and_the_rest_go_on(tmp_path: Path) -> None:
    def odd_fails(d: Decision) -> None:
        if d.seq % 2:
            raise OSError("the robot hung up")

    flaky = CallbackSink(odd_fails)
    with pytest.raises(BadFileError, match="is a folder"):  # a folder given: refused at once
        JsonlSink(str(tmp_path))
    dead = JsonlSink(str(tmp_path / "late"))
    (tmp_path / "late").mkdir()  # a folder there by the time the thread opens it
    good = JsonlSink(str(tmp_path / "ok.jsonl"))
    pub = Publisher([flaky, dead, good])
    for d in _decisions(6):
        pub.publish(d)
    pub.close()
    assert flaky.counts() == {"offered": 6, "sent": 3, "dropped": 0, "failed": 3}
    assert "the robot hung up" in (flaky.error or "")
    assert dead.counts()["sent"] == 0
    assert dead.counts()["dropped"] == 6
    assert "IsADirectoryError" in (dead.error or "")
    lines = (tmp_path / "ok.jsonl").read_bytes().splitlines()
    assert [decode(x)["seq"] for x in lines] == list(range(6))
    summary = pub.summary()
    assert "sent 3 of 6, dropped 0, failed 3" in summary[0]
    assert "sent 0 of 6, dropped 6" in summary[1]
    assert summary[2].endswith("sent 6 of 6, dropped 0, failed 0")


def test_a_jsonl_sink_replaces_a_symlink_and_streams_into_a_fifo(tmp_path: Path) -> None:
    import os

    outside = tmp_path / "outside.txt"
    outside.write_text("not yours")
    link = tmp_path / "link.jsonl"
    link.symlink_to(outside)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    sinks = [JsonlSink(str(link)), JsonlSink(str(fifo))]
    pub = Publisher(sinks)
    for d in _decisions(4):
        pub.publish(d)
    pub.close()
    reader.join(10)
    assert outside.read_text() == "not yours"  # before: the decisions went into it
    assert not link.is_symlink()
    assert [decode(x)["seq"] for x in link.read_bytes().splitlines()] == [0, 1, 2, 3]
    assert fifo.is_fifo()
    assert [decode(x)["seq"] for x in got[0].splitlines()] == [0, 1, 2, 3]
    assert JsonlSink("/dev/null").name == "jsonl:/dev/null"  # a device: written as a stream
    require("mcap", "dmt22[mcap]")
    with pytest.raises(BadFileError, match="is a folder"):  # refused now, not in the thread
        open_sink(f"mcap:{tmp_path}")


def test_a_closed_sink_counts_what_comes_late() -> None:
    sink: Sink = CallbackSink(lambda d: None).start()
    sink.close()
    sink.offer(_decisions(1)[0])
    assert sink.counts() == {"offered": 1, "sent": 0, "dropped": 1, "failed": 0}


def test_the_mcap_file_appears_only_when_complete(tmp_path: Path) -> None:
    require("mcap", "dmt22[mcap]")
    target = tmp_path / "d.mcap"
    sink = open_sink(f"mcap:{target}").start()
    for d in Decisions().of(_prediction(5), None):
        sink.offer(d)
    wait_for(lambda: sink.sent == 5, "the MCAP sink")
    assert not target.exists()
    assert [p.name.endswith(".part") for p in tmp_path.iterdir()] == [True]
    sink.close()
    sink.close()  # a second close does nothing
    assert [p.name for p in tmp_path.iterdir()] == ["d.mcap"]
    assert _read_mcap(target)[0] == list(range(5))


@settings(max_examples=200, deadline=None)
@given(
    seq=st.integers(0, 2**40),
    wall=st.floats(0, 2**31 - 1, allow_nan=False),  # ROS 2 time: int32 seconds
    scores=st.dictionaries(
        st.text(st.characters(codec="utf-8", exclude_characters="\0"), max_size=12),
        st.floats(0, 1, width=32),
        max_size=7,
    ),
    roi=st.none() | st.tuples(*[st.floats(-1e4, 1e4, allow_nan=False)] * 3),
)
def test_the_mcap_messages_are_the_bytes_ros2s_own_encoder_writes(
    seq: int, wall: float, scores: dict[str, float], roi: tuple[float, ...] | None
) -> None:
    """dmt22 encodes Classification and Detection2D as CDR itself (fast enough to send on the
    classifying thread); mcap-ros2-support's encoder, reading the same message definitions,
    gives the same bytes for any decision: every string length and alignment."""
    require("mcap_ros2", "dmt22[dev]")
    from dmt22.run import ros2
    from dmt22.run.decision import Roi
    from mcap_ros2._dynamic import serialize_dynamic

    d = Decision(seq, 0, "x", scores, None if roi is None else Roi(*roi), wall_time=wall)
    for msgtype, dicts, cdr in (
        ("vision_msgs/msg/Classification", ros2.classification, ros2.classification_cdr),
        ("vision_msgs/msg/Detection2D", ros2.detection, ros2.detection_cdr),
    ):
        if msgtype.endswith("Detection2D") and roi is None:
            continue
        theirs = serialize_dynamic(msgtype, ros2.schema_text(msgtype))[msgtype]
        assert cdr(d) == theirs(dicts(d)), msgtype


def _read_mcap(path: Path) -> tuple[list[int], list[Any], list[Any]]:
    """The seqs, Classifications and Detection2Ds of an MCAP file, read by rosbags."""
    require("rosbags", "dmt22[dev]")
    from rosbags.highlevel import AnyReader

    seqs, classes, hands = [], [], []
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types.get("/dmt22/classification") == "vision_msgs/msg/Classification"
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/dmt22/classification":
                classes.append(msg)
            else:
                assert conn.topic == "/dmt22/hand"
                assert conn.msgtype == "vision_msgs/msg/Detection2D"
                hands.append(msg)
                seqs.append(int(msg.id))
    return seqs, classes, hands


# ---------------------------------------------------------------- MQTT: a real broker


@pytest.mark.parametrize("qos", [0, 1])
def test_mqtt_through_a_broker_restart(tmp_path: Path, qos: int) -> None:
    """50 decisions, the broker stopped, 30 while it is down, restarted, 20 more. QoS 1 loses
    none (paho holds them, sends them again); QoS 0 loses exactly the 30, and counts them."""
    require("paho.mqtt.client", "dmt22[mqtt]")
    from dmt22.run.mqtt import MqttSink

    broker = Broker(tmp_path)
    broker.start()
    robot = Subscriber(broker.port, "cell/decisions")
    sink = MqttSink("127.0.0.1", broker.port, "cell/decisions", qos=qos).start()
    try:
        wait_for(lambda: sink.connects == 1, "the sink's connection")
        for d in _decisions(50):
            sink.offer(d)
        wait_for(lambda: len(_seqs(robot)) == 50, "the first 50")
        broker.stop()
        wait_for(lambda: sink.disconnects == 1, "the sink to see the broker go")
        for d in _decisions(30, start=50):
            sink.offer(d)
        wait_for(lambda: sink.sent + sink.failed == 80, "the 30 handed on")
        broker.start()
        wait_for(lambda: sink.connects == 2 and robot.connects == 2, "both to reconnect")
        for d in _decisions(20, start=80):
            sink.offer(d)
        sink.close()
        expect = list(range(100)) if qos else [*range(50), *range(80, 100)]
        wait_for(lambda: len(_seqs(robot)) >= len(expect), "all")
        time.sleep(0.2)  # nothing more comes
        assert sorted(_seqs(robot)) == expect
        c = sink.counts()
        assert (c["offered"], c["sent"], c["dropped"]) == (100, len(expect), 0)
        assert c["failed"] == c["refused"] == 100 - len(expect)
        assert c["sent"] + c["dropped"] + c["failed"] == c["offered"]  # every one accounted for
        assert c["connects"] == 2
        (line,) = Publisher([sink]).summary()  # what dmt22 live prints says the same
        assert f"sent {len(expect)} of 100, dropped 0, failed {100 - len(expect)}" in line
        assert f"refused {100 - len(expect)}" in line
    finally:
        robot.close()
        broker.stop()


def _seqs(robot: Subscriber) -> set[int]:
    """The seqs the subscriber got (QoS 1 may bring one twice, with its DUP flag)."""
    return {decode(m)["seq"] for m in list(robot.received)}


# ---------------------------------------------------------------- a live run, every sink


@pytest.fixture(scope="module")
def model(rn_roi_run: Path) -> Path:
    require("onnxruntime", "dmt22[onnx]")
    return rn_roi_run / "model.onnx"


def _expected(clf: Any, events: dmt22.Events) -> list[Decision]:
    s = clf.stream()
    return list(Decisions().of(Prediction.join([s.push(events), s.finish()]), None))


def _assert_same(messages: list[dict[str, Any]], expected: list[Decision], where: str) -> None:
    assert [m["seq"] for m in messages] == [d.seq for d in expected], where
    for m, d in zip(messages, expected, strict=True):
        want = decode(encode(d))
        assert (m["schema"], m["t_us"], m["label"], m["roi"]) == (
            SCHEMA,
            want["t_us"],
            want["label"],
            want["roi"],
        ), where
        np.testing.assert_allclose(
            [m["scores"][c] for c in CLASSES], [want["scores"][c] for c in CLASSES], atol=1e-5
        )


def test_live_publishes_the_streams_decisions_to_every_sink(model: Path, tmp_path: Path) -> None:
    """A real EDAT24 recording replayed as jAER UDP at real time; one live run publishes to a
    JSON-lines file, a UDP socket, an MQTT subscriber (QoS 1), an MCAP file and a callback;
    each gets the decisions Classifier.stream() makes of the same events, in order."""
    require("paho.mqtt.client", "dmt22[mqtt]")
    require("mcap", "dmt22[mcap]")
    from dmt22.run import live
    from dmt22.run.infer import Classifier

    clf = Classifier(model)
    events = dmt22.io.read(edat24_path("pick"))
    broker = Broker(tmp_path)
    broker.start()
    robot = Subscriber(broker.port, "cell/decisions")
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    jsonl, mcap = tmp_path / "d.jsonl", tmp_path / "d.mcap"
    specs = [
        f"jsonl:{jsonl}",
        f"udp://127.0.0.1:{rx.getsockname()[1]}",
        f"mqtt://127.0.0.1:{broker.port}/cell/decisions?qos=1",
        f"mcap:{mcap}",
    ]
    called: list[Decision] = []
    source = live.JaerUdpSource("127.0.0.1", 0)
    result: list[Any] = []
    runner = threading.Thread(
        target=lambda: result.append(
            live.run(
                clf,
                source,
                idle_timeout_s=1.5,
                publish=[open_sink(s) for s in specs],
                on_decision=called.append,
            )
        )
    )
    runner.start()
    try:
        live.replay_udp(events, *source.address, speed=1.0)
        runner.join(60)
        assert result, "the live run did not end"
        summary = result[0]
        assert summary.counts["lost"] == summary.counts["overflow"] == 0
        assert summary.events_in == len(events)
        expected = _expected(clf, events)
        n = len(expected)
        assert n == summary.steps > 30
        for sink in summary.sinks:
            c = sink.counts()
            assert (c["offered"], c["sent"], c["dropped"], c["failed"]) == (n, n, 0, 0), sink.name
        grams = [json.loads(rx.recv(65536)) for _ in range(n)]
        _assert_same(grams, expected, "udp")
        _assert_same([decode(x) for x in jsonl.read_bytes().splitlines()], expected, "jsonl")
        wait_for(lambda: len(robot.received) >= n, "the MQTT subscriber")
        _assert_same([decode(m) for m in robot.received], expected, "mqtt")
        _assert_same([decode(encode(d)) for d in called], expected, "callback")
        # latency: reception -> published, on every decision a packet decided
        assert all(g["latency_ms"] is None or g["latency_ms"] >= 0 for g in grams)
        assert sum(g["latency_ms"] is not None for g in grams) >= n - 10  # the end decides ~6
        seqs, classes, hands = _read_mcap(mcap)
        assert seqs == list(range(n))
        for msg, d in zip(classes, expected, strict=True):
            assert [h.class_id for h in msg.results] == list(CLASSES)
            np.testing.assert_allclose(
                [h.score for h in msg.results], [d.scores[c] for c in CLASSES], atol=1e-5
            )
            assert msg.header.frame_id == "dmt22_sensor"
        for msg, d in zip(hands, expected, strict=True):
            assert d.roi is not None
            box = msg.bbox
            assert (box.center.position.x, box.center.position.y) == (d.roi.x, d.roi.y)
            assert box.size_x == box.size_y == d.roi.side
    finally:
        rx.close()
        robot.close()
        broker.stop()


def test_cli_classify_publishes_offline(model: Path, tmp_path: Path, capsys: Any) -> None:
    """dmt22 classify --publish, streamed and whole: the decisions of the stream (or of
    predict), to a JSON-lines file and an MCAP file; jsonl:- takes stdout."""
    require("mcap", "dmt22[mcap]")
    from dmt22.cli import main
    from dmt22.run.infer import Classifier

    clf = Classifier(model)
    path = edat24_path("place")
    events = dmt22.io.read(path)
    jsonl, mcap = tmp_path / "s.jsonl", tmp_path / "s.mcap"
    args = ["classify", str(model), str(path), "--stream"]
    assert main([*args, "--publish", f"jsonl:{jsonl}", "--publish", f"mcap:{mcap}"]) == 0
    expected = _expected(clf, events)
    _assert_same([decode(x) for x in jsonl.read_bytes().splitlines()], expected, "jsonl")
    assert _read_mcap(mcap)[0] == list(range(len(expected)))
    out = capsys.readouterr().out
    assert f"published to jsonl:{jsonl}: sent {len(expected)} of {len(expected)}" in out
    # the whole recording at once: predict's decisions; stdout holds only the messages
    assert main(["classify", str(model), str(path), "--publish", "jsonl:-"]) == 0
    captured = capsys.readouterr()
    whole = list(Decisions().of(clf.predict(events), None))
    _assert_same([decode(x) for x in captured.out.splitlines()], whole, "stdout")
    assert "published to jsonl:-" in captured.err
    assert main(["classify", str(model), str(path), "--publish", "ftp://x"]) == 1


def test_cli_live_publishes_a_replayed_recording(model: Path, tmp_path: Path, capsys: Any) -> None:
    """dmt22 live --publish jsonl:... --publish udp://..., fed by dmt22 replay: the file and
    the socket get the stream's decisions, and the summary says what each sink sent."""
    from dmt22.cli import main
    from dmt22.run.infer import Classifier

    path = edat24_path("screw")
    port = free_udp_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    jsonl = tmp_path / "live.jsonl"
    args = ["live", str(model), "--udp", f"127.0.0.1:{port}", "--idle-timeout", "1.5"]
    args += ["--publish", f"jsonl:{jsonl}", "--publish", f"udp://127.0.0.1:{rx.getsockname()[1]}"]
    status: list[int] = []
    runner = threading.Thread(target=lambda: status.append(main(args)))
    runner.start()
    try:
        wait_for(lambda: udp_bound(port), "dmt22 live to listen")
        assert main(["replay", str(path), "--udp", f"127.0.0.1:{port}"]) == 0
        runner.join(60)
        assert status == [0]
        expected = _expected(Classifier(model), dmt22.io.read(path))
        n = len(expected)
        _assert_same([decode(x) for x in jsonl.read_bytes().splitlines()], expected, "jsonl")
        _assert_same([json.loads(rx.recv(65536)) for _ in range(n)], expected, "udp")
        out = capsys.readouterr().out
        for name in (f"jsonl:{jsonl}", f"udp://127.0.0.1:{rx.getsockname()[1]}"):
            assert f"published to {name}: sent {n} of {n}, dropped 0, failed 0" in out
        assert "received -> published median" in out
    finally:
        rx.close()


def test_the_robot_side_udp_example_acts_on_the_label(tmp_path: Path) -> None:
    """examples/robot_udp.py as a robot runs it: it reads decisions, says a gap in seq, and
    slows the robot while the hands work."""
    import subprocess
    import sys

    example = Path(__file__).resolve().parents[2] / "examples" / "robot_udp.py"
    port = free_udp_port()
    robot = subprocess.Popen(
        [sys.executable, "-u", str(example), str(port)], stdout=subprocess.PIPE, text=True
    )
    try:
        wait_for(lambda: udp_bound(port), "the example to listen")
        sink = open_sink(f"udp://127.0.0.1:{port}").start()
        for d in (
            Decision(0, STEP, "Idle", {"Idle": 0.9, "Screw": 0.1}),
            Decision(2, 3 * STEP, "Screw", {"Idle": 0.2, "Screw": 0.8}),
        ):
            sink.offer(d)
        sink.close()
        assert robot.stdout is not None
        lines = [robot.stdout.readline().strip() for _ in range(3)]
    finally:
        robot.kill()
        robot.wait(10)
        if robot.stdout is not None:
            robot.stdout.close()
    assert lines == [
        "Idle    p=0.90 -> robot speed full",
        "lost 1 decisions",
        "Screw   p=0.80 -> robot speed reduced",
    ]


def test_the_robot_side_mqtt_example_acts_on_the_label(tmp_path: Path) -> None:
    """examples/robot_mqtt.py subscribed to a real broker: it acts on what the sink publishes."""
    require("paho.mqtt.client", "dmt22[mqtt]")
    import subprocess
    import sys

    broker = Broker(tmp_path)
    broker.start()
    example = Path(__file__).resolve().parents[2] / "examples" / "robot_mqtt.py"
    robot = subprocess.Popen(
        [sys.executable, "-u", str(example), "127.0.0.1", "cell/decisions", str(broker.port)],
        stdout=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    assert robot.stdout is not None
    reader = threading.Thread(target=lambda: lines.extend(iter(robot.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    sink = open_sink(f"mqtt://127.0.0.1:{broker.port}/cell/decisions?qos=1").start()
    try:
        seq = 0
        while not lines:  # until the example has subscribed and acted on one
            sink.offer(Decision(seq, STEP, "Place", {"Place": 1.0}))
            seq += 1
            assert seq < 500, "the example never acted"
            time.sleep(0.05)
        sink.offer(Decision(seq, STEP, "Idle", {"Idle": 1.0}))
        wait_for(lambda: any("Idle" in x for x in lines), "the example to act on Idle")
    finally:
        sink.close()
        robot.kill()
        robot.wait(10)
        reader.join(10)
        robot.stdout.close()
        broker.stop()
    assert lines[0].split()[1:] == ["Place", "->", "robot", "speed", "reduced"]
    assert lines[-1].split() == [str(seq), "Idle", "->", "robot", "speed", "full"]


def test_the_udp_sink_sends_on_the_offering_thread_without_waiting() -> None:
    """UDP is inline: the datagram is in the receiver's socket when offer() returns, no thread
    of its own; offered to a socket nobody reads, 5,000 decisions never wait (the kernel drops
    what overflows the receiver, which UDP does not tell a sender)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        sink = open_sink(f"udp://127.0.0.1:{rx.getsockname()[1]}")
        assert sink.inline
        threads = threading.active_count()
        sink.start()
        assert threading.active_count() == threads
        first = Decision(0, STEP, "Idle", {"Idle": 1.0}, received=time.perf_counter())
        sink.offer(first)
        rx.setblocking(False)
        assert decode(rx.recv(65536))["seq"] == 0  # already there
        assert sink.latencies.count == 1
        start = time.perf_counter()
        for d in _decisions(5_000, start=1):
            sink.offer(d)
        assert time.perf_counter() - start < 5.0
        sink.close()
        sink.offer(first)  # after close: counted, not sent
    c = sink.counts()
    assert c == {"offered": 5_002, "sent": 5_001, "dropped": 1, "failed": 0}


def test_a_file_mqtt_and_mcap_send_inline_and_a_stream_keeps_its_thread(tmp_path: Path) -> None:
    """A send that cannot wait runs on the offering thread (the line is in the file when
    offer() returns, no thread started); a JSON-lines FIFO, whose reader may be slow, and a
    callback keep a thread of their own."""
    import os

    from dmt22.run.mqtt import MqttSink
    from dmt22.run.ros2 import McapSink

    require("paho.mqtt.client", "dmt22[mqtt]")
    require("mcap", "dmt22[mcap]")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert not JsonlSink(str(fifo)).inline
    assert not CallbackSink(lambda d: None).inline
    assert MqttSink.inline
    assert McapSink.inline
    path = tmp_path / "d.jsonl"
    sink = JsonlSink(str(path))
    assert sink.inline
    threads = threading.active_count()
    sink.start()
    mcap = McapSink(tmp_path / "d.mcap").start()
    assert threading.active_count() == threads
    for d in _decisions(3):
        sink.offer(d)
        mcap.offer(d)
        assert decode(path.read_bytes().splitlines()[-1])["seq"] == d.seq  # already there
    assert (sink.sent, mcap.sent) == (3, 3)
    sink.close()
    mcap.close()
    assert len(_read_mcap(tmp_path / "d.mcap")[1]) == 3


def test_an_inline_sink_that_cannot_open_drops_and_counts() -> None:
    sink = open_sink("udp://no-such-host.invalid:9")
    pub = Publisher([sink])
    for d in _decisions(3):
        pub.publish(d)
    pub.close()
    assert sink.counts() == {"offered": 3, "sent": 0, "dropped": 3, "failed": 0}
    assert "gaierror" in (sink.error or "")


def test_mqtt_qos0_to_a_broker_that_stops_reading_stays_bounded(tmp_path: Path) -> None:
    """mosquitto frozen (SIGSTOP: connected, reading nothing): once the sockets' buffers are
    full, paho's queue of messages to write would grow with every decision; the sink holds at
    most `queue` of them and refuses the rest, counted. Thawed, what it held is written, and
    sent + dropped + failed is every decision."""
    require("paho.mqtt.client", "dmt22[mqtt]")
    import os
    import signal

    from dmt22.run.mqtt import MqttSink

    broker = Broker(tmp_path)
    broker.start()
    sink = MqttSink("127.0.0.1", broker.port, "cell/decisions", qos=0, queue=64).start()
    assert broker._proc is not None
    pid = broker._proc.pid
    try:
        wait_for(lambda: sink.connects == 1, "the sink's connection")
        os.kill(pid, signal.SIGSTOP)
        n = 0
        while sink.refused == 0:  # until the buffers are full and the sink refuses
            for d in _decisions(32, start=n):
                sink.offer(d)
            n += 32
            wait_for(lambda: not sink._queue, "the sink to hand them on")
            assert n < 200_000, "never refused"
            assert len(sink._held) <= 64
        os.kill(pid, signal.SIGCONT)
        sink.close()
        c = sink.counts()
        assert c["offered"] == n
        assert c["sent"] + c["dropped"] + c["failed"] == n
        assert c["failed"] == c["refused"] + c["unwritten"]
        assert c["refused"] > 0
        assert len(sink._held) == 0
    finally:
        os.kill(pid, signal.SIGCONT)
        broker.stop()
