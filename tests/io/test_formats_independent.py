"""Every format and protocol against an independent side: bytes built with struct from the
documented layouts (jAER UDP, AEDAT 2.0 for DAVIS240C / DAVIS346 / DVS128) and parsed with numpy
from the same layouts, a hand-written CSV, and npz / npy files written and read by numpy itself.

Nothing here calls dmt22's encoders to build its input: the layouts are written out below.
"""

from __future__ import annotations

import socket
import struct
from pathlib import Path

import dmt22
import numpy as np
import pytest
from aedat2_ref import write_reference
from dmt22 import _core
from dmt22.run import live

# jAER class names and address layouts (data/edat24/README.md for the DAVIS; jAER's DVS128
# extractor: x bits 1-7, y bits 8-14, bit 0 the flipped type, 0 = ON; bit 15 external input)
CHIPS = {
    "DAVIS240C": ("eu.seebetter.ini.chips.davis.DAVIS240C", 240, 180),
    "DAVIS346": ("eu.seebetter.ini.chips.davis.DAVIS346B", 346, 260),
    "DVS128": ("ch.unizh.ini.jaer.chip.retina.DVS128", 128, 128),
}


def address(chip: str, x: int, y: int, on: bool) -> int:
    if chip == "DVS128":
        return (y << 8) | (x << 1) | (0 if on else 1)
    return (y << 22) | (x << 12) | (int(on) << 11)


def other_record(chip: str) -> int:
    """A record that is not a polarity event: an APS sample (DAVIS), external input (DVS128)."""
    return 1 << 15 if chip == "DVS128" else (1 << 31) | 777


def sample(chip: str, n: int = 3000, seed: int = 0) -> dmt22.Events:
    """Both polarities, the sensor's corners and maximum coordinates, a 32-bit timestamp wrap."""
    _, w, h = CHIPS[chip]
    rng = np.random.default_rng(seed)
    x = rng.integers(0, w, n)
    y = rng.integers(0, h, n)
    x[:4], y[:4] = [0, w - 1, 0, w - 1], [0, 0, h - 1, h - 1]
    t = (2**32 - 5000) + np.cumsum(rng.integers(0, 7, n))  # passes 2**32 part way
    p = rng.random(n) < 0.5
    p[:2] = [True, False]
    return dmt22.Events(x, y, t, p, w, h)


# ---- jAER UDP -------------------------------------------------------------------------------


def udp_datagrams(
    chip: str, e: dmt22.Events, *, per: int, little: bool, seq: bool, other_every: int = 0
) -> list[bytes]:
    """jAER's AEUnicastOutput layout: [int32 sequence number] then (int32 address, int32 t)."""
    order = "<" if little else ">"
    grams = []
    for k, a in enumerate(range(0, len(e), per)):
        parts = [struct.pack(order + "I", k + 1)] if seq else []
        for i in range(a, min(a + per, len(e))):
            addr = address(chip, int(e.x[i]), int(e.y[i]), bool(e.p[i]))
            parts.append(struct.pack(order + "II", addr, int(e.t[i]) & 0xFFFFFFFF))
            if other_every and i % other_every == 0:
                parts.append(struct.pack(order + "II", other_record(chip), int(e.t[i]) % 2**32))
        grams.append(b"".join(parts))
    return grams


@pytest.mark.parametrize("chip", ["DAVIS240C", "DVS128"])
@pytest.mark.parametrize("little", [False, True], ids=["big-endian", "swap-bytes"])
@pytest.mark.parametrize("seq", [True, False], ids=["seq", "no-seq"])
def test_jaer_udp_datagrams_built_with_struct_decode_value_for_value(
    chip: str, little: bool, seq: bool
) -> None:
    e = sample(chip)
    grams = udp_datagrams(chip, e, per=250, little=little, seq=seq, other_every=100)
    decoder = _core.JaerUdpDecoder(chip, sequence_numbers=seq, little_endian=little)
    assert (decoder.width, decoder.height) == e.sensor
    out = decoder.decode(grams)
    x, y, t, p = (out[k] for k in "xytp")
    np.testing.assert_array_equal(x, e.x)
    np.testing.assert_array_equal(y, e.y)
    np.testing.assert_array_equal(t, e.t)  # unwrapped past 2**32
    np.testing.assert_array_equal(p, e.p)
    c = decoder.counts()
    assert c["datagrams"] == len(grams)
    assert c["events"] == len(e)
    assert c["skipped"] == 30  # one APS / external-input record every 100 events
    assert c["wraps"] == 1
    assert (c["lost"], c["reordered"], c["malformed"], c["out_of_range"]) == (0, 0, 0, 0)


