"""ROS bags written by rosbags' own writers (ROS 1 .bag; ROS 2 sqlite3 and mcap, as folders and
as lone files) from a real EDAT24 recording, read back event for event against the source.

The messages are ``dvs_msgs/EventArray`` and ``prophesee_event_msgs/EventArray``, 30 ms of
events each as the drivers publish them, stamped on the sensor clock.
"""

from __future__ import annotations

import itertools
import struct
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from dmt22 import _core
from dmt22.cli import main
from dmt22.io import ros
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import edat24_path, require

rosbags = require("rosbags", "dmt22[ros]")
Writer1 = require("rosbags.rosbag1", "dmt22[ros]").Writer
rosbag2 = require("rosbags.rosbag2", "dmt22[ros]")
StoragePlugin, Writer2 = rosbag2.StoragePlugin, rosbag2.Writer

#: The events of the source recording used (a real recording, cut to keep the test short).
N = 60_000


@pytest.fixture(scope="module")
def source() -> dmt22.Events:
    events = dmt22.io.read(edat24_path("pick"))
    return events[:N]


def messages(ts: Any, msgtype: str, events: dmt22.Events) -> list[tuple[int, Any]]:
    """(stamp in ns, message) of 30 ms each, as a driver publishes them."""
    types = ts.types
    pkg = msgtype.split("/")[0]
    event, array = types[f"{pkg}/msg/Event"], types[msgtype]
    header, time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    cuts = np.searchsorted(events.t, np.arange(events.t[0], events.t[-1] + 30_000, 30_000))
    out = []
    for k, (a, b) in enumerate(itertools.pairwise(cuts)):
        evs = [
            event(
                x=int(events.x[i]),
                y=int(events.y[i]),
                ts=time(
                    sec=int(events.t[i]) // 1_000_000, nanosec=int(events.t[i]) % 1_000_000 * 1000
                ),
                polarity=bool(events.p[i]),
            )
            for i in range(a, b)
        ]
        t_end = int(events.t[b - 1]) if b > a else int(events.t[a])
        stamp = time(sec=t_end // 1_000_000, nanosec=t_end % 1_000_000 * 1000)
        msg = array(
            header=header(seq=k, stamp=stamp, frame_id="camera")
            if "seq" in header.__dataclass_fields__
            else header(stamp=stamp, frame_id="camera"),
            height=events.height,
            width=events.width,
            events=evs,
        )
        out.append((t_end * 1000, msg))
    return out


def write_ros1(path: Path, events: dmt22.Events, msgtype: str, topic: str = "/dvs/events") -> Path:
    ts = ros.typestore("ros1_noetic")
    with Writer1(path) as w:
        conn = w.add_connection(topic, msgtype, typestore=ts)
        for stamp, msg in messages(ts, msgtype, events):
            w.write(conn, stamp, ts.serialize_ros1(msg, msgtype))
    return path


def write_ros2(
    path: Path, events: dmt22.Events, msgtype: str, plugin: Any, little_endian: bool = True
) -> Path:
    ts = ros.typestore()
    with Writer2(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection("/dvs/events", msgtype, typestore=ts)
        other = w.add_connection("/imu", "std_msgs/msg/String", typestore=ts)
        for stamp, msg in messages(ts, msgtype, events):
            w.write(conn, stamp, ts.serialize_cdr(msg, msgtype, little_endian=little_endian))
        w.write(
            other,
            1,
            ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"),
        )
    return path


def same(events: dmt22.Events, source: dmt22.Events) -> None:
    assert events.sensor == source.sensor
    for k in "xytp":
        assert np.array_equal(getattr(events, k), getattr(source, k)), k


@pytest.mark.parametrize(
    "msgtype", ["dvs_msgs/msg/EventArray", "prophesee_event_msgs/msg/EventArray"]
)
def test_ros1_bag_reads_event_for_event(tmp_path: Path, source: dmt22.Events, msgtype: str) -> None:
    path = write_ros1(tmp_path / "rec.bag", source, msgtype)
    assert path.read_bytes().startswith(b"#ROSBAG V2.0\n")
    assert dmt22.io.detect_format(path) == "ros"
    same(dmt22.io.read(path), source)
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000))
    assert np.array_equal(np.concatenate([c.t for c in chunks]), source.t)
    info = dmt22.io.info(path)
    assert info["topic"] == "/dvs/events"
    assert info["topics"]["/dvs/events"][0].endswith("EventArray")
    assert info["events"] == len(source)


