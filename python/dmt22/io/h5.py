"""HDF5 event files in the DSEC / tonic / E-RAFT layout, read in bounded chunks with h5py.

The layout: a group ``events`` with one-dimensional datasets ``x``, ``y`` (pixels), ``t`` (us)
and ``p`` (0/1, or -1/1; > 0 is ON) of equal length; an optional root dataset ``t_offset`` (us,
added to every ``t``, as DSEC stores it) and ``ms_to_idx`` (for each millisecond k of ``t``, the
index of the first event at or after k ms), which bounds how much is read for each time chunk.
The sensor size comes from ``width`` / ``height`` or ``sensor_size`` attributes (on the file or
on ``events``), otherwise from the caller. v2e's layout, one ``events`` dataset of N x 4 rows
(t, x, y, p), is read the same way (:mod:`dmt22.io.h5_v2e`). Datasets are read ``BLOCK``
events at a time, never whole. Needs h5py (``pip install 'dmt22[h5]'``); only this module
imports it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from dmt22.events import Events
from dmt22.io import h5_v2e

#: The HDF5 signature, at byte 0 or at 512, 1024, 2048... when the file has a user block.
SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: Events read from each dataset at a time.
BLOCK = 1 << 20
#: A dataset may claim at most this many times the bytes it stores (compression ratio).
MAX_RATIO = 1000
#: HDF5 filters a user is likely to meet without a plugin, by filter id.
_KNOWN_FILTERS = {
    36559: "Prophesee's ECF codec: install the ECF HDF5 plugin of Prophesee's OpenEB / "
    "Metavision SDK (hdf5_ecf) and point HDF5_PLUGIN_PATH at it",
    32001: "Blosc: pip install hdf5plugin and import it before reading",
    32004: "LZ4: pip install hdf5plugin and import it before reading",
    32008: "bitshuffle: pip install hdf5plugin and import it before reading",
    32015: "Zstandard: pip install hdf5plugin and import it before reading",
}


def has_signature(read_at: Callable[[int, int], bytes]) -> bool:
    """Return True when a file carries the HDF5 signature (at 0, 512, 1024, ... bytes).

    `read_at(offset, n)` gives up to `n` bytes of the file from `offset` (an open file's
    ``_core.OpenFile.read_at``: no second open).
    """
    offset = 0
    while True:
        head = read_at(offset, 8)
        if head == SIGNATURE:
            return True
        if len(head) < 8 or offset >= 1 << 20:
            return False
        offset = 512 if offset == 0 else offset * 2


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:
        raise ModuleNotFoundError(
            "reading HDF5 event files needs h5py: pip install 'dmt22[h5]'"
        ) from None
    return h5py


def _check_filters(h5py: Any, path: Path, ds: Any) -> None:
    plist = ds.id.get_create_plist()
    for i in range(plist.get_nfilters()):
        code, _flags, _values, name = plist.get_filter(i)
        if not h5py.h5z.filter_avail(code):
            shown = name.decode("ascii", "replace") if isinstance(name, bytes) else str(name)
            hint = _KNOWN_FILTERS.get(code, "install the HDF5 plugin that provides it")
            raise ValueError(
                f"{path}: dataset {ds.name} is compressed with HDF5 filter {code} "
                f"({shown or 'unnamed'}), which this h5py cannot decode: {hint}"
            )


def _size_attr(attrs: Any) -> tuple[int, int] | None:
    if "width" in attrs and "height" in attrs:
        return int(attrs["width"]), int(attrs["height"])
    if "sensor_size" in attrs:
        size = np.asarray(attrs["sensor_size"]).ravel()
        if size.size >= 2:
            return int(size[0]), int(size[1])
    return None


class Source:
    """An open HDF5 event file: its datasets, sensor, ``t_offset`` and ``ms_to_idx``.

    Use as a context manager (it holds the file open). `file`: the file already open (read
    through it, not opened again by name; it stays open after).
    """

    def __init__(
        self,
        path: Path,
        width: int | None = None,
        height: int | None = None,
        file: BinaryIO | None = None,
    ) -> None:
        h5py = _h5py()
        self.path = path
        try:
            self.file = h5py.File(path if file is None else file, "r")
        except OSError as e:
            raise ValueError(f"{path}: not a readable HDF5 file ({e})") from None
        try:
            self._open(h5py, width, height)
        except BaseException:
            self.file.close()
            raise

    def _open(self, h5py: Any, width: int | None, height: int | None) -> None:
        f, path = self.file, self.path
        group = f.get("events")
        if h5_v2e.is_v2e(h5py, group):  # v2e: one N x 4 dataset of rows t, x, y, p
            _check_filters(h5py, path, group)
            self._opened(h5py, h5_v2e.columns(group), group, width, height)
            return
        if not isinstance(group, h5py.Group):
            if isinstance(f.get("CD/events"), h5py.Dataset):
                _check_filters(h5py, path, f["CD/events"])
                raise ValueError(
                    f"{path}: Prophesee's own HDF5 layout (CD/events) is not read; "
                    "dmt22 reads the DSEC / tonic layout (events/x, y, t, p)"
                )
            raise ValueError(
                f"{path}: no group 'events' with datasets x, y, t, p (the DSEC / tonic "
                f"layout); the file holds {sorted(f.keys())}"
            )
        self.columns: dict[str, Any] = {}
        for k in "xytp":
            ds = group.get(k)
            if not isinstance(ds, h5py.Dataset):
                raise ValueError(f"{path}: events/{k} is missing (need events/x, y, t, p)")
            if ds.ndim != 1 or not (np.issubdtype(ds.dtype, np.integer) or ds.dtype == np.bool_):
                raise ValueError(
                    f"{path}: {ds.name} must be one-dimensional integers, got {ds.dtype} "
                    f"of shape {ds.shape}"
                )
            _check_filters(h5py, path, ds)
            self.columns[k] = ds
        self._opened(h5py, self.columns, group, width, height)

    def _opened(
        self, h5py: Any, columns: dict[str, Any], group: Any, width: int | None, height: int | None
    ) -> None:
        """Check the columns' lengths, read ``t_offset``, ``ms_to_idx`` and the sensor."""
        f, path = self.file, self.path
        self.columns = columns
        lengths = {k: len(ds) for k, ds in self.columns.items()}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"{path}: events/x, y, t, p differ in length {lengths}")
        self.n = lengths["t"]
        # outputs are sized by the datasets' lengths: refuse lengths the file does not back
        # (unwritten chunks read as fill values, so a tiny file could claim any length)
        for ds in self.columns.values():
            stored = ds.id.get_storage_size()
            if self.n and self.n * ds.dtype.itemsize > MAX_RATIO * max(stored, 1):
                raise ValueError(
                    f"{path}: {ds.name} claims {self.n} events but stores only {stored} bytes"
                )
        self.t_offset = 0
        if "t_offset" in f:
            self.t_offset = int(np.asarray(f["t_offset"][()]).ravel()[0])
        self.ms_to_idx: Any = None
        if isinstance(f.get("ms_to_idx"), h5py.Dataset) and f["ms_to_idx"].ndim == 1:
            self.ms_to_idx = f["ms_to_idx"]
        size = _size_attr(group.attrs) or _size_attr(f.attrs)
        if width is not None and height is not None:
            size = (width, height)
        if size is None:
            raise ValueError(
                f"{path}: the file has no sensor size (width/height or sensor_size "
                "attributes); give width= and height= (DSEC: 640 x 480)"
            )
        self.width, self.height = size
        self._last_t: int | None = None

    def __enter__(self) -> Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.file.close()

    def read_range(self, start: int, stop: int) -> Events:
        """Events ``start:stop`` (indices), checked, with ``t_offset`` added."""
        n = stop - start
        cols = (np.empty(n, np.uint16), np.empty(n, np.uint16), np.empty(n, np.int64))
        p = np.empty(n, np.bool_)
        self.read_into(start, stop, *cols, p)
        return Events._trusted(*cols, p, self.width, self.height)

    def _column(self, k: str, start: int, stop: int, dst: np.ndarray) -> np.ndarray:
        """Read ``events/k[start:stop]``: straight into `dst` when the types match."""
        ds = self.columns[k]
        if ds.dtype == dst.dtype and stop > start:
            ds.read_direct(dst, np.s_[start:stop])
            return dst
        return np.asarray(ds[start:stop])

    def read_into(
        self,
        start: int,
        stop: int,
        x: np.ndarray,
        y: np.ndarray,
        t: np.ndarray,
        p: np.ndarray,
    ) -> None:
        """Read events ``start:stop`` into the given columns, checking them."""
        for k, dst, limit in (("x", x, self.width), ("y", y, self.height)):
            v = self._column(k, start, stop, dst)
            bad = (v < 0) | (v >= limit) if v.dtype.kind == "i" else v >= limit
            if v.size and bad.any():
                i = int(np.argmax(bad))
                raise ValueError(
                    f"{self.path}: events/{k}[{start + i}] = {v[i]} is outside the "
                    f"{self.width} x {self.height} sensor"
                )
            if v is not dst:
                dst[:] = v
        v = self._column("t", start, stop, t)
        if v is not t:
            t[:] = v
        if self.t_offset:
            t += self.t_offset
        if t.size:
            first = 0 if self._last_t is not None and t[0] < self._last_t else -1
            if first < 0 and t.size > 1 and (t[1:] < t[:-1]).any():
                first = int(np.argmax(t[1:] < t[:-1])) + 1
            if first >= 0:
                prev = int(t[first - 1]) if first else self._last_t
                raise ValueError(
                    f"{self.path}: events/t decreases at index {start + first} "
                    f"({prev} -> {int(t[first])} us); dmt22 needs time-ordered events"
                )
            self._last_t = int(t[-1])
        np.greater(self.columns["p"][start:stop], 0, out=p)

    def block_end(self, start: int, end_t: int | None) -> int:
        """Return where the next read from `start` stops (an event index).

        ``BLOCK`` events on, or sooner when ``ms_to_idx`` shows that the events before `end_t`
        (us) end sooner.
        """
        stop = min(self.n, start + BLOCK)
        if end_t is not None and self.ms_to_idx is not None:
            k = -(-(end_t - self.t_offset) // 1000)  # the first whole ms at or after end_t
            if 0 <= k < len(self.ms_to_idx):
                stop = min(stop, max(start + 1, int(self.ms_to_idx[k])))
        return stop


def read(
    path: Path,
    *,
    width: int | None = None,
    height: int | None = None,
    file: BinaryIO | None = None,
) -> Events:
    """Read a whole HDF5 event file, block by block, straight into its output columns."""
    with Source(path, width, height, file) as src:
        n = src.n
        x, y, t = np.empty(n, np.uint16), np.empty(n, np.uint16), np.empty(n, np.int64)
        p = np.empty(n, np.bool_)
        for a in range(0, n, BLOCK):
            b = min(a + BLOCK, n)
            src.read_into(a, b, x[a:b], y[a:b], t[a:b], p[a:b])
        return Events._trusted(x, y, t, p, src.width, src.height)


def iter_chunks(
    path: Path,
    step_us: int | None,
    max_events: int,
    *,
    width: int | None = None,
    height: int | None = None,
    file: BinaryIO | None = None,
) -> Iterator[Events]:
    """Yield chunks as :func:`dmt22.io.iter_chunks` cuts them.

    Reads at most about ``BLOCK`` events (or one chunk) beyond what is handed out.
    """
    with Source(path, width, height, file) as src:
        pending: list[Events] = []
        pos = 0
        end_t: int | None = None

        def joined() -> Events:
            if len(pending) == 1:
                return pending[0]
            x, y, t, p = (np.concatenate([getattr(e, k) for e in pending]) for k in "xytp")
            return Events._trusted(x, y, t, p, src.width, src.height)

        while True:
            buf = joined() if pending else None
            if buf is not None and len(buf) and end_t is None and step_us is not None:
                end_t = int(buf.t[0]) + step_us
            # a chunk can be cut when it is full, or when the buffer reaches past end_t
            if buf is not None and len(buf):
                cut = None
                if end_t is not None and int(buf.t[-1]) >= end_t:
                    cut = int(np.searchsorted(buf.t, end_t, side="left"))
                if len(buf) >= max_events:
                    cut = max_events if cut is None else min(cut, max_events)
                if cut is None and pos >= src.n:
                    cut = len(buf)
                if cut is not None:
                    yield buf[:cut]
                    if cut < max_events and end_t is not None and step_us is not None:
                        end_t += step_us
                    rest = buf[cut:]
                    pending = [rest] if len(rest) else []
                    continue
            if pos >= src.n:
                return
            stop = src.block_end(pos, end_t)
            block = src.read_range(pos, stop)
            pos = stop
            if buf is not None:
                pending = [buf]
            pending.append(block)
