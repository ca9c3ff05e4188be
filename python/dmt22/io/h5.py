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

Only what the file itself holds is read: an external link, a dataset with external storage or
a virtual dataset (all of which pull bytes from other files) is refused, as are times that
would wrap (``|t|`` or ``|t_offset|`` at or past 2^62 us) and a sensor size that is not
1..8192 pixels a side. ``ms_to_idx`` is only a hint: a wrong one cannot make reading slow or
wrong (every read is at least ``MIN_READ`` events, and the events are checked).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from dmt22 import _core
from dmt22.errors import BadFileError, Dmt22Error, LimitError
from dmt22.events import Events
from dmt22.io import h5_v2e

#: The HDF5 signature, at byte 0 or at 512, 1024, 2048... when the file has a user block.
SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: Events read from each dataset at a time.
BLOCK = 1 << 20
#: Fewest events one read takes, whatever ``ms_to_idx`` says (a lying index stays cheap).
MIN_READ = 1 << 12
#: Largest magnitude of a time or ``t_offset`` (us): their sum always fits int64.
MAX_ABS_T = 1 << 62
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
            raise BadFileError(
                path=str(path),
                message=f"{path}: dataset {ds.name} is compressed with HDF5 filter {code} "
                f"({shown or 'unnamed'}), which this h5py cannot decode: {hint}",
            )


def _side(value: Any, path: Path, name: str) -> int:
    """Return a sensor side from an attribute: 1..``MAX_SENSOR_SIDE`` (LimitError past it)."""
    v = np.asarray(value)
    if v.ndim != 0 or v.dtype.kind not in "iu":
        raise BadFileError(
            f"{path}: the {name} attribute must be one integer, got {v.dtype} {v.shape}",
            path=str(path),
        )
    side = int(v)
    if side < 1:
        raise BadFileError(f"{path}: sensor {name} {side} is not >= 1 pixel", path=str(path))
    if side > _core.MAX_SENSOR_SIDE:
        raise LimitError(
            f"{path}: sensor {name} {side} is over the limit of {_core.MAX_SENSOR_SIDE} pixels",
            what=f"{path}: sensor {name}",
            size=side,
            limit=int(_core.MAX_SENSOR_SIDE),
        )
    return side


def _size_attr(attrs: Any, path: Path) -> tuple[int, int] | None:
    if "width" in attrs and "height" in attrs:
        return _side(attrs["width"], path, "width"), _side(attrs["height"], path, "height")
    if "sensor_size" in attrs:
        size = np.asarray(attrs["sensor_size"]).ravel()
        if size.size >= 2:
            return _side(size[0], path, "width"), _side(size[1], path, "height")
    return None