@pytest.mark.parametrize("plugin", ["SQLITE3", "MCAP"])
def test_ros2_bags_read_as_folders_and_lone_files(
    tmp_path: Path, source: dmt22.Events, plugin: str, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = write_ros2(tmp_path / "rec", source, "dvs_msgs/msg/EventArray", StoragePlugin[plugin])
    same(dmt22.io.read(folder), source)
    same(dmt22.io.read(folder, topic="/dvs/events"), source)
    lone = next(folder.glob("*.db3" if plugin == "SQLITE3" else "*.mcap"))
    same(dmt22.io.read(lone), source)
    assert main(["info", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "topic /imu" in out
    assert "dvs_msgs/msg/EventArray" in out
    kept = tmp_path / "kept.aedat4"
    assert main(["filter", str(folder), "--topic", "/dvs/events", "-o", str(kept)]) == 0
    assert dmt22.io.sensor_of(kept)[:2] == source.sensor
    with pytest.raises(ValueError, match="no topic /nope; the topics are"):
        dmt22.io.read(folder, topic="/nope")
    with pytest.raises(ValueError, match="topic /imu holds std_msgs/msg/String"):
        dmt22.io.read(folder, topic="/imu")


def test_big_endian_ros2_messages_read_through_rosbags_deserializer(
    tmp_path: Path, source: dmt22.Events
) -> None:
    part = source[:6_000]
    bag = write_ros2(
        tmp_path / "be", part, "dvs_msgs/msg/EventArray", StoragePlugin.MCAP, little_endian=False
    )
    same(dmt22.io.read(bag), part)


def packet_bag(
    path: Path,
    chunks: list[bytes],
    encoding: str | list[str] = "evt3",
    bases: list[int] | None = None,
) -> Path:
    """A ROS 2 bag of event_camera_msgs/EventPacket messages, one per chunk of bytes.

    `encoding`: of every message, or of each; `bases`: each one's ``time_base`` (ns; default 0).
    """
    encodings = [encoding] * len(chunks) if isinstance(encoding, str) else encoding
    ts = ros.typestore()
    packet = ts.types["event_camera_msgs/msg/EventPacket"]
    header, time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    with Writer2(path, version=9) as w:
        conn = w.add_connection("/event_camera/events", ros.PACKET, typestore=ts)
        for k, data in enumerate(chunks):
            msg = packet(
                header=header(stamp=time(sec=k, nanosec=0), frame_id="cam"),
                height=180,
                width=240,
                seq=k,
                time_base=bases[k] if bases else 0,
                encoding=encodings[k],
                is_bigendian=False,
                events=np.frombuffer(data, np.uint8),
            )
            w.write(conn, k + 1, ts.serialize_cdr(msg, ros.PACKET))
    return path


def test_evt3_packets_read_as_faery_reads_the_stream(tmp_path: Path, source: dmt22.Events) -> None:
    faery = require("faery", "dmt22[dev]")
    ev = np.zeros(len(source), faery.EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["on"] = source.t, source.x, source.y, source.p
    raw = tmp_path / "camera.raw"
    # the sensor's own times in the words, as the camera sends them (no faery t0 line)
    faery.events_stream_from_array(ev, (240, 180)).to_file(str(raw), version="evt3", zero_t0=False)
    data = raw.read_bytes()
    start = 0
    while data[start : start + 1] == b"%":
        start = data.index(b"\n", start) + 1
    assert b"t0" not in data[:start]
    words = data[start:]
    # packets cut at uneven word counts, so vectors and time words straddle packet ends
    rng = np.random.default_rng(5)
    cuts = np.sort(rng.choice(len(words) // 2, 40, replace=False)) * 2
    chunks = [words[a:b] for a, b in itertools.pairwise([0, *cuts.tolist(), len(words)])]
    bag = packet_bag(tmp_path / "packets", chunks)
    events = dmt22.io.read(bag)
    theirs = faery.events_stream_from_file(str(raw)).to_array()
    assert events.sensor == (240, 180)
    for k, col in (("t", "t"), ("x", "x"), ("y", "y"), ("p", "on")):
        assert np.array_equal(getattr(events, k), theirs[col]), k
    same(events, source)
    assert dmt22.io.info(bag)["topics"]["/event_camera/events"][1] == len(chunks)


def cmp_flush(
    words: list[int],
    want: dict[str, list[int]],
    group: tuple[int, int, int, int],
    mask: int,
    t0_us: int,
) -> None:
    """Write the events of `group` (offset, x, p, y // 8; the rows set in `mask`) as words."""
    off, gx, gp, band = group
    rows = [band * 8 + i for i in range(8) if mask >> i & 1]
    if len(rows) == 1:
        words.append(0x3000 | gp << 11 | rows[0])
    else:
        words.extend([0x4000 | gp << 11 | band * 8, 0x5000 | mask])
    for r in rows:
        want["x"].append(gx)
        want["y"].append(r)
        want["t"].append(t0_us + off)
        want["p"].append(gp)


def libcaer_cmp_packets(
    events: dmt22.Events, base_ns: int, span_us: int
) -> tuple[list[bytes], list[int], dict[str, np.ndarray]]:
    """The events packed in libcaer_cmp words, one packet per `span_us` of events.

    Written from the encoding's word table (code in bits 15-12: 0 TIME_HIGH, 1 TIME_LOW,
    2 ADDR_X, 3 ADDR_Y with polarity bit 11, 4 VECT_BASE_Y with polarity bit 11, 5 VECT_8),
    not with dmt22: the events of one time, x and polarity in one 8-row band of y become a
    vector (a lone one an ADDR_Y word), as libcaer_driver packs them; x is written only when
    it changes, also across packets, so the decoder's state must carry. ``time_base`` is the
    packet's first sensor time in ns plus `base_ns`. Returns the packets, their time bases
    and the events a decoder must give (a vector's rows in ascending y, repeats in it once).
    """
    cuts = np.searchsorted(events.t, np.arange(events.t[0], events.t[-1] + span_us, span_us))
    # and packets that start on the x the last one ended on: their first words are not ADDR_X
    same_x = np.flatnonzero(np.diff(events.x.astype(np.int64)) == 0) + 1
    cuts = np.union1d(cuts, same_x[:: max(1, len(same_x) // 20)])
    packets, bases = [], []
    want: dict[str, list[int]] = {"x": [], "y": [], "t": [], "p": []}
    x_now = -1
    for a, b in itertools.pairwise(cuts.tolist()):
        if a == b:
            continue
        t0 = int(events.t[a])
        words: list[int] = []
        high = low = 0
        group: tuple[int, int, int, int] | None = None  # (offset, x, p, y // 8)
        mask = 0

        for i in range(a, b):
            off, x, y = int(events.t[i]) - t0, int(events.x[i]), int(events.y[i])
            key = (off, x, int(events.p[i]), y // 8)
            if key != group:
                if group is not None:
                    cmp_flush(words, want, group, mask, t0 + base_ns // 1000)
                if off >> 12 != high:
                    high = off >> 12
                    words.append(high)
                if off & 0xFFF != low:
                    low = off & 0xFFF
                    words.append(0x1000 | low)
                if x != x_now:
                    x_now = x
                    words.append(0x2000 | x)
                group, mask = key, 0
            mask |= 1 << (y % 8)
        assert group is not None
        cmp_flush(words, want, group, mask, t0 + base_ns // 1000)
        packets.append(np.asarray(words, "<u2").tobytes())
        bases.append(t0 * 1000 + base_ns)
    return packets, bases, {k: np.asarray(v) for k, v in want.items()}


def test_libcaer_cmp_packets_decode_with_state_across_packets(
    tmp_path: Path, source: dmt22.Events
) -> None:
    # the ROS clock of a driver started in December 2023 as the base, with its nanoseconds
    base = 1_702_669_729_123_456_789
    packets, bases, want = libcaer_cmp_packets(source, base, span_us=10_000)
    assert len(packets) > 50
    codes = np.concatenate([np.frombuffer(p, "<u2") >> 12 for p in packets])
    assert {0, 1, 2, 3, 4, 5} <= set(codes.tolist())  # every kind of word is there
    assert sum(np.frombuffer(p, "<u2")[0] >> 12 != 2 for p in packets) >= 10  # x carried over
    bag = packet_bag(tmp_path / "cmp", packets, encoding="libcaer_cmp", bases=bases)
    events = dmt22.io.read(bag)
    assert events.sensor == (240, 180)
    for k in "xytp":
        assert np.array_equal(getattr(events, k), want[k]), k
    # the real recording has few repeats in a vector: nearly every source event is there
    assert len(events) > 0.99 * len(source)
    chunks = list(dmt22.io.iter_chunks(bag, step_us=30_000))
    assert np.array_equal(np.concatenate([c.t for c in chunks]), events.t)
    kept = tmp_path / "kept.npz"
    assert main(["filter", str(bag), "-o", str(kept)]) == 0


def test_bad_packets_are_refused_naming_the_packet(tmp_path: Path) -> None:
    bag = packet_bag(tmp_path / "cmp", [b"\x00\x20\x23\x61"], encoding="libcaer_cmp")
    with pytest.raises(ValueError, match=r"packet 0: at byte 2: libcaer_cmp word 0x6123 has code"):
        dmt22.io.read(bag)
    bag = packet_bag(tmp_path / "mixed", [b"\x00\x20", b"\x00" * 8], ["libcaer_cmp", "libcaer"])
    with pytest.raises(ValueError, match="packet 1 is encoded as 'libcaer', not 'libcaer_cmp'"):
        dmt22.io.read(bag, topic="/event_camera/events")
    bag = packet_bag(tmp_path / "other", [b"\x00\x20"], encoding="mono")
    with pytest.raises(ValueError, match="encoding 'mono', not one dmt22 decodes"):
        dmt22.io.read(bag)


@pytest.mark.parametrize("kind", ["arrays", "packets"])
def test_chunks_are_cut_by_the_one_rule_and_joined_are_the_read(
    tmp_path: Path, source: dmt22.Events, kind: str
) -> None:
    if kind == "arrays":
        bag = write_ros1(tmp_path / "rec.bag", source, "dvs_msgs/msg/EventArray")
    else:
        faery = require("faery", "dmt22[dev]")
        ev = np.zeros(len(source), faery.EVENTS_DTYPE)
        ev["t"], ev["x"], ev["y"], ev["on"] = source.t, source.x, source.y, source.p
        raw = tmp_path / "camera.raw"
        faery.events_stream_from_array(ev, (240, 180)).to_file(
            str(raw), version="evt3", zero_t0=False
        )
        data = raw.read_bytes()
        start = 0
        while data[start : start + 1] == b"%":
            start = data.index(b"\n", start) + 1
        body = data[start:]
        bag = packet_bag(
            tmp_path / "packets", [body[a : a + 4096] for a in range(0, len(body), 4096)]
        )
    whole = dmt22.io.read(bag)
    npz = tmp_path / "same.npz"
    dmt22.io.write(npz, whole)
    for plan in (
        {"step_us": 7_000},
        {"chunk_events": 9_999},
        {"step_us": 20_000, "chunk_events": 3_000},
    ):
        ours = list(dmt22.io.iter_chunks(bag, **plan))
        rule = list(dmt22.io.iter_chunks(npz, **plan))  # the core's rule on the events in memory
        assert [len(c) for c in ours] == [len(c) for c in rule], plan
        assert np.array_equal(np.concatenate([c.t for c in ours]), whole.t)


def libcaer_packets(
    events: dmt22.Events, offset_us: int, per_packet: int
) -> list[tuple[bytes, int]]:
    """The events as libcaer_driver packs them: (packet bytes, time_base in ns) per packet.

    Sensor times are ``t + offset_us``; each event stores the low 31 bits, the packet's
    ``time_base`` the high bits of its first event's time.
    """
    out = []
    for a in range(0, len(events), per_packet):
        t = events.t[a : a + per_packet] + offset_us
        x, y = events.x[a : a + per_packet], events.y[a : a + per_packet]
        p = events.p[a : a + per_packet]
        addr = (
            (x.astype(np.uint32) << 17)
            | (y.astype(np.uint32) << 2)
            | (p.astype(np.uint32) << 1)
            | 1
        )
        low = (t % (1 << 31)).astype(np.int32)
        rec = np.zeros(len(t), [("a", "<u4"), ("t", "<i4")])
        rec["a"], rec["t"] = addr, low
        out.append((rec.tobytes(), int(t[0] // (1 << 31) * (1 << 31) * 1000)))
    return out


def test_libcaer_packets_decode_with_time_base_and_rollovers(
    tmp_path: Path, source: dmt22.Events
) -> None:
    # sensor times that cross 2^31 us inside a packet (the 31-bit rollover) and between packets
    offset = (1 << 31) - int(source.t[len(source) // 2]) + 5 * (1 << 31)
    packets = libcaer_packets(source, offset, per_packet=7_001)
    ts = ros.typestore()
    packet = ts.types["event_camera_msgs/msg/EventPacket"]
    header, time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    path = tmp_path / "caer"
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/event_camera/events", ros.PACKET, typestore=ts)
        for k, (data, base) in enumerate(packets):
            msg = packet(
                header=header(stamp=time(sec=k, nanosec=0), frame_id="cam"),
                height=180,
                width=240,
                seq=k,
                time_base=base,
                encoding="libcaer",
                is_bigendian=False,
                events=np.frombuffer(data, np.uint8),
            )
            w.write(conn, k + 1, ts.serialize_cdr(msg, ros.PACKET))
    events = dmt22.io.read(path)
    assert events.sensor == (240, 180)
    for k in "xyp":
        assert np.array_equal(getattr(events, k), getattr(source, k)), k
    assert np.array_equal(events.t, source.t + offset)
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000))
    assert np.array_equal(np.concatenate([c.t for c in chunks]), events.t)


def test_ros1_bytes_that_do_not_add_up_are_refused() -> None:
    good = struct.pack("<IIII", 0, 1, 2, 3) + b"cam" + struct.pack("<III", 180, 240, 1)
    good += struct.pack("<HHIIB", 5, 6, 1, 2_000, 1)
    x, y, t, p, w, h = ros.ros1_array(good)
    assert (x.tolist(), y.tolist(), t.tolist(), p.tolist(), w, h) == (
        [5],
        [6],
        [1_000_002],
        [True],
        240,
        180,
    )
    with pytest.raises(ValueError, match="do not fill"):
        ros.ros1_array(good[:-1])
    with pytest.raises(ValueError, match="runs past"):
        ros.ros1_array(struct.pack("<IIII", 0, 1, 2, 1000) + b"x")


@pytest.mark.parametrize(
    "msgtype", ["dvs_msgs/msg/EventArray", "prophesee_event_msgs/msg/EventArray"]
)
def test_ros2_bytes_read_as_rosbags_deserializes_them(msgtype: str) -> None:
    """The numpy read of CDR bytes against rosbags' deserializer, on every alignment."""
    ts = ros.typestore()
    pkg = msgtype.split("/")[0]
    event, array = ts.types[f"{pkg}/msg/Event"], ts.types[msgtype]
    header, time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(2)
    for n, frame_id in itertools.product([0, 1, 2, 3, 57], ["", "a", "ab", "abc", "camera"]):
        evs = [
            event(
                x=int(rng.integers(0, 65536)),
                y=int(rng.integers(0, 65536)),
                ts=time(sec=int(rng.integers(0, 2**31)), nanosec=int(rng.integers(0, 10**9))),
                polarity=bool(rng.integers(0, 2)),
            )
            for _ in range(n)
        ]
        msg = array(
            header=header(stamp=time(sec=5, nanosec=6), frame_id=frame_id),
            height=720,
            width=1280,
            events=evs,
        )
        raw = bytes(ts.serialize_cdr(msg, msgtype))
        x, y, t, p, w, h = ros.ros2_array(raw)
        back = ts.deserialize_cdr(raw, msgtype)
        assert (w, h) == (1280, 720)
        assert x.tolist() == [e.x for e in back.events]
        assert y.tolist() == [e.y for e in back.events]
        assert t.tolist() == [e.ts.sec * 1_000_000 + e.ts.nanosec // 1000 for e in back.events]
        assert p.tolist() == [e.polarity for e in back.events]
        with pytest.raises(ValueError, match="do not fill"):
            ros.ros2_array(raw + b"\x00" * 4)
    with pytest.raises(ValueError, match="little-endian"):
        ros.ros2_array(b"\x00\x00" + raw[2:])


@given(data=st.binary(max_size=400), base=st.integers(0, 2**64 - 1))
@settings(max_examples=300, deadline=None)
def test_any_libcaer_cmp_bytes_decode_or_fail_in_plain_words(data: bytes, base: int) -> None:
    try:
        cols, state = _core.decode_libcaer_cmp(
            data, base, width=240, height=180, state=(0, 0, False), what="p"
        )
    except dmt22.errors.BadFileError as e:
        if "at byte" not in str(e):
            raise AssertionError(f"an error without its offset: {e}") from e
        return
    events = dmt22.Events._from_core(cols)
    assert events.sensor == (240, 180)
    assert len(events) <= 8 * (len(data) // 2)
    assert 0 <= state[0] < 2048
    assert 0 <= state[1] <= 65535


def test_a_huge_sensor_in_a_message_is_a_limit_error(tmp_path: Path, source: dmt22.Events) -> None:
    """A message claiming a 60000 x 60000 sensor: the reader's LimitError keeps its class (it
    was re-raised as a BadFileError) and names the message."""
    ts = ros.typestore("ros1_noetic")
    name = "dvs_msgs/msg/EventArray"
    _, msg = messages(ts, name, source[:10])[0]
    big = type(msg)(header=msg.header, height=60000, width=60000, events=msg.events)
    path = tmp_path / "big.bag"
    with Writer1(path) as w:
        conn = w.add_connection("/dvs/events", name, typestore=ts)
        w.write(conn, 1, ts.serialize_ros1(big, name))
    with pytest.raises(dmt22.errors.LimitError, match="message 0: sensor width 60000") as e:
        dmt22.io.read(path)
    assert (e.value.size, e.value.limit) == (60000, 8192)