def test_our_udp_encoder_writes_jaers_bytes() -> None:
    e = sample("DAVIS240C", 1000)
    ours = _core.jaer_udp_encode(e, max_events=300, first_seq=1)
    assert ours == udp_datagrams("DAVIS240C", e, per=300, little=False, seq=True)


def test_the_wrong_byte_order_does_not_decode_to_the_same_events() -> None:
    """Guards the option's plumbing: big-endian bytes read as swapped give other events."""
    e = sample("DAVIS240C", 500)
    grams = udp_datagrams("DAVIS240C", e, per=100, little=False, seq=True)
    wrong = _core.JaerUdpDecoder("DAVIS240C", sequence_numbers=True, little_endian=True)
    x = wrong.decode(grams)["x"]
    assert len(x) != len(e) or not np.array_equal(x, e.x)


@pytest.mark.parametrize(("little", "seq"), [(True, False), (False, False), (True, True)])
def test_udp_source_passes_its_options_to_the_decoder(little: bool, seq: bool) -> None:
    """A real socket: struct-built datagrams sent to the source's own port (bound to port 0)."""
    e = sample("DAVIS240C", 2000, seed=3)
    grams = udp_datagrams("DAVIS240C", e, per=200, little=little, seq=seq)
    source = live.JaerUdpSource("127.0.0.1", 0, little_endian=little, sequence_numbers=seq)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for g in grams:
                tx.sendto(g, source.address)
        got: list[dmt22.Events] = []
        # count, not time: wait until every event arrived (loopback keeps order; a 4 MB
        # receive buffer holds these 10 datagrams), idle yields only end a stuck run
        idle = 0
        for item in source.packets(timeout_s=0.5):
            if item is None:
                idle += 1
                assert idle < 40, f"only {sum(len(g) for g in got)} of {len(e)} events in 20 s"
                continue
            got.append(item[0])
            if sum(len(g) for g in got) >= len(e):
                break
    finally:
        source.close()
    x = np.concatenate([g.x for g in got])
    y = np.concatenate([g.y for g in got])
    t = np.concatenate([g.t for g in got])
    p = np.concatenate([g.p for g in got])
    np.testing.assert_array_equal(x, e.x)
    np.testing.assert_array_equal(y, e.y)
    np.testing.assert_array_equal(t, e.t)
    np.testing.assert_array_equal(p, e.p)


# ---- AEDAT 2.0 ------------------------------------------------------------------------------


@pytest.mark.parametrize("chip", ["DAVIS240C", "DAVIS346", "DVS128"])
def test_aedat2_built_with_struct_reads_value_for_value(tmp_path: Path, chip: str) -> None:
    e = sample(chip)
    records = []
    for i in range(len(e)):
        a = address(chip, int(e.x[i]), int(e.y[i]), bool(e.p[i]))
        records.append((a, int(e.t[i]) & 0xFFFFFFFF))
        if i % 500 == 0:
            records.append((other_record(chip), int(e.t[i]) & 0xFFFFFFFF))
    path = tmp_path / f"{chip}.aedat"
    write_reference(path, records, chip=CHIPS[chip][0])
    back = dmt22.io.read(path)
    assert back.sensor == e.sensor
    np.testing.assert_array_equal(back.x, e.x)
    np.testing.assert_array_equal(back.y, e.y)
    np.testing.assert_array_equal(back.t, e.t)  # unwrapped past 2**32
    np.testing.assert_array_equal(back.p, e.p)
    info = dmt22.io.info(path)
    assert (info["events"], info["skipped"], info["wraps"]) == (len(e), 6, 1)
    # short chip names on the header line are accepted too
    write_reference(path, records, chip=chip)
    assert dmt22.io.read(path).equals(back)


@pytest.mark.parametrize("chip", ["DAVIS240C", "DAVIS346", "DVS128"])
def test_aedat2_we_write_is_jaers_layout(tmp_path: Path, chip: str) -> None:
    """Our file read as the documented layout: '#' header lines, then big-endian (uint32
    address, uint32 timestamp) pairs, as tonic's raw reader takes them."""
    e = sample(chip)
    path = tmp_path / f"ours_{chip}.aedat"
    dmt22.io.write(path, e)
    data = path.read_bytes()
    lines, start = [], 0
    while data[start : start + 1] == b"#":
        end = data.index(b"\r\n", start) + 2
        lines.append(data[start:end])
        start = end
    assert lines[0] == b"#!AER-DAT2.0\r\n"
    assert f"#AEChip: {CHIPS[chip][0]}\r\n".encode() in lines
    records = np.frombuffer(data[start:], dtype=[("address", ">u4"), ("t", ">u4")])
    want = [address(chip, int(a), int(b), bool(c)) for a, b, c in zip(e.x, e.y, e.p, strict=True)]
    np.testing.assert_array_equal(records["address"], want)
    np.testing.assert_array_equal(records["t"], e.t % 2**32)


