"""Prophesee RAW EVT 2.0 / 2.1 / 3.0: files written by faery (an independent writer, test-only
dependency) compared event for event with what it was fed and with faery's own reader; EVT 2.1
and hand-made edge cases built word by word with `struct` from Prophesee's documented layout."""

from __future__ import annotations

import struct
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from helpers import require
from hypothesis import given, settings
from hypothesis import strategies as st

faery = require("faery", "dmt22[dev]")


def stream(n: int, seed: int, span_us: int, w: int = 640, h: int = 480) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, faery.EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(0, span_us, n)) + 1_000
    ev["x"] = rng.integers(0, w, n)
    ev["y"] = rng.integers(0, h, n)
    ev["on"] = rng.integers(0, 2, n).astype(bool)
    return ev


def write_faery(path: Path, ev: np.ndarray, version: str, w: int = 640, h: int = 480) -> None:
    faery.events_stream_from_array(ev, (w, h)).to_file(str(path), version=version)


def canonical(t, x, y, p) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Events in (t, y, x, p) order: encoders may reorder events of the same timestamp."""
    order = np.lexsort((np.asarray(p, bool), x, y, t))
    return np.stack([np.asarray(c, np.int64)[order] for c in (t, x, y, p)])


def same_as_fed(events: dmt22.Events, ev: np.ndarray) -> None:
    got = canonical(events.t, events.x, events.y, events.p)
    assert np.array_equal(got, canonical(ev["t"], ev["x"], ev["y"], ev["on"]))


@pytest.mark.parametrize("version", ["evt2", "evt3"])
@pytest.mark.parametrize("seed", [0, 1])
def test_faery_files_read_as_faery_reads_them(tmp_path: Path, version: str, seed: int) -> None:
    ev = stream(50_000, seed, span_us=5_000_000)  # inside one 24-bit EVT 3 time range
    ev["x"][::7] = ev["x"][1::7][: len(ev["x"][::7])]  # same-pixel runs make EVT 3 vectors
    path = tmp_path / f"{version}.raw"
    write_faery(path, ev, version)
    events = dmt22.io.read(path)
    assert events.sensor == (640, 480)
    same_as_fed(events, ev)
    theirs = faery.events_stream_from_file(str(path)).to_array()
    for col, ours in (("t", events.t), ("x", events.x), ("y", events.y), ("on", events.p)):
        assert np.array_equal(theirs[col], ours), col  # same order, event for event


@pytest.mark.parametrize("version", ["evt2", "evt3"])
def test_sparse_long_files_unwrap_time(tmp_path: Path, version: str) -> None:
    # 60 s with gaps of seconds: EVT 3's 24-bit time wraps 3 times between sparse TIME_HIGHs
    # (faery 0.7.1's own reader clamps t there; dmt22 gives back what was written)
    ev = stream(3_000, 2, span_us=60_000_000)
    path = tmp_path / f"{version}.raw"
    write_faery(path, ev, version)
    same_as_fed(dmt22.io.read(path), ev)
    info = dmt22.io.info(path)
    assert info["format"] == "evt"
    assert info["events"] == 3_000
    assert info["wraps"] == (3 if version == "evt3" else 0)
    assert info["chip"] == f"Prophesee EVT {version[-1]}.0"


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(0, 400),
    seed=st.integers(0, 2**32 - 1),
    span=st.sampled_from([10, 5_000, 3_000_000, 40_000_000]),
    version=st.sampled_from(["evt2", "evt3"]),
)
def test_faery_round_trip_property(
    tmp_path_factory: pytest.TempPathFactory, n: int, seed: int, span: int, version: str
) -> None:
    ev = stream(n, seed, span_us=span, w=100, h=50)
    path = tmp_path_factory.mktemp("evt") / "p.raw"
    write_faery(path, ev, version, 100, 50)
    events = dmt22.io.read(path)
    same_as_fed(events, ev)
    chunks = list(dmt22.io.iter_chunks(path, step_us=max(1, span // 7), chunk_events=37))
    assert all(len(c) <= 37 for c in chunks)
    joined = np.concatenate([c.t for c in chunks]) if chunks else np.zeros(0, np.int64)
    assert np.array_equal(joined, events.t)


def test_chunks_are_the_whole_file(tmp_path: Path) -> None:
    ev = stream(300_000, 3, span_us=12_000_000)
    path = tmp_path / "c.raw"
    write_faery(path, ev, "evt3")
    whole = dmt22.io.read(path)
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000))
    assert sum(len(c) for c in chunks) == len(whole)
    t0 = int(whole.t[0])
    for k, c in enumerate(chunks):
        assert ((c.t >= t0 + k * 30_000) & (c.t < t0 + (k + 1) * 30_000)).all()
    for col in "xytp":
        assert np.array_equal(
            np.concatenate([getattr(c, col) for c in chunks]), getattr(whole, col)
        )


# --- words built with struct from Prophesee's documented layouts ---------------------------


def evt2_cd(on: int, t_low: int, x: int, y: int) -> int:
    return on << 28 | t_low << 22 | x << 11 | y


def evt21_words(events: list[tuple[int, int, int, int]], legacy: bool) -> bytes:
    """EVT 2.1 words for (t, x, y, on) events: one TIME_HIGH per 64 us, then groups of events of
    the same t, y and polarity in 32-pixel-aligned columns, as a reference encoder would."""
    out = b""
    high = None
    groups: dict[tuple[int, int, int, int], int] = {}
    for t, x, y, on in events:
        groups.setdefault((t, y, on, x & ~31), 0)
        groups[(t, y, on, x & ~31)] |= 1 << (x & 31)
    for (t, y, on, x0), mask in sorted(groups.items()):
        if t >> 6 != high:
            high = t >> 6
            out += pack21(0x8 << 28 | high, 0, legacy)
        out += pack21(on << 28 | (t & 63) << 22 | x0 << 11 | y, mask, legacy)
    return out


def pack21(head: int, mask: int, legacy: bool) -> bytes:
    # the word is head << 32 | mask, little-endian; legacy (IMX636) sends the head half first
    return struct.pack("<II", head, mask) if legacy else struct.pack("<Q", head << 32 | mask)


@pytest.mark.parametrize("legacy", [False, True])
def test_evt21_from_struct_words(tmp_path: Path, legacy: bool) -> None:
    rng = np.random.default_rng(5)
    n = 5_000
    t = np.sort(rng.integers(0, 200_000, n))
    x, y = rng.integers(0, 320, n), rng.integers(0, 320, n)
    on = rng.integers(0, 2, n)
    fed = sorted(
        {(int(a), int(b), int(c), int(d)) for a, b, c, d in zip(t, x, y, on, strict=False)}
    )
    endian = ";endianness=legacy" if legacy else ""
    head = f"% evt 2.1\n% format EVT21{endian};height=320;width=320\n% end\n".encode()
    path = tmp_path / "e21.raw"
    path.write_bytes(head + evt21_words(fed, legacy))
    events = dmt22.io.read(path)
    expected = np.array(fed).T
    assert np.array_equal(canonical(events.t, events.x, events.y, events.p), canonical(*expected))
    assert dmt22.io.info(path)["chip"] == "Prophesee EVT 2.1"


def evt2_file(tmp_path: Path, words: list[int], header: str = "% geometry 640x480\n") -> Path:
    path = tmp_path / "w.raw"
    path.write_bytes(f"% evt 2.0\n{header}".encode() + struct.pack(f"<{len(words)}I", *words))
    return path


def test_triggers_and_others_are_skipped_and_counted(tmp_path: Path) -> None:
    words = [0x8000_0001, evt2_cd(1, 2, 5, 6), 0xA000_0101, 0xE000_0000, 0xF000_0000]
    words += [evt2_cd(0, 3, 7, 8)]
    path = evt2_file(tmp_path, words)
    events = dmt22.io.read(path)
    assert events.t.tolist() == [66, 67]
    assert events.x.tolist() == [5, 7]
    assert events.p.tolist() == [True, False]
    info = dmt22.io.info(path)
    assert (info["events"], info["skipped"]) == (2, 3)


def test_time_going_back_is_an_error_with_the_offset(tmp_path: Path) -> None:
    # the second TIME_HIGH drops by less than half the 34-bit range: not a wrap
    words = [0x8000_0010, evt2_cd(1, 0, 1, 1), 0x8000_0008, evt2_cd(1, 0, 2, 2)]
    path = evt2_file(tmp_path, words)
    at = len(b"% evt 2.0\n% geometry 640x480\n") + 12
    with pytest.raises(
        ValueError, match=rf"w.raw: at byte {at}: timestamp decreases from 1024 to 512"
    ):
        dmt22.io.read(path)
    with pytest.raises(ValueError, match=rf"at byte {at}"):
        list(dmt22.io.iter_chunks(path, chunk_events=1))


def test_bad_words_and_headers(tmp_path: Path) -> None:
    at = len(b"% evt 2.0\n% geometry 640x480\n") + 4
    with pytest.raises(ValueError, match=rf"at byte {at}: reserved EVT 2.0 word type 0x3"):
        dmt22.io.read(evt2_file(tmp_path, [0x8000_0000, 0x3000_0000]))
    with pytest.raises(ValueError, match=r"event at \(640, 0\) is outside the 640 x 480 sensor"):
        dmt22.io.read(evt2_file(tmp_path, [evt2_cd(1, 0, 640, 0)]))
    no_size = evt2_file(tmp_path, [evt2_cd(1, 0, 300, 200)], header="")
    with pytest.raises(ValueError, match="give width and height"):
        dmt22.io.read(no_size)
    events = dmt22.io.read(no_size, width=304, height=240)
    assert events.sensor == (304, 240)
    assert events.x.tolist() == [300]
    assert [len(c) for c in dmt22.io.iter_chunks(no_size, width=304, height=240)] == [1]
    assert main(["info", str(no_size), "--width", "304", "--height", "240", "--json"]) == 0
    path = tmp_path / "v.raw"
    path.write_bytes(b"% geometry 10x10\n% end\n\x00\x00")
    with pytest.raises(ValueError, match="names no EVT version"):
        dmt22.io.read(path)


def test_detected_from_content_not_extension(tmp_path: Path) -> None:
    ev = stream(1_000, 4, span_us=1_000_000)
    path = tmp_path / "recording.bin"
    write_faery(tmp_path / "r.raw", ev, "evt3")
    (tmp_path / "r.raw").rename(path)
    assert dmt22.io.detect_format(path) == "evt"
    same_as_fed(dmt22.io.read(path), ev)
    bare = tmp_path / "bare.raw"
    bare.write_bytes(b"\x00\x80" * 8)
    with pytest.raises(ValueError, match="without the '%' text header"):
        dmt22.io.read(bare)
    with pytest.raises(ValueError, match="read only"):
        dmt22.io.write(tmp_path / "out.raw", dmt22.io.read(path))


def test_truncated_last_word_warns(tmp_path: Path) -> None:
    path = evt2_file(tmp_path, [0x8000_0000, evt2_cd(1, 1, 1, 1)])
    path.write_bytes(path.read_bytes() + b"\x01\x02")
    with pytest.warns(dmt22.io.TruncatedFileWarning, match="last 2 bytes"):
        assert len(dmt22.io.read(path)) == 1


def test_cli_info_and_filter(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ev = stream(20_000, 6, span_us=2_000_000, w=240, h=180)
    path = tmp_path / "f.raw"
    write_faery(path, ev, "evt3", 240, 180)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "evt" in out
    assert "20000" in out.replace(",", "")
    assert main(["filter", str(path), "-o", str(tmp_path / "f.npz")]) == 0
    kept = dmt22.io.read(tmp_path / "f.npz")
    assert kept.sensor == (240, 180)
    assert 0 < len(kept) <= 20_000
