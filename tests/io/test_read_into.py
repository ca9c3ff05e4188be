"""Whole-file reads decode into numpy columns the bindings allocate: the room a
format gives at first, grown when a compressed file holds more, equals the streamed reading."""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np


def _same_pixel(n: int) -> dmt22.Events:
    """`n` events of one pixel, 1000 per us: LZ4 packs them ~100x, far past the first room."""
    x = np.full(n, 5, np.uint16)
    y = np.full(n, 7, np.uint16)
    t = np.arange(n, dtype=np.int64) // 1000
    return dmt22.Events(x, y, t, np.arange(n) % 2 == 0, width=240, height=180)


def test_read_grows_its_columns_past_the_first_room(tmp_path: Path) -> None:
    ev = _same_pixel(1_500_000)
    path = tmp_path / "dense.aedat4"
    dmt22.io.write(path, ev)
    # the first room is the file's bytes / 4: several doublings are needed
    assert path.stat().st_size // 4 * 8 < len(ev)
    back = dmt22.io.read(path)
    assert back.equals(ev)
    assert back.t.flags.owndata
    assert back.t.flags.c_contiguous
    chunks = list(dmt22.io.iter_chunks(path, chunk_events=400_000))
    for name in "xytp":
        joined = np.concatenate([getattr(c, name) for c in chunks])
        assert np.array_equal(joined, getattr(ev, name)), name


def test_read_shrinks_the_room_of_skipped_records(tmp_path: Path) -> None:
    # AEDAT 2.0 makes room for every record; the APS records are skipped and their room given back
    ev = _same_pixel(200_000)
    path = tmp_path / "aps.aedat"
    dmt22.io.write(path, ev)
    aps = np.zeros((100_000, 2), ">u4")
    aps[:, 0] = 1 << 31
    aps[:, 1] = int(ev.t[-1])
    with open(path, "ab") as f:
        f.write(aps.tobytes())
    back = dmt22.io.read(path)
    assert back.equals(ev)
    assert len(back.x) == len(ev)
    assert back.x.base is None
