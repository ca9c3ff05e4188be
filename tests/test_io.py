"""File I/O of this issue's formats: npz and the EDAT24 npy, round trips, atomic writes."""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np
import pytest
from helpers import edat24_path, random_stream


def test_npz_round_trip(tmp_path: Path) -> None:
    e = random_stream(10_000, width=346, height=260)
    path = tmp_path / "e.npz"
    dmt22.io.write(path, e, extra={"origin": np.arange(len(e), dtype=np.uint8)})
    back = dmt22.io.read(path)
    assert back.equals(e)
    assert back.sensor == (346, 260)
    with np.load(path) as data:
        assert data["origin"].dtype == np.uint8


def test_npy_round_trip_and_edat24_layout(tmp_path: Path) -> None:
    e = dmt22.io.read(edat24_path("pick"))
    assert e.sensor == (240, 180)
    assert len(e) == 118_558
    path = tmp_path / "pick.npy"
    dmt22.io.write(path, e)
    assert dmt22.io.read(path).equals(e)
    raw = np.load(path)
    assert raw.shape == (4, len(e))
    assert raw.dtype == np.int32


def test_bad_files_get_clear_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"hello world")
    with pytest.raises(ValueError, match=r"junk\.bin: not a format"):
        dmt22.io.read(junk)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((3, 5), np.int32))
    with pytest.raises(ValueError, match=r"wrong.npy: expected the EDAT24 layout"):
        dmt22.io.read(wrong)
    outside = tmp_path / "outside.npy"
    np.save(outside, np.array([[0, 300], [0, 0], [0, 1], [0, 1]], np.int32))
    with pytest.raises(ValueError, match=r"outside.npy: x\[1\] = 300"):
        dmt22.io.read(outside)
    with pytest.raises(FileNotFoundError):
        dmt22.io.read(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="cannot write format"):
        dmt22.io.write(tmp_path / "e.txt", random_stream(10))


def test_failed_write_leaves_nothing_behind(tmp_path: Path) -> None:
    e = dmt22.Events([0], [0], [2**40], [1])
    target = tmp_path / "big.npy"
    with pytest.raises(ValueError, match="int32"):
        dmt22.io.write(target, e)
    assert list(tmp_path.iterdir()) == []
    target.write_bytes(b"old")

    class Boom(Exception):
        pass

    def explode(*_: object, **__: object) -> None:
        raise Boom

    mp = pytest.MonkeyPatch()
    mp.setattr(np, "save", explode)
    try:
        with pytest.raises(Boom):
            dmt22.io.write(target, dmt22.Events([0], [0], [5], [1]))
    finally:
        mp.undo()
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["big.npy"]
