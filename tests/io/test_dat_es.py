"""Prophesee DAT and Event Stream: files written by faery and expelliarmus (independent writers,
test-only dependencies) read as their own readers read them and as the events they were fed.

DAT in both header forms: faery's short one (``% Version``, ``% Width``, ``% Height``,
``% T0``; versions 1 and 2) and expelliarmus's Metavision-style one (``% Data file containing
CD events``, ``% Version 2``, no size). Event Stream 2 DVS files written by faery.
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import edat24_path, require

faery = require("faery", "dmt22[dev]")
expelliarmus = require("expelliarmus", "dmt22[dev]")


def stream(n: int, seed: int, w: int, h: int, span_us: int = 3_000_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, faery.EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(0, span_us, n)) + 1_000
    ev["x"] = rng.integers(0, w, n)
    ev["y"] = rng.integers(0, h, n)
    ev["on"] = rng.integers(0, 2, n).astype(bool)
    return ev


def edat24(name: str = "pick") -> np.ndarray:
    """A real DAVIS240C recording as faery's event array."""
    real = dmt22.io.read(edat24_path(name))
    ev = np.zeros(len(real), faery.EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["on"] = real.t, real.x, real.y, real.p
    return ev


def same(events: dmt22.Events, t, x, y, p) -> None:  # type: ignore[no-untyped-def]
    for name, ours, theirs in (("t", events.t, t), ("x", events.x, x), ("y", events.y, y)):
        assert np.array_equal(ours, np.asarray(theirs, np.int64)), name
    assert np.array_equal(events.p, np.asarray(p) > 0), "p"


@pytest.mark.parametrize("version", ["dat1", "dat2"])
def test_faery_dat_reads_as_faery_reads_it(tmp_path: Path, version: str) -> None:
    w, h = (304, 240) if version == "dat1" else (1280, 720)  # dat1 holds 9-bit x, 8-bit y
    ev = stream(40_000, 1, w, h)
    path = tmp_path / f"{version}.dat"
    faery.events_stream_from_array(ev, (w, h)).to_file(str(path), version=version)
    assert path.read_bytes().startswith(b"% Version")  # faery's short header
    events = dmt22.io.read(path)
    assert dmt22.io.detect_format(path) == "dat"
    assert events.sensor == (w, h)
    theirs = faery.events_stream_from_file(str(path)).to_array()
    same(events, theirs["t"], theirs["x"], theirs["y"], theirs["on"])
    same(events, ev["t"], ev["x"], ev["y"], ev["on"])  # faery's T0 line added back


def test_real_recording_through_faery_dat(tmp_path: Path) -> None:
    ev = edat24()
    path = tmp_path / "pick.dat"
    faery.events_stream_from_array(ev, (240, 180)).to_file(str(path), version="dat2")
    events = dmt22.io.read(path)
    same(events, ev["t"], ev["x"], ev["y"], ev["on"])
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000))
    assert sum(len(c) for c in chunks) == len(ev)
    assert np.array_equal(np.concatenate([c.t for c in chunks]), events.t)


def test_expelliarmus_dat_reads_as_expelliarmus_reads_it(tmp_path: Path) -> None:
    ev = stream(30_000, 2, 640, 480)
    faery_path = tmp_path / "seed.dat"
    faery.events_stream_from_array(ev, (640, 480)).to_file(str(faery_path), version="dat2")
    wizard = expelliarmus.Wizard(encoding="dat", fpath=str(faery_path))
    theirs = wizard.read()
    path = tmp_path / "expelliarmus.dat"
    wizard.save(str(path), theirs)
    head = path.read_bytes()[:200]
    assert b"% Data file containing CD events" in head
    assert b"Width" not in head
    with pytest.raises(ValueError, match="gives no sensor size"):
        dmt22.io.read(path)
    events = dmt22.io.read(path, width=640, height=480)
    again = expelliarmus.Wizard(encoding="dat", fpath=str(path)).read()
    same(events, again["t"], again["x"], again["y"], again["p"])
    assert main(["info", str(path), "--width", "640", "--height", "480", "--json"]) == 0


