"""v2e's HDF5 layout and faery's CSV dialect, from real recordings.

The v2e file is written with h5py as v2e writes it (``/events``, N x 4 uint32 rows t, x, y, p,
gzip, grown block by block) and read back against h5py's own read of it; the CSV is written by
faery (``t,x@W,y@H,on``) and read as faery reads it.
"""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main

from tests.helpers import edat24_path, require

h5py = require("h5py", "dmt22[h5]")
faery = require("faery", "dmt22[dev]")


def write_v2e(path: Path, events: dmt22.Events, block: int = 50_000) -> None:
    """Write `events` as v2e's EventEmulator does: rows appended to a growing dataset."""
    with h5py.File(path, "w") as f:
        ds = f.create_dataset(
            "events", shape=(0, 4), maxshape=(None, 4), dtype="uint32", compression="gzip"
        )
        rows = np.stack([events.t, events.x, events.y, events.p]).T.astype(np.uint32)
        for a in range(0, len(rows), block):
            part = rows[a : a + block]
            ds.resize(ds.shape[0] + len(part), axis=0)
            ds[-len(part) :] = part
        f.create_dataset("frame_ts", data=np.arange(3, dtype=np.uint32))  # v2e writes these too


def test_v2e_hdf5_reads_as_h5py_reads_it(tmp_path: Path) -> None:
    real = dmt22.io.read(edat24_path("place"))
    path = tmp_path / "v2e.h5"
    write_v2e(path, real)
    with pytest.raises(ValueError, match="no sensor size"):
        dmt22.io.read(path)
    events = dmt22.io.read(path, width=240, height=180)
    with h5py.File(path, "r") as f:
        theirs = f["events"][()]
    assert len(events) == len(theirs) == len(real)
    for j, k in enumerate("txy"):
        assert np.array_equal(getattr(events, k), theirs[:, j].astype(np.int64)), k
    assert np.array_equal(events.p, theirs[:, 3] > 0)
    chunks = list(dmt22.io.iter_chunks(path, step_us=30_000, width=240, height=180))
    assert np.array_equal(np.concatenate([c.t for c in chunks]), events.t)
    assert dmt22.io.info(path, width=240, height=180)["events"] == len(real)
    out = tmp_path / "kept.aedat4"
    args = ["filter", str(path), "--width", "240", "--height", "180", "-o", str(out)]
    assert main(args) == 0
    assert dmt22.io.sensor_of(out)[:2] == (240, 180)


def test_v2e_events_outside_the_size_given_are_named(tmp_path: Path) -> None:
    path = tmp_path / "v2e.h5"
    write_v2e(path, dmt22.Events([5, 300], [1, 2], [10, 20], [True, False], 346, 260))
    with pytest.raises(ValueError, match=r"\[1\] = 300 is outside the 240 x 180 sensor"):
        dmt22.io.read(path, width=240, height=180)
    assert dmt22.io.read(path, width=346, height=260).x.tolist() == [5, 300]


def test_faery_csv_reads_as_faery_reads_it(tmp_path: Path) -> None:
    real = dmt22.io.read(edat24_path("idle"))
    ev = np.zeros(len(real), faery.EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["on"] = real.t, real.x, real.y, real.p
    path = tmp_path / "faery.csv"
    faery.events_stream_from_array(ev, (240, 180)).to_file(str(path))
    assert path.read_bytes().startswith(b"t,x@240,y@180,on\r\n")
    assert dmt22.io.detect_format(path) == "csv"
    events = dmt22.io.read(path)
    assert events.sensor == (240, 180)  # from the header's x@240, y@180
    theirs = faery.events_stream_from_file(str(path)).to_array()
    for k in "txy":
        assert np.array_equal(getattr(events, k), theirs[k].astype(np.int64)), k
    assert np.array_equal(events.p, theirs["on"])
    assert np.array_equal(events.t, real.t)
    assert dmt22.io.read(path, width=300, height=200).sensor == (300, 200)
