"""jAER AEDAT 2.0 headers as people's machines write them (UTF-8 and Latin-1 lines), the sensor
kept from input to output on every path (also with no events), and CSV with a byte-order mark.
Files are built byte by byte from the documented layouts (struct), not by dmt22's writer."""

from __future__ import annotations

import struct
from pathlib import Path

import dmt22
import dmt22.cli
import numpy as np
import pytest
from aedat2_ref import davis_address, events_to_records, write_reference

from tests.helpers import edat24_path

DAVIS346 = "eu.seebetter.ini.chips.davis.DAVIS346B"


def jaer_file(
    path: Path,
    user: bytes,
    events: list[tuple[int, int, bool, int]],
    *,
    chip: str = DAVIS346,
    end_marker: bool = True,
) -> bytes:
    """Header lines as jAER writes them, with a user name and a path in some encoding."""
    lines = [
        b"#!AER-DAT2.0",
        b"# This is a raw AE data file - do not edit",
        b"# Data format is int32 address, int32 timestamp (8 bytes total), repeated for each event",
        b"# Timestamps tick is 1 us",
        b"# created Mon Dec 14 10:00:00 CET 2026",
        b"# User name: " + user,
        b"# Path: C:\\Users\\" + user + b"\\jAER",
        b"#AEChip: " + chip.encode(),
    ]
    if end_marker:
        lines.append(b"#End Of ASCII Header")
    head = b"".join(line + b"\r\n" for line in lines)
    body = b"".join(struct.pack(">II", davis_address(x, y, p), t) for x, y, p, t in events)
    path.write_bytes(head + body)
    return head


EVENTS = [(345, 259, True, 5), (0, 0, False, 9), (17, 141, True, 12)]  # y=141: an address byte '#'


@pytest.mark.parametrize(
    ("encoding", "user"), [("utf-8", "Jürgen Müller"), ("latin-1", "Jürgen Müller")]
)
@pytest.mark.parametrize("end_marker", [True, False])
def test_non_ascii_header_lines(tmp_path: Path, encoding: str, user: str, end_marker: bool) -> None:
    path = tmp_path / f"{encoding}.aedat"
    head = jaer_file(path, user.encode(encoding), EVENTS, end_marker=end_marker)
    e = dmt22.io.read(path)
    assert e.sensor == (346, 260)
    assert list(zip(e.x.tolist(), e.y.tolist(), e.p.tolist(), e.t.tolist(), strict=True)) == EVENTS
    info = dmt22.io.info(path)
    assert info["chip"] == DAVIS346
    assert f"# User name: {user}" in info["header"]
    assert len(info["header"]) == head.count(b"\n")
    assert info["skipped"] == 0


def test_sensor_survives_filter_and_write(tmp_path: Path) -> None:
    # a DAVIS346 recording with no events at all: only the header
    empty = tmp_path / "empty346.aedat"
    jaer_file(empty, b"lab", [])
    for ext in (".aedat", ".aedat4", ".npz"):
        out = tmp_path / f"out{ext}"
        assert dmt22.cli.main(["filter", str(empty), "-o", str(out)]) == 0
        back = dmt22.io.read(out)
        assert (len(back), back.sensor) == (0, (346, 260)), ext
    assert dmt22.io.info(tmp_path / "out.aedat")["chip"] == DAVIS346
    assert dmt22.io.sensor_of(tmp_path / "out.aedat4") == (346, 260, DAVIS346)
    # with events, through filter and through io.write, the jAER chip class is kept
    full = tmp_path / "full346.aedat"
    rng = np.random.default_rng(3)
    n = 3000
    events = sorted(
        zip(
            rng.integers(0, 346, n).tolist(),
            rng.integers(0, 260, n).tolist(),
            (rng.random(n) < 0.5).tolist(),
            np.sort(rng.integers(0, 10**6, n)).tolist(),
            strict=True,
        ),
        key=lambda r: r[3],
    )
    jaer_file(
        full, "Jürgen".encode("latin-1"), events, chip="eu.seebetter.ini.chips.davis.Davis346blue"
    )
    out = tmp_path / "filtered.aedat"
    assert dmt22.cli.main(["filter", str(full), "-o", str(out)]) == 0
    assert dmt22.io.info(out)["chip"] == "eu.seebetter.ini.chips.davis.Davis346blue"
    assert dmt22.io.read(out).equals(dmt22.filters.apply(dmt22.io.read(full)))
    written = tmp_path / "written.aedat"
    dmt22.io.write(written, dmt22.io.read(full))
    assert dmt22.io.info(written)["chip"] == DAVIS346
    assert dmt22.io.read(written).equals(dmt22.io.read(full))


def test_csv_with_a_byte_order_mark(tmp_path: Path) -> None:
    text = "t,x,y,p\n5,239,179,1\n9,0,0,0\n"
    plain, bom = tmp_path / "plain.csv", tmp_path / "bom.csv"
    plain.write_bytes(text.encode())
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert dmt22.io.detect_format(bom) == "csv"
    a, b = dmt22.io.read(plain), dmt22.io.read(bom)
    assert a.equals(b)
    assert b.x.tolist() == [239, 0]
    assert b.t.tolist() == [5, 9]
    assert dmt22.io.info(bom)["events"] == 2


def test_flip_x_gives_jaers_view(tmp_path: Path) -> None:
    """jAER's DAVIS extractor sets x = sizeX - 1 - (address bits 12-21); dmt22 gives the bits
    themselves unless flip_x=True (``--flip-x``)."""
    real = dmt22.io.read(edat24_path("place"))[:20_000]
    path = tmp_path / "place.aedat"
    write_reference(path, events_to_records(real.x, real.y, real.t, real.p))
    raw_x = real.x.astype(np.int64)  # the address bits written
    stored = dmt22.io.read(path)
    assert np.array_equal(stored.x, raw_x)
    jaer = dmt22.io.read(path, flip_x=True)
    assert np.array_equal(jaer.x, 239 - raw_x)
    for k in "ytp":
        assert np.array_equal(getattr(jaer, k), getattr(real, k)), k
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000, flip_x=True))
    assert np.array_equal(np.concatenate([c.x for c in chunks]), jaer.x)
    with dmt22.io.open(path, flip_x=True) as reader:
        assert np.array_equal(reader.read().x, jaer.x)
        assert reader.info()["events"] == len(real)
    # the CLI's --flip-x, with every filter off so every event is kept
    off = ["--no-first-event", "--no-background-activity", "--no-hot-pixel"]
    off += ["--no-refractory", "--no-polarity"]
    out = tmp_path / "jaer.npz"
    assert dmt22.cli.main(["filter", str(path), "--flip-x", *off, "-o", str(out)]) == 0
    kept = dmt22.io.read(out)
    assert np.array_equal(kept.x, 239 - raw_x)
    assert np.array_equal(kept.t, real.t)