def test_event_stream_dvs_reads_as_faery_reads_it(tmp_path: Path) -> None:
    ev = stream(40_000, 3, 640, 480)
    path = tmp_path / "dvs.es"
    faery.events_stream_from_array(ev, (640, 480)).to_file(str(path))
    assert path.read_bytes()[:16] == b"Event Stream\x02\x00\x00\x01"
    assert dmt22.io.detect_format(path) == "es"
    events = dmt22.io.read(path)
    assert events.sensor == (640, 480)
    theirs = faery.events_stream_from_file(str(path)).to_array()
    same(events, theirs["t"], theirs["x"], theirs["y"], theirs["on"])
    # faery writes times from the first event (zero_t0): the fed events less their first time
    same(events, ev["t"] - ev["t"][0], ev["x"], ev["y"], ev["on"])


def test_real_recording_through_event_stream(tmp_path: Path) -> None:
    ev = edat24("screw")
    path = tmp_path / "screw.es"
    faery.events_stream_from_array(ev, (240, 180)).to_file(str(path))
    events = dmt22.io.read(path)
    same(events, ev["t"] - ev["t"][0], ev["x"], ev["y"], ev["on"])
    kept = tmp_path / "kept.npz"
    assert main(["filter", str(path), "-o", str(kept)]) == 0
    assert dmt22.io.read(kept).sensor == (240, 180)
    cut = tmp_path / "cut.es"
    cut.write_bytes(path.read_bytes()[:-2])
    with pytest.warns(dmt22.io.TruncatedFileWarning):
        assert len(dmt22.io.read(cut)) == len(ev) - 1


def test_event_stream_kinds_dmt22_does_not_read_are_named(tmp_path: Path) -> None:
    path = tmp_path / "generic.es"
    path.write_bytes(b"Event Stream\x02\x00\x00\x00" + b"\x05\x02ab")
    with pytest.raises(ValueError, match="generic events"):
        dmt22.io.read(path)
    path.write_bytes(b"Event Stream\x03\x00\x00\x01\x10\x00\x10\x00")
    with pytest.raises(ValueError, match=r"version 3\.0\.0 is not one dmt22 reads \(1\.x, 2\.x\)"):
        dmt22.io.read(path)


def test_event_stream_chunks_across_blocks_are_the_whole_file(tmp_path: Path) -> None:
    ev = edat24("pick")
    path = tmp_path / "pick.es"
    faery.events_stream_from_array(ev, (240, 180)).to_file(str(path))
    assert path.stat().st_size > 4 * (1 << 17)  # several of the reader's blocks
    whole = dmt22.io.read(path)
    chunks = list(dmt22.io.iter_chunks(path, chunk_events=77_777))
    for k in "xytp":
        assert np.array_equal(np.concatenate([getattr(c, k) for c in chunks]), getattr(whole, k))


@given(body=st.binary(max_size=600), kind=st.sampled_from([0, 1, 2, 3, 4]))
@settings(max_examples=300, deadline=None)
def test_any_bytes_after_a_header_read_or_fail_in_plain_words(body: bytes, kind: int) -> None:
    head = (
        b"% Version 2\n% Width 240\n% Height 180\n\x0c\x08",
        b"% Version 1\n% Width 240\n% Height 180\n\x00\x08",
        b"Event Stream\x02\x00\x00\x01\xf0\x00\xb4\x00",
        b"Event Stream\x02\x00\x00\x02\xf0\x00\xb4\x00",
        b"Event Stream\x01\x00\x01",  # version 1 ATIS, read at the size given
    )[kind]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "f.bin"
        path.write_bytes(head + body)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", dmt22.io.TruncatedFileWarning)
            try:
                events = dmt22.io.read(path, width=240, height=180)
            except dmt22.errors.BadFileError as e:
                message = str(e)
                if "at byte" not in message:
                    raise AssertionError(f"an error without its offset: {message}") from e
                return
            chunks = list(dmt22.io.iter_chunks(path, chunk_events=3, width=240, height=180))
        assert sum(len(c) for c in chunks) == len(events)
        assert events.sensor == (240, 180)
