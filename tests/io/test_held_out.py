"""Held-out files: written by faery with options the other tests and fixtures do not use (other
sensor sizes, versions, no events, a single event, long silences), read as faery reads them.

The readers must not be tuned to the fixtures' DAVIS240C, 640 x 480 and 1280 x 720 streams.
"""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np
import pytest

from tests.helpers import require

faery = require("faery", "dmt22[dev]")


def stream(n: int, seed: int, w: int, h: int, span_us: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, faery.EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(0, span_us, n)) + 17
    ev["x"] = rng.integers(0, w, n)
    ev["y"] = rng.integers(0, h, n)
    ev["on"] = rng.integers(0, 2, n).astype(bool)
    return ev


CASES = [
    # (file name, faery version, sensor, events, span in us)
    ("one.raw", "evt2", (1, 1), 1, 1),
    ("wide.raw", "evt2", (2048, 2048), 3_000, 90_000_000),  # 11-bit addresses, 34-bit time
    ("none.raw", "evt3", (1280, 720), 0, 1),
    ("sparse.raw", "evt3", (2048, 3), 2_000, 600_000_000),  # TIME_HIGH wraps every 16.7 s
    ("odd.raw", "evt3", (333, 77), 20_000, 2_000_000),
    ("one.dat", "dat2", (4, 1), 1, 1),
    ("none.dat", "dat2", (1280, 720), 0, 1),
    ("big.dat", "dat2", (8192, 8192), 5_000, 10_000_000),
    ("small.dat", "dat1", (33, 17), 4_000, 5_000_000_000),  # past 2^32 us: u32 wraps
    ("one.es", None, (8192, 1), 1, 1),
    ("none.es", None, (7, 9), 0, 1),
    ("odd.csv", None, (31, 5), 500, 1_000_000),
]


#: Held-out files faery 0.7.1's own reader misreads: dmt22 is checked against the events faery
#: was given instead, and faery's misreading is checked so that a fixed faery is noticed.
FAERY_MISREADS = ("sparse.raw", "none.dat")


@pytest.mark.parametrize(("name", "version", "size", "n", "span"), CASES)
def test_held_out_files_read_as_faery_reads_them(
    tmp_path: Path, name: str, version: str | None, size: tuple[int, int], n: int, span: int
) -> None:
    w, h = size
    ev = stream(n, n + w, w, h, span)
    path = tmp_path / name
    kwargs: dict[str, object] = {"version": version} if version else {}
    if name.endswith(".raw"):
        kwargs["zero_t0"] = False  # the sensor's own times, as a camera writes them
    faery.events_stream_from_array(ev, size).to_file(str(path), **kwargs)
    ours = dmt22.io.read(path)
    assert ours.sensor == size
    assert len(ours) == n
    if name in FAERY_MISREADS:
        if name == "none.dat":  # its DAT reader fails on the header-only file it writes
            with pytest.raises(RuntimeError, match="failed to fill whole buffer"):
                faery.events_stream_from_file(str(path)).to_array()
        else:  # its EVT 3.0 reader holds t still after a TIME_HIGH jump across a 24-bit wrap
            misread = faery.events_stream_from_file(str(path)).to_array()
            assert not np.array_equal(misread["t"], ev["t"])
        theirs = ev  # the events faery was given (the sensor's own times)
    else:
        theirs = faery.events_stream_from_file(str(path)).to_array()
    assert len(theirs) == n
    for k, col in (("t", "t"), ("x", "x"), ("y", "y"), ("p", "on")):
        assert np.array_equal(getattr(ours, k), theirs[col].astype(getattr(ours, k).dtype)), k
    if name.endswith(".raw"):  # and as the events faery was given
        assert np.array_equal(ours.t, ev["t"].astype(np.int64))
    chunks = list(dmt22.io.iter_chunks(path, chunk_events=777))
    assert sum(len(c) for c in chunks) == n
    assert dmt22.io.info(path)["events"] == n
