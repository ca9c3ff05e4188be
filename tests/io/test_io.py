"""File I/O: every format's round trip, AEDAT 2.0 against an independent writer, chunked reading,
atomic writes, and the errors bad files get."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import dmt22
import numpy as np
import pytest
from aedat2_ref import davis_address, events_to_records, write_reference
from dmt22.cli import main
from helpers import assert_chunks_join_to, edat24_path, random_stream


@pytest.mark.parametrize("suffix", [".npz", ".npy", ".csv", ".aedat"])
def test_round_trip_of_every_writable_format(tmp_path: Path, suffix: str) -> None:
    e = random_stream(20_000, seed=4)
    path = tmp_path / f"e{suffix}"
    dmt22.io.write(path, e)
    assert dmt22.io.read(path).equals(e)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_npz_keeps_the_sensor_and_extra_columns(tmp_path: Path) -> None:
    e = random_stream(10_000, width=346, height=260)
    path = tmp_path / "e.npz"
    dmt22.io.write(path, e, extra={"origin": np.arange(len(e), dtype=np.uint8)})
    back = dmt22.io.read(path)
    assert back.equals(e)
    assert back.sensor == (346, 260)
    with np.load(path) as data:
        assert data["origin"].dtype == np.uint8


def test_edat24_samples_through_aedat2_read_back_equal(tmp_path: Path) -> None:
    for name in ("idle", "pick"):
        e = dmt22.io.read(edat24_path(name))
        ours, ref = tmp_path / f"{name}.aedat", tmp_path / f"{name}_ref.aedat"
        dmt22.io.write(ours, e)
        write_reference(ref, events_to_records(e.x, e.y, e.t, e.p))
        assert dmt22.io.read(ours).equals(e)
        assert dmt22.io.read(ref).equals(e)
        # the records are byte for byte the documented layout
        data = ours.read_bytes()
        offset = data.index(b"#End Of ASCII Header\r\n") + len(b"#End Of ASCII Header\r\n")
        assert data[offset:] == ref.read_bytes()[-len(e) * 8 :]
        assert data.startswith(b"#!AER-DAT2.0\r\n")
        assert b"#AEChip: eu.seebetter.ini.chips.davis.DAVIS240C\r\n" in data


def test_aedat2_skips_other_records_and_unwraps_timestamps(tmp_path: Path) -> None:
    records = [
        (davis_address(1, 2, True), 2**32 - 20),
        (1 << 31 | 12345, 2**32 - 15),  # APS sample: skipped
        (davis_address(3, 4, False) | 1 << 10, 2**32 - 12),  # external input: skipped
        (davis_address(5, 6, False), 2**32 - 10),
        (davis_address(7, 8, True), 3),  # wrapped
        (davis_address(239, 179, True), 10),
    ]
    path = tmp_path / "wrap.aedat"
    write_reference(path, records)
    e = dmt22.io.read(path)
    assert e.t.tolist() == [2**32 - 20, 2**32 - 10, 2**32 + 3, 2**32 + 10]
    assert e.x.tolist() == [1, 5, 7, 239]
    assert e.p.tolist() == [True, False, True, True]
    info = dmt22.io.info(path)
    assert (info["skipped"], info["wraps"], info["events"]) == (2, 1, 4)


def test_header_without_end_marker_and_data_starting_with_hash(tmp_path: Path) -> None:
    # y = 141: the address's first byte is 0x23, '#'
    records = [(davis_address(10, 141, True), 5), (davis_address(11, 141, False), 6)]
    assert struct.pack(">I", records[0][0])[0:1] == b"#"
    path = tmp_path / "nomarker.aedat"
    write_reference(path, records, end_marker=False)
    assert dmt22.io.read(path).y.tolist() == [141, 141]


def test_format_comes_from_the_content(tmp_path: Path) -> None:
    e = random_stream(1000)
    path = tmp_path / "looks_like.npy"
    dmt22.io.write(path, e, format="aedat2")
    assert dmt22.io.detect_format(path) == "aedat2"
    assert dmt22.io.read(path).equals(e)


@pytest.mark.parametrize("suffix", [".aedat", ".npz"])
@pytest.mark.parametrize(("step_us", "chunk_events"), [(30_000, None), (None, 777), (5_000, 300)])
def test_iter_chunks_joined_equal_read(
    tmp_path: Path, suffix: str, step_us: int | None, chunk_events: int | None
) -> None:
    e = random_stream(150_000, seed=2, width=346, height=260)  # not the default sensor
    path = tmp_path / f"c{suffix}"
    dmt22.io.write(path, e)
    chunks = list(dmt22.io.iter_chunks(path, step_us=step_us, chunk_events=chunk_events))
    assert_chunks_join_to(chunks, e)
    if chunk_events:
        assert max(len(c) for c in chunks) <= chunk_events
    if step_us:
        t0 = int(e.t[0])
        for c in chunks:
            if len(c):
                k = (int(c.t[0]) - t0) // step_us
                assert int(c.t[-1]) < t0 + (k + 1) * step_us


def test_truncated_last_record_reads_the_complete_part_and_warns(tmp_path: Path) -> None:
    path = tmp_path / "cut.aedat"
    write_reference(
        path, [(davis_address(1, 1, True), 1), (davis_address(2, 2, True), 2)], tail=b"\x00\x01\x02"
    )
    with pytest.warns(dmt22.io.TruncatedFileWarning, match=r"cut\.aedat.*last 3 bytes"):
        e = dmt22.io.read(path)
    assert len(e) == 2
    with pytest.warns(dmt22.io.TruncatedFileWarning):
        assert sum(len(c) for c in dmt22.io.iter_chunks(path)) == 2


def test_bad_files_get_errors_naming_file_and_offset(tmp_path: Path) -> None:
    path = tmp_path / "back.aedat"
    write_reference(path, [(davis_address(1, 1, True), 100), (davis_address(2, 2, True), 50)])
    header_len = path.stat().st_size - 16
    with pytest.raises(
        ValueError,
        match=rf"back\.aedat: at byte {header_len + 12}: timestamp "
        "decreases from 100 to 50",
    ):
        dmt22.io.read(path)
    nochip = tmp_path / "nochip.aedat"
    write_reference(nochip, [(davis_address(1, 1, True), 1)], chip=None)
    with pytest.raises(ValueError, match="names no chip"):
        dmt22.io.read(nochip)
    assert len(dmt22.io.read(nochip, chip="DAVIS240C")) == 1
    odd = tmp_path / "odd.aedat"
    write_reference(odd, [], chip="com.example.Mystery")
    with pytest.raises(ValueError, match="unknown chip"):
        dmt22.io.read(odd)
    outside = tmp_path / "outside.aedat"
    write_reference(outside, [(davis_address(300, 1, True), 1)])
    with pytest.raises(ValueError, match=r"outside\.aedat: at byte \d+: event at \(300, 1\)"):
        dmt22.io.read(outside)
    for name, data, message in [
        ("junk.bin", b"hello world", r"junk\.bin: not a format"),
        ("v3.aedat", b"#!AER-DAT3.1\r\n", r"v3\.aedat: at byte 14: the header has no #!END-HEADER"),
        ("v4.aedat4", b"#!AER-DAT4.0\r\n", r"v4\.aedat4: at byte 14: the file ends before"),
        ("v5.aedat", b"#!AER-DAT5.0\r\n", r"AEDAT 5\.0 is not a version dmt22 reads"),
    ]:
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError, match=message):
            dmt22.io.read(tmp_path / name)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((3, 5), np.int32))
    with pytest.raises(ValueError, match=r"wrong\.npy: expected the EDAT24 layout"):
        dmt22.io.read(wrong)
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("t,x,y,p\n1,2,3,1\n2,x,3,1\n")
    with pytest.raises(ValueError, match=r"bad\.csv"):
        dmt22.io.read(bad_csv)
    with pytest.raises(FileNotFoundError, match="missing"):
        dmt22.io.read(tmp_path / "missing.aedat")
    with pytest.raises(ValueError, match="cannot tell the format"):
        dmt22.io.write(tmp_path / "e.txt", random_stream(10))
    with pytest.raises(ValueError, match="no jAER chip has a 100 x 100 sensor"):
        dmt22.io.write(tmp_path / "e.aedat", random_stream(10, width=100, height=100))


def test_failed_writes_leave_nothing_behind(tmp_path: Path) -> None:
    e = dmt22.Events([0], [0], [2**40], [1])
    target = tmp_path / "big.npy"
    with pytest.raises(ValueError, match="int32"):
        dmt22.io.write(target, e)
    assert list(tmp_path.iterdir()) == []
    for suffix in (".aedat", ".csv", ".npz"):
        out = tmp_path / f"stream{suffix}"
        w = dmt22.io.EventWriter(out)
        w.write(random_stream(1000))
        w.__exit__(RuntimeError, RuntimeError("interrupted"), None)
        assert list(tmp_path.iterdir()) == [], suffix
    with dmt22.io.EventWriter(tmp_path / "ok.aedat") as w:
        for c in dmt22.io.iter_chunks(edat24_path("idle"), chunk_events=10_000):
            w.write(c)
    assert dmt22.io.read(tmp_path / "ok.aedat").equals(dmt22.io.read(edat24_path("idle")))


def test_info(tmp_path: Path) -> None:
    d = dmt22.io.info(edat24_path("pick"))
    assert (d["format"], d["events"], d["sensor"]) == ("npy", 118_558, (240, 180))
    assert d["duration_us"] == pytest.approx(1.390e6, rel=1e-3)
    assert d["rate_ev_s"] == pytest.approx(118_558 / (d["duration_us"] / 1e6))


def test_cli_filters_aedat_to_aedat_and_info(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "place.aedat"
    dmt22.io.write(src, dmt22.io.read(edat24_path("place")))
    out = tmp_path / "filtered.aedat"
    assert main(["filter", str(src), "-o", str(out), "--chunk-events", "50000", "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    expected = dmt22.filters.apply(dmt22.io.read(edat24_path("place")))
    assert dmt22.io.read(out).equals(expected)
    assert stats["events_kept"] == len(expected)
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    for part in ("aedat2", f"{len(expected):,}", "DAVIS240C"):
        assert part in text


def test_aedat31_from_an_independent_writer(tmp_path: Path) -> None:
    e = dmt22.io.read(edat24_path("screw"))
    path = tmp_path / "screw31.aedat"
    write_aedat31(path, e.x, e.y, e.t, e.p, packet_events=5000, overflow_at=60_000)
    back = dmt22.io.read(path)
    expected_t = e.t.copy()
    expected_t[60_000:] += 1 << 31
    np.testing.assert_array_equal(back.t, expected_t)
    np.testing.assert_array_equal(back.x, e.x)
    np.testing.assert_array_equal(back.y, e.y)
    np.testing.assert_array_equal(back.p, e.p)
    assert back.sensor == (240, 180)
    info = dmt22.io.info(path)
    assert info["format"] == "aedat3"
    assert info["skipped"] == 28  # one IMU packet after each polarity packet
    expected = dmt22.Events(e.x, e.y, expected_t, e.p, 240, 180)
    assert back.equals(expected)
    assert_chunks_join_to(list(dmt22.io.iter_chunks(path, step_us=30_000)), expected)
    assert_chunks_join_to(list(dmt22.io.iter_chunks(path, chunk_events=7_777)), expected)
    with pytest.raises(ValueError, match="read only"):
        dmt22.io.write(tmp_path / "x.aedat", back, format="aedat3")


def write_aedat31(
    path: Path,
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    p: np.ndarray,
    *,
    packet_events: int,
    overflow_at: int,
) -> None:
    """AEDAT 3.1 written by hand with struct: polarity packets, each followed by an IMU packet."""
    head = (
        b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DAVIS240C\r\n"
        b"#Start-Time: 2024-01-01\r\n#!END-HEADER\r\n"
    )
    parts = [head]
    for start in range(0, len(t), packet_events):
        sl = slice(start, min(start + packet_events, len(t)))
        overflow = 1 if start >= overflow_at else 0
        n = sl.stop - sl.start
        parts.append(struct.pack("<hhiiiiii", 1, 1, 8, 4, overflow, n, n, n))
        data = (x[sl].astype(np.uint32) << 17) | (y[sl].astype(np.uint32) << 2)
        data |= (p[sl].astype(np.uint32) << 1) | 1
        rec = np.empty(n, dtype=[("d", "<u4"), ("t", "<i4")])
        rec["d"], rec["t"] = data, t[sl]
        parts.append(rec.tobytes())
        parts.append(struct.pack("<hhiiiiii", 3, 1, 36, 32, overflow, 1, 1, 1) + bytes(36))
    path.write_bytes(b"".join(parts))


def test_written_files_get_the_usual_permissions(tmp_path: Path) -> None:
    import os

    umask = os.umask(0)
    os.umask(umask)
    for suffix in (".npz", ".aedat", ".csv"):
        path = tmp_path / f"e{suffix}"
        dmt22.io.write(path, random_stream(100))
        assert path.stat().st_mode & 0o777 == 0o666 & ~umask, suffix
