"""v2e's HDF5 layout: one dataset ``/events`` of N x 4 unsigned integers, rows (t, x, y, p).

v2e (the video-to-events emulator) writes t in microseconds and p as 0 (OFF) / 1 (ON), and no
sensor size (its default output is 346 x 260: give ``width=``, ``height=``). Each column is
served to :class:`dmt22.io.h5.Source` as if it were a one-dimensional dataset; the rows of a
block are read (and decompressed) once for all four columns.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The column of each field in a row of ``/events``.
COLUMNS = {"t": 0, "x": 1, "y": 2, "p": 3}


def is_v2e(h5py: Any, obj: Any) -> bool:
    """Return True when `obj` (the file's ``events`` member) is v2e's N x 4 integer dataset."""
    return (
        isinstance(obj, h5py.Dataset)
        and obj.ndim == 2
        and obj.shape[1] == 4
        and np.issubdtype(obj.dtype, np.integer)
    )


class _Rows:
    """The dataset and the last block of rows read from it."""

    def __init__(self, ds: Any) -> None:
        self.ds = ds
        self._key: tuple[int, int] | None = None
        self._rows: np.ndarray = np.zeros((0, 4), ds.dtype)

    def get(self, index: slice) -> np.ndarray:
        start, stop, _ = index.indices(self.ds.shape[0])
        if self._key != (start, stop):
            self._rows = np.asarray(self.ds[start:stop])
            self._key = (start, stop)
        return self._rows


class Column:
    """Column `k` of v2e's ``/events``, read like a one-dimensional dataset (``[a:b]``)."""

    def __init__(self, rows: _Rows, k: str) -> None:
        self._rows, self._j = rows, COLUMNS[k]
        ds = rows.ds
        self.dtype = ds.dtype
        self.ndim = 1
        self.name = f"{ds.name}[:, {self._j}] ({k})"
        self.id = ds.id  # its storage size bounds the length it claims

    def __len__(self) -> int:
        return int(self._rows.ds.shape[0])

    def __getitem__(self, index: slice) -> np.ndarray:
        return self._rows.get(index)[:, self._j]

    def read_direct(self, dst: np.ndarray, index: Any) -> None:
        """Copy the rows `index` of this column into `dst`, as h5py's ``read_direct``."""
        dst[...] = self[index]


def columns(ds: Any) -> dict[str, Column]:
    """Return the columns x, y, t, p of v2e's ``/events`` dataset `ds`."""
    rows = _Rows(ds)
    return {k: Column(rows, k) for k in "xytp"}