# ---- CSV ------------------------------------------------------------------------------------

CSV_ROWS = [  # t, x, y, p
    (0, 0, 0, 1),
    (5, 239, 179, 0),
    (5, 12, 7, 1),
    (4_294_967_301, 100, 50, 0),
]


@pytest.mark.parametrize(
    ("header", "bom", "newline"),
    [("t,x,y,p", False, "\n"), ("x,y,t,p", True, "\r\n"), (" t , x , y , p ", False, "\r\n")],
)
def test_hand_written_csv_reads_its_rows(
    tmp_path: Path, header: str, bom: bool, newline: str
) -> None:
    names = [c.strip() for c in header.split(",")]
    lines = [header] + [
        ",".join(str(dict(zip("txyp", row, strict=True))[n]) for n in names) for row in CSV_ROWS
    ]
    path = tmp_path / "hand.csv"
    path.write_bytes((("\ufeff" if bom else "") + newline.join(lines) + newline).encode("utf-8"))
    assert dmt22.io.detect_format(path) == "csv"
    e = dmt22.io.read(path)
    assert e.t.tolist() == [r[0] for r in CSV_ROWS]
    assert e.x.tolist() == [r[1] for r in CSV_ROWS]
    assert e.y.tolist() == [r[2] for r in CSV_ROWS]
    assert e.p.tolist() == [bool(r[3]) for r in CSV_ROWS]
    assert e.sensor == (240, 180)


def test_csv_we_write_is_the_documented_text(tmp_path: Path) -> None:
    t, x, y, p = (list(c) for c in zip(*CSV_ROWS, strict=True))
    path = tmp_path / "ours.csv"
    dmt22.io.write(path, dmt22.Events(x, y, t, p))
    expected = "t,x@240,y@180,p\n" + "".join(f"{a},{b},{c},{d}\n" for a, b, c, d in CSV_ROWS)
    assert path.read_text() == expected


# ---- npz / npy ------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.int32, np.int64, np.uint32])
def test_npy_written_by_numpy_in_the_edat24_layout(tmp_path: Path, dtype: type) -> None:
    e = sample("DAVIS240C", 1000)
    t = e.t - int(e.t[0])  # the EDAT24 layout holds small timestamps
    table = np.stack([e.x, e.y, t, e.p]).astype(dtype)
    path = tmp_path / "numpy.npy"
    np.save(path, table)
    back = dmt22.io.read(path)
    np.testing.assert_array_equal(back.x, e.x)
    np.testing.assert_array_equal(back.y, e.y)
    np.testing.assert_array_equal(back.t, t)
    np.testing.assert_array_equal(back.p, e.p)
    # and numpy reads what we write: (4, N) int32, rows x, y, t, p
    ours = tmp_path / "ours.npy"
    dmt22.io.write(ours, back)
    loaded = np.load(ours)
    assert loaded.dtype == np.int32
    assert loaded.shape == (4, len(e))
    np.testing.assert_array_equal(loaded, np.stack([e.x, e.y, t, e.p.astype(np.int32)]))


def test_npz_written_by_numpy_and_ours_read_by_numpy(tmp_path: Path) -> None:
    e = sample("DAVIS346", 1000)
    path = tmp_path / "numpy.npz"
    np.savez(
        path,
        x=e.x.astype(np.int32),
        y=e.y.astype(np.int64),
        t=e.t,
        p=e.p.astype(np.uint8),
        width=np.int64(346),
        height=np.int64(260),
    )
    back = dmt22.io.read(path)
    assert back.sensor == (346, 260)
    np.testing.assert_array_equal(back.x, e.x)
    np.testing.assert_array_equal(back.y, e.y)
    np.testing.assert_array_equal(back.t, e.t)
    np.testing.assert_array_equal(back.p, e.p)
    ours = tmp_path / "ours.npz"
    dmt22.io.write(ours, back, extra={"origin": np.arange(len(e), dtype=np.uint8)})
    with np.load(ours, allow_pickle=False) as d:
        assert sorted(d.files) == ["height", "origin", "p", "t", "width", "x", "y"]
        np.testing.assert_array_equal(d["x"], e.x)
        np.testing.assert_array_equal(d["y"], e.y)
        np.testing.assert_array_equal(d["t"], e.t)
        np.testing.assert_array_equal(d["p"].astype(bool), e.p)
        assert (int(d["width"]), int(d["height"])) == (346, 260)
        np.testing.assert_array_equal(d["origin"], np.arange(len(e), dtype=np.uint8))
