"""AEDAT 4 as the DV application records it (frames, IMU and triggers interleaved, any outInfo
path prefix), checked event for event against dv-processing's reader; AEDAT 4 written by dmt22
read back by dv-processing; truncated AEDAT 3.1 / 4 files; the stream option."""

from __future__ import annotations

import json
import re
import struct
import warnings
from pathlib import Path

import dmt22
import dmt22.cli
import dv_processing as dv
import numpy as np
import pytest
from helpers import edat24_path

MAGIC = b"#!AER-DAT4.0\r\n"


def dv_read(path: Path, stream: str | None = None) -> dmt22.Events:
    """Every event of `path` as dv-processing's MonoCameraRecording reads it."""
    rec = dv.io.MonoCameraRecording(str(path))
    w, h = rec.getEventResolution()
    parts = []
    while rec.isRunning():
        batch = rec.getNextEventBatch() if stream is None else rec.getNextEventBatch(stream)
        if batch is None:
            continue
        if len(batch):
            parts.append(batch.numpy())
    a = np.concatenate(parts) if parts else np.zeros(0, dv.EventStore().numpy().dtype)
    return dmt22.Events(a["x"], a["y"], a["timestamp"], a["polarity"], w, h)


def write_mixed(path: Path, events: dmt22.Events, *, packet: int = 2000) -> int:
    """A DAVIS346-like recording: event packets with a frame, an IMU sample and a trigger
    between them, as the DV application records a DAVIS. Returns the non-event packets."""
    cfg = dv.io.MonoCameraWriter.Config("DAVIS346_00000499")
    cfg.addEventStream((events.width, events.height))
    cfg.addFrameStream((events.width, events.height))
    cfg.addImuStream()
    cfg.addTriggerStream()
    cfg.compression = dv.CompressionType.LZ4
    writer = dv.io.MonoCameraWriter(str(path), cfg)
    others = 0
    for a in range(0, len(events), packet):
        b = min(a + packet, len(events))
        store = dv.EventStore()
        for x, y, t, p in zip(
            events.x[a:b].tolist(),
            events.y[a:b].tolist(),
            events.t[a:b].tolist(),
            events.p[a:b].tolist(),
            strict=True,
        ):
            store.push_back(t, x, y, p)
        writer.writeEvents(store)
        t_end = int(events.t[b - 1])
        frame = np.full((events.height, events.width), a % 255, np.uint8)
        writer.writeFrame(dv.Frame(t_end, frame))
        writer.writeImu(dv.IMU(t_end, 25.0, 0.0, 0.0, 1.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
        writer.writeTrigger(dv.Trigger(t_end, dv.TriggerType.EXTERNAL_SIGNAL_RISING_EDGE))
        others += 3
    del writer  # closing writes the data table
    return others


def header_fields(data: bytes) -> tuple[int, int, str]:
    """(compression, dataTablePosition, XML description) of the IOHeader, read from the
    documented layout: a u32 size, then a flatbuffer (root offset, vtable, fields 0-2)."""
    size = int.from_bytes(data[14:18], "little")
    buf = data[18 : 18 + size]
    root = struct.unpack_from("<I", buf, 0)[0]
    vtable = root - struct.unpack_from("<i", buf, root)[0]
    slots = struct.unpack_from("<3H", buf, vtable + 4)
    compression = struct.unpack_from("<i", buf, root + slots[0])[0] if slots[0] else 0
    table = struct.unpack_from("<q", buf, root + slots[1])[0] if slots[1] else -1
    at = root + slots[2]
    at += struct.unpack_from("<I", buf, at)[0]
    n = struct.unpack_from("<I", buf, at)[0]
    return compression, table, buf[at + 4 : at + 4 + n].decode().rstrip("\0")


def packets(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, stream id, size) of each packet, from the documented framing, up to the table."""
    size = int.from_bytes(data[14:18], "little")
    table = header_fields(data)[1]
    pos, out = 18 + size, []
    end = table if table > 0 else len(data)
    while pos + 8 <= end:
        stream, n = struct.unpack_from("<iI", data, pos)
        out.append((pos, stream, n))
        pos += 8 + n
    return out


def io_header(xml: str, compression: int, table: int) -> bytes:
    """A size-prefixed IOHeader flatbuffer built with struct: root offset, identifier, vtable
    (compression, dataTablePosition, infoNode), the table, then the string."""
    text = xml.encode()
    body = struct.pack("<I4s6x5H", 24, b"IOHE", 10, 20, 4, 12, 8)
    body += struct.pack("<iiIq", 10, compression, 12, table)
    body += struct.pack("<I", len(text)) + text + b"\0"
    body += b"\0" * (-(len(body) + 4) % 8)
    return struct.pack("<I", len(body)) + body


def rewrite_header(data: bytes, xml: str) -> bytes:
    """`data` with its XML description replaced. The data table holds absolute offsets that a
    longer header would move, so it is dropped (position -1, as in a recording whose table was
    never written): readers then scan the packets."""
    size = int.from_bytes(data[14:18], "little")
    compression, table, _ = header_fields(data)
    end = table if table > 0 else len(data)
    return MAGIC + io_header(xml, compression, -1) + data[18 + size : end]


def recorder_xml(xml: str, module: str, swap: bool) -> str:
    """The description as the DV application's recorder writes it: the `outInfo` tree with
    node paths under /mainloop/<module>/, attributes in the other order when `swap`."""
    out = xml.replace('path="/outInfo/', f'path="/mainloop/{module}/outInfo/')
    if swap:
        out = re.sub(r'<attr key="([^"]*)" type="([^"]*)">', r'<attr type="\2" key="\1">', out)
        out = re.sub(r'<node name="([^"]*)" path="([^"]*)">', r'<node path="\2" name="\1">', out)
    return out


@pytest.fixture(scope="module")
def davis346() -> dmt22.Events:
    """EDAT24 pick events placed on a DAVIS346 sensor (346 x 260)."""
    e = dmt22.io.read(edat24_path("pick"))[:12_000]
    return dmt22.Events(e.x + 50, e.y + 40, e.t, e.p, 346, 260)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory, davis346: dmt22.Events) -> tuple[Path, int]:
    path = tmp_path_factory.mktemp("dv") / "mixed.aedat4"
    others = write_mixed(path, davis346)
    return path, others


def test_frames_imu_triggers_interleaved_read_as_dv_processing(
    mixed: tuple[Path, int], davis346: dmt22.Events
) -> None:
    path, others = mixed
    data = path.read_bytes()
    kinds = {s for _, s, _ in packets(data)}
    assert len(kinds) == 4  # events, frames, IMU and triggers are all in the file
    ours = dmt22.io.read(path)
    theirs = dv_read(path)
    assert ours.equals(theirs)
    assert ours.equals(davis346)
    info = dmt22.io.info(path)
    assert (info["sensor"], info["chip"]) == ((346, 260), "DAVIS346_00000499")
    # every non-event packet is skipped and counted (dv-processing may merge small ones)
    n_other = sum(1 for _, s, _ in packets(data) if s != 0)
    assert info["skipped"] == n_other
    assert 1 <= n_other <= others
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000))
    np.testing.assert_array_equal(np.concatenate([c.t for c in chunks]), theirs.t)


@pytest.mark.parametrize(
    ("module", "swap"),
    [("Recorder", False), ("output_file", False), ("Recorder", True), ("output_file", True)],
)
def test_recorder_header_variants(
    tmp_path: Path, mixed: tuple[Path, int], module: str, swap: bool
) -> None:
    path, _ = mixed
    data = path.read_bytes()
    xml = recorder_xml(header_fields(data)[2], module, swap)
    assert f"/mainloop/{module}/outInfo/0/" in xml
    variant = tmp_path / f"{module}_{swap}.aedat4"
    variant.write_bytes(rewrite_header(data, xml))
    theirs = dv_read(variant)  # dv-processing reads the rewritten header too
    ours = dmt22.io.read(variant)
    assert ours.equals(theirs)
    assert len(ours) == 12_000
    assert dmt22.io.info(variant)["chip"] == "DAVIS346_00000499"


def test_stream_option_picks_by_id_or_name(
    tmp_path: Path, mixed: tuple[Path, int], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = mixed
    data = path.read_bytes()
    # A second event stream (id 7, "ghost", DVXplorer-sized) described but with no packets;
    # stream 0 renamed, so the choice by name is tested.
    xml = header_fields(data)[2]
    ghost = (
        '<node name="7" path="/outInfo/7/">'
        '<attr key="originalOutputName" type="string">ghost</attr>'
        '<attr key="typeIdentifier" type="string">EVTS</attr>'
        '<node name="info" path="/outInfo/7/info/"><attr key="sizeX" type="int">640</attr>'
        '<attr key="sizeY" type="int">480</attr>'
        '<attr key="source" type="string">DVXplorer_x</attr></node></node>'
    )
    xml = xml.replace("</node>\n</dv>", ghost + "</node>\n</dv>")
    xml = xml.replace(">events</attr>", ">left</attr>", 1)
    two = tmp_path / "two.aedat4"
    two.write_bytes(rewrite_header(data, xml))
    first = dmt22.io.read(two)
    assert first.equals(dmt22.io.read(two, stream="left"))
    assert first.equals(dmt22.io.read(two, stream=0))
    ghost_events = dmt22.io.read(two, stream=7)
    assert (len(ghost_events), ghost_events.sensor) == (0, (640, 480))
    assert dmt22.io.info(two, stream="ghost")["chip"] == "DVXplorer_x"
    assert dmt22.cli.main(["info", str(two), "--stream", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sensor"] == [640, 480]
    chunks = list(dmt22.io.iter_chunks(two, chunk_events=5000, stream="left"))
    assert sum(len(c) for c in chunks) == len(first)
    with pytest.raises(ValueError, match=r"two\.aedat4: at byte 18: stream 1 .*holds FRME"):
        dmt22.io.read(two, stream=1)
    with pytest.raises(ValueError, match=r"no stream .*nope.*0 \"left\" \(EVTS\)"):
        dmt22.io.read(two, stream="nope")
    npz = tmp_path / "x.npz"
    dmt22.io.write(npz, first)
    with pytest.raises(ValueError, match="stream= picks a stream of an AEDAT 4 file"):
        dmt22.io.read(npz, stream=0)


def test_bad_xml_is_a_named_error(tmp_path: Path, mixed: tuple[Path, int]) -> None:
    data = mixed[0].read_bytes()
    bad = tmp_path / "bad.aedat4"
    bad.write_bytes(rewrite_header(data, header_fields(data)[2].replace("</dv>", "</dvx>")))
    with pytest.raises(ValueError, match=r"bad\.aedat4: at byte 18: bad XML description"):
        dmt22.io.read(bad)


def test_truncated_last_aedat4_packet_keeps_the_complete_ones(
    tmp_path: Path, mixed: tuple[Path, int], davis346: dmt22.Events
) -> None:
    data = mixed[0].read_bytes()
    # cut inside the 3rd event packet: the events of the first two are kept
    event_packets = [p for p in packets(data) if p[1] == 0]
    offset, _, size = event_packets[2]
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data[: offset + 8 + size // 2])
    with pytest.warns(dmt22.io.TruncatedFileWarning, match=rf"last {size // 2 + 8} bytes"):
        back = dmt22.io.read(cut)
    assert back.equals(davis346[:4000])
    with pytest.warns(dmt22.io.TruncatedFileWarning):
        chunks = list(dmt22.io.iter_chunks(cut, chunk_events=1500))
    assert sum(len(c) for c in chunks) == 4000
    assert dmt22.io.info(cut)["truncated_bytes"] == size // 2 + 8
    # a file cut inside a packet header reads the same way
    short = tmp_path / "short.aedat4"
    short.write_bytes(data[: offset + 5])
    with pytest.warns(dmt22.io.TruncatedFileWarning, match="last 5 bytes"):
        assert dmt22.io.read(short).equals(davis346[:4000])


def test_a_large_recording_read_ahead_equals_dv_processing(tmp_path: Path) -> None:
    """From 4 MiB of packets, `dmt22.io.read` inflates AEDAT 4 packets on a second thread while
    it writes the events of the ones before (`aedat4/ahead.rs`). A recording that large, written
    by dv-processing with other streams between the event packets, reads as dv-processing reads
    it, and so does the same file cut inside a late packet."""
    parts = [dmt22.io.read(edat24_path(k)) for k in ("pick", "place", "screw")]
    x, y, t, p = (np.concatenate([getattr(e, c) for e in parts * 2]) for c in "xytp")
    t = np.cumsum(np.diff(t, prepend=t[0]).clip(0))  # the recordings one after another
    events = dmt22.Events(x + 50, y + 40, t, p, 346, 260)
    path = tmp_path / "large.aedat4"
    write_mixed(path, events, packet=20_000)
    data = path.read_bytes()
    assert len(data) > 4 << 20
    assert len(events) > 900_000
    ours, theirs = dmt22.io.read(path), dv_read(path)
    assert ours.equals(theirs)
    assert ours.equals(events)
    assert dmt22.io.info(path)["skipped"] == sum(1 for _, s, _ in packets(data) if s != 0)
    event_packets = [q for q in packets(data) if q[1] == 0]
    offset, _, size = event_packets[-3]
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data[: offset + 8 + size // 2])
    with pytest.warns(dmt22.io.TruncatedFileWarning, match=rf"last {size // 2 + 8} bytes"):
        back = dmt22.io.read(cut)
    # the events of the packets before the cut, as the one-thread chunked read gives them
    assert 0 < len(events) - len(back) < 3 * 20_000
    assert back.equals(events[: len(back)])
    with pytest.warns(dmt22.io.TruncatedFileWarning):
        chunks = list(dmt22.io.iter_chunks(cut, chunk_events=50_000))
    assert sum(len(c) for c in chunks) == len(back)


def aedat31_packet(events: list[tuple[int, int, bool, int]]) -> bytes:
    """A polarity packet of AEDAT 3.1, from the documented layout."""
    body = b"".join(
        struct.pack("<Ii", (x << 17) | (y << 2) | (int(p) << 1) | 1, t) for x, y, p, t in events
    )
    n = len(events)
    return struct.pack("<hhiiiiii", 1, 1, 8, 4, 0, n, n, n) + body


def test_truncated_last_aedat31_packet_keeps_the_complete_ones(tmp_path: Path) -> None:
    head = b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DAVIS346\r\n#!END-HEADER\r\n"
    first = [(345, 259, True, 10), (0, 0, False, 20)]
    second = aedat31_packet([(5, 6, True, 30), (7, 8, False, 40), (9, 9, True, 50)])
    path = tmp_path / "cut31.aedat"
    path.write_bytes(head + aedat31_packet(first) + second[:-6])
    with pytest.warns(dmt22.io.TruncatedFileWarning, match=f"last {len(second) - 6} bytes"):
        e = dmt22.io.read(path)
    assert (e.sensor, e.x.tolist(), e.t.tolist()) == ((346, 260), [345, 0], [10, 20])
    with pytest.warns(dmt22.io.TruncatedFileWarning):
        assert sum(len(c) for c in dmt22.io.iter_chunks(path, chunk_events=1)) == 2
    whole = tmp_path / "whole31.aedat"
    whole.write_bytes(head + aedat31_packet(first) + second)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(dmt22.io.read(whole)) == 5


def test_dmt22_aedat4_reads_in_dv_processing(tmp_path: Path, davis346: dmt22.Events) -> None:
    path = tmp_path / "ours.aedat4"
    dmt22.io.write(path, davis346)
    theirs = dv_read(path)
    assert theirs.equals(davis346)
    rec = dv.io.MonoCameraRecording(str(path))
    assert rec.getCameraName() == "DAVIS346"
    assert rec.getTimeRange() == (int(davis346.t[0]), int(davis346.t[-1]))  # from the table
    assert dmt22.io.read(path).equals(davis346)
    # streamed in chunks: the same file content as whole
    streamed = tmp_path / "streamed.aedat4"
    with dmt22.io.EventWriter(streamed, width=346, height=260, chip="DAVIS346_x") as w:
        for a in range(0, len(davis346), 2500):
            w.write(davis346[a : a + 2500])
    assert dv_read(streamed).equals(davis346)
    assert dmt22.io.info(streamed)["chip"] == "DAVIS346_x"
    # an interrupted write leaves nothing under the name
    broken = tmp_path / "broken.aedat4"

    def interrupted() -> None:
        with dmt22.io.EventWriter(broken, width=346, height=260) as w:
            w.write(davis346[:100])
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError, match="interrupted"):
        interrupted()
    assert list(tmp_path.glob("*broken*")) == []
    empty = tmp_path / "empty.aedat4"
    dmt22.io.write(empty, dmt22.Events.empty(640, 480), chip="DVXplorer_y")
    assert len(dv_read(empty)) == 0
    assert dmt22.io.sensor_of(empty) == (640, 480, "DVXplorer_y")


def test_filter_aedat4_to_aedat4_keeps_the_sensor(
    tmp_path: Path, mixed: tuple[Path, int], davis346: dmt22.Events
) -> None:
    out = tmp_path / "filtered.aedat4"
    assert dmt22.cli.main(["filter", str(mixed[0]), "-o", str(out)]) == 0
    theirs = dv_read(out)
    assert theirs.equals(dmt22.filters.apply(davis346))
    assert dmt22.io.sensor_of(out) == (346, 260, "DAVIS346_00000499")