def _member(h5py: Any, parent: Any, name: str, path: Path) -> Any:
    """``parent[name]`` when it is stored in this file (None when absent).

    An external link (to another file), external storage (raw bytes in another file) and a
    virtual dataset (mapped from other files) are refused before anything is read through them.
    """
    link = parent.get(name, getlink=True)
    if link is None:
        return None
    where = f"{parent.name.rstrip('/')}/{name}"
    if isinstance(link, h5py.ExternalLink):
        raise BadFileError(
            f"{path}: {where} is a link to another file ({link.filename}); dmt22 reads only "
            "what the file holds",
            path=str(path),
        )
    if isinstance(link, h5py.SoftLink):
        raise BadFileError(
            f"{path}: {where} is a soft link ({link.path}); store the data itself", path=str(path)
        )
    obj = parent[name]
    if isinstance(obj, h5py.Dataset):
        plist = obj.id.get_create_plist()
        if obj.is_virtual or plist.get_external_count() > 0:
            kind = "a virtual dataset" if obj.is_virtual else "a dataset with external storage"
            raise BadFileError(
                f"{path}: {where} is {kind} (its bytes live in other files); dmt22 reads only "
                "what the file holds",
                path=str(path),
            )
    return obj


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
        except (OSError, RuntimeError, KeyError, ValueError, OverflowError) as e:
            raise BadFileError(f"{path}: not a readable HDF5 file ({e})", path=str(path)) from None
        try:
            self._open(h5py, width, height)
        except Dmt22Error:
            self.file.close()
            raise
        except (OSError, RuntimeError, KeyError, ValueError, OverflowError) as e:
            # HDF5's own errors on a damaged file (a bad object header, a broken B-tree)
            self.file.close()
            raise BadFileError(f"{path}: a damaged HDF5 file ({e})", path=str(path)) from None
        except BaseException:
            self.file.close()
            raise

    def _open(self, h5py: Any, width: int | None, height: int | None) -> None:
        f, path = self.file, self.path

        def bad(msg: str) -> BadFileError:
            return BadFileError(f"{path}: {msg}", path=str(path))

        group = _member(h5py, f, "events", path)
        if h5_v2e.is_v2e(h5py, group):  # v2e: one N x 4 dataset of rows t, x, y, p
            _check_filters(h5py, path, group)
            self._opened(h5py, h5_v2e.columns(group), group, width, height)
            return
        if not isinstance(group, h5py.Group):
            cd = _member(h5py, f, "CD", path)
            if isinstance(cd, h5py.Group) and isinstance(
                _member(h5py, cd, "events", path), h5py.Dataset
            ):
                _check_filters(h5py, path, cd["events"])
                raise bad(
                    "Prophesee's own HDF5 layout (CD/events) is not read; "
                    "dmt22 reads the DSEC / tonic layout (events/x, y, t, p)"
                )
            raise bad(
                "no group 'events' with datasets x, y, t, p (the DSEC / tonic "
                f"layout); the file holds {sorted(str(k) for k in f)[:20]}"
            )
        self.columns: dict[str, Any] = {}
        for k in "xytp":
            ds = _member(h5py, group, k, path)
            if not isinstance(ds, h5py.Dataset):
                raise bad(f"events/{k} is missing (need events/x, y, t, p)")
            if ds.ndim != 1 or not (np.issubdtype(ds.dtype, np.integer) or ds.dtype == np.bool_):
                raise bad(
                    f"{ds.name} must be one-dimensional integers, got {ds.dtype} "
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

        def bad(msg: str) -> BadFileError:
            return BadFileError(f"{path}: {msg}", path=str(path))

        self.columns = columns
        lengths = {k: len(ds) for k, ds in self.columns.items()}
        if len(set(lengths.values())) != 1:
            raise bad(f"events/x, y, t, p differ in length {lengths}")
        self.n = lengths["t"]
        # outputs are sized by the datasets' lengths: refuse lengths the file does not back
        # (unwritten chunks read as fill values, so a tiny file could claim any length)
        for ds in self.columns.values():
            stored = ds.id.get_storage_size()
            if self.n and self.n * ds.dtype.itemsize > MAX_RATIO * max(stored, 1):
                raise bad(f"{ds.name} claims {self.n} events but stores only {stored} bytes")
        self.t_offset = 0
        offset = _member(h5py, f, "t_offset", path)
        if offset is not None:
            if (
                not isinstance(offset, h5py.Dataset)
                or offset.size != 1
                or offset.dtype.kind not in "iu"
            ):
                raise bad("t_offset must be a dataset of one integer (us)")
            self.t_offset = int(np.asarray(offset[()]).ravel()[0])
            if not -MAX_ABS_T < self.t_offset < MAX_ABS_T:
                raise bad(f"t_offset {self.t_offset} us is past +-2^62 us (times would wrap)")
        self.ms_to_idx: Any = None
        index = _member(h5py, f, "ms_to_idx", path)
        if isinstance(index, h5py.Dataset) and index.ndim == 1 and index.dtype.kind in "iu":
            _check_filters(h5py, path, index)
            self.ms_to_idx = index
        size = _size_attr(group.attrs, path) or _size_attr(f.attrs, path)
        if width is not None and height is not None:
            size = (_side(width, path, "width"), _side(height, path, "height"))
        if size is None:
            raise bad(
                "the file has no sensor size (width/height or sensor_size "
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

    def _column(self, k: str, start: int, stop: int, dst: np.ndarray | None) -> np.ndarray:
        """Read ``events/k[start:stop]``: straight into `dst` when the types match."""
        ds = self.columns[k]
        try:
            if dst is not None and ds.dtype == dst.dtype and stop > start:
                ds.read_direct(dst, np.s_[start:stop])
                return dst
            return np.asarray(ds[start:stop])
        except (OSError, RuntimeError, OverflowError) as e:  # a damaged chunk
            raise BadFileError(
                f"{self.path}: {ds.name}[{start}:{stop}] cannot be read ({e})", path=str(self.path)
            ) from None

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
                raise BadFileError(
                    f"{self.path}: events/{k}[{start + i}] = {v[i]} is outside the "
                    f"{self.width} x {self.height} sensor"
                )
            if v is not dst:
                dst[:] = v
        v = self._column("t", start, stop, t)
        if v.size and (int(v.max()) >= MAX_ABS_T or int(v.min()) <= -MAX_ABS_T):
            i = int(np.argmax(v >= MAX_ABS_T)) if int(v.max()) >= MAX_ABS_T else int(np.argmin(v))
            raise BadFileError(
                f"{self.path}: events/t[{start + i}] = {v[i]} us is past +-2^62 us "
                "(times would wrap)",
                path=str(self.path),
            )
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
                raise BadFileError(
                    f"{self.path}: events/t decreases at index {start + first} "
                    f"({prev} -> {int(t[first])} us); dmt22 needs time-ordered events"
                )
            self._last_t = int(t[-1])
        np.greater(self._column("p", start, stop, None), 0, out=p)

    def block_end(self, start: int, end_t: int | None) -> int:
        """Return where the next read from `start` stops (an event index).

        ``BLOCK`` events on, or sooner when ``ms_to_idx`` shows that the events before `end_t`
        (us) end sooner.
        """
        stop = min(self.n, start + BLOCK)
        if end_t is not None and self.ms_to_idx is not None:
            k = -(-(end_t - self.t_offset) // 1000)  # the first whole ms at or after end_t
            if 0 <= k < len(self.ms_to_idx):
                try:
                    hint = int(self.ms_to_idx[k])
                except (OSError, RuntimeError) as e:
                    raise BadFileError(
                        f"{self.path}: ms_to_idx[{k}] cannot be read ({e})", path=str(self.path)
                    ) from None
                stop = min(stop, max(start + MIN_READ, hint))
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
        # blocks read and not handed out yet: all but the last end before end_t, so a cut is
        # always in the last one; they are joined once, when a chunk is cut (never per read)
        pending: list[Events] = []
        count = 0
        pos = 0
        end_t: int | None = None

        def joined() -> Events:
            if len(pending) == 1:
                return pending[0]
            x, y, t, p = (np.concatenate([getattr(e, k) for e in pending]) for k in "xytp")
            return Events._trusted(x, y, t, p, src.width, src.height)

        while True:
            if count:
                if end_t is None and step_us is not None:
                    end_t = int(pending[0].t[0]) + step_us
                last = pending[-1]
                # a chunk can be cut when it is full, or when the buffer reaches past end_t
                cut = None
                if end_t is not None and len(last) and int(last.t[-1]) >= end_t:
                    cut = count - len(last) + int(np.searchsorted(last.t, end_t, side="left"))
                    if cut == 0 and step_us is not None:  # a pause: empty chunks, bounded
                        _core.check_pause(end_t, int(pending[0].t[0]), step_us)
                if count >= max_events:
                    cut = max_events if cut is None else min(cut, max_events)
                if cut is None and pos >= src.n:
                    cut = count
                if cut is not None:
                    buf = joined()
                    yield buf[:cut]
                    if cut < max_events and end_t is not None and step_us is not None:
                        end_t += step_us
                    rest = buf[cut:]
                    pending, count = ([rest], len(rest)) if len(rest) else ([], 0)
                    continue
            if pos >= src.n:
                return
            stop = src.block_end(pos, end_t)
            block = src.read_range(pos, stop)
            pos = stop
            if len(block):
                pending.append(block)
                count += len(block)
