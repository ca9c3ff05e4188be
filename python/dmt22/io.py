"""Reading and writing event files; the format is found from the content, not the extension.

Formats: jAER AEDAT 2.0 and AEDAT 4 (read and write), AEDAT 3.1 and Prophesee RAW EVT 2.0 / 2.1
/ 3.0 (read), decoded and encoded in Rust and streamed; HDF5 ``events/x, y, t, p`` (read with
h5py, in chunks);
dmt22's own ``.npz``
(columns x, y, t, p, width, height and any extra per-event column), the EDAT24 ``.npy`` layout
(an int (4, N) array whose rows are x, y, t, p, DAVIS240C), and CSV of events (``t,x,y,p`` with a
header, a UTF-8 byte-order mark allowed). Every writer is atomic
(a temporary name beside the target, then a rename).

>>> events = dmt22.io.read("recording.aedat")                    # doctest: +SKIP
>>> for chunk in dmt22.io.iter_chunks("big.aedat", chunk_us=30_000):  # doctest: +SKIP
...     ...
"""

from __future__ import annotations

import contextlib
import io as _io
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dmt22 import _core, io_h5
from dmt22._atomic import atomic_output
from dmt22._npz import read_npz
from dmt22._paths import require_regular
from dmt22.errors import BadFileError, Dmt22Error, prefixed
from dmt22.events import DAVIS240C, Events

#: Formats, as ``format`` names: what each is and whether dmt22 writes it.
FORMATS = {
    "aedat2": "jAER AEDAT 2.0 (.aedat)",
    "aedat3": "AEDAT 3.1 (.aedat), read only",
    "aedat4": "AEDAT 4 of the DV software (.aedat4)",
    "evt": "Prophesee RAW EVT 2.0 / 2.1 / 3.0 (.raw), read only",
    "hdf5": "HDF5 events/x, y, t, p of DSEC, tonic, E-RAFT (.h5, .hdf5), read only, needs h5py",
    "npz": "dmt22 npz (.npz)",
    "npy": "EDAT24 npy, int (4, N) rows x, y, t, p (.npy)",
    "csv": "CSV of events with a t,x,y,p header (.csv)",
}
#: Formats the Rust core decodes (streamed in bounded memory).
_BINARY = ("aedat2", "aedat3", "aedat4", "evt")
#: Formats read but never written.
_READ_ONLY = ("aedat3", "evt", "hdf5")
_EXTENSIONS = {
    ".aedat": "aedat2",
    ".dat": "aedat2",
    ".aedat4": "aedat4",
    ".raw": "evt",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".npz": "npz",
    ".npy": "npy",
    ".csv": "csv",
}
#: The chips the core knows: name -> sensor size (width, height) in pixels.
CHIPS: dict[str, tuple[int, int]] = {name: (w, h) for name, (w, h) in _core.CHIPS.items()}
#: Sensor sizes that name a chip for AEDAT 2.0 output.
_CHIPS = {wh: name for name, wh in CHIPS.items()}
_BOM = b"\xef\xbb\xbf"

PathLike = str | os.PathLike[str]


class TruncatedFileWarning(UserWarning):
    """A file ends inside a record: the complete records were read, the rest ignored."""


def detect_format(path: PathLike) -> str:
    """Return the format name of a file from its content (see :data:`FORMATS`).

    The first bytes decide (magic numbers, the HDF5 signature, Prophesee's ``%`` header, a CSV
    header line); the extension only makes the error clearer when nothing matches.
    """
    p = require_regular(path)
    with open(p, "rb") as f:
        head = f.read(64)
    if io_h5.has_signature(p):
        return "hdf5"
    if head.startswith(b"%"):
        if b"Data file containing" in head:
            raise BadFileError(
                f"{p}: Prophesee DAT is not a format dmt22 reads (RAW EVT is)", path=str(p)
            )
        return "evt"
    if head.startswith(b"PK\x03\x04"):
        return "npz"
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"#!AER-DAT2.0"):
        return "aedat2"
    if head.startswith(b"#!AER-DAT3.1"):
        return "aedat3"
    if head.startswith(b"#!AER-DAT4.0"):
        return "aedat4"
    if head.startswith(b"#!AER-DAT"):
        version = head[9:12].decode("ascii", "replace")
        raise BadFileError(
            f"{p}: AEDAT {version} is not a version dmt22 reads (2.0, 3.1, 4.0)", path=str(p)
        )
    first = head.removeprefix(_BOM).split(b"\n", 1)[0].decode("ascii", "replace").strip().lower()
    if {"t", "x", "y", "p"} <= {c.strip() for c in first.split(",")}:
        return "csv"
    hint = _EXTENSIONS.get(p.suffix.lower())
    why = {
        "evt": "a .raw file without the '%' text header of Prophesee RAW",
        "hdf5": "no HDF5 signature",
    }.get(hint or "", f"its extension suggests {hint}" if hint else "")
    raise BadFileError(
        f"{p}: not a format dmt22 reads (it starts with {head[:16]!r}"
        f"{'; ' + why if why else ''}); readable: {', '.join(FORMATS.values())}",
        path=str(p),
        offset=0,
    )


def _warn_truncated(path: Path, info: dict[str, Any], stacklevel: int = 3) -> None:
    n = info["truncated_bytes"]
    if n:
        warnings.warn(
            f"{path}: the file ends inside a record or packet; read the complete ones and "
            f"ignored the last {n} bytes (from byte {path.stat().st_size - n})",
            TruncatedFileWarning,
            stacklevel=stacklevel,
        )


def _sensor_arg(fmt: str, width: int | None, height: int | None) -> tuple[int, int] | None:
    """Return the sensor size to read an EVT file with, when the caller gives one."""
    if fmt != "evt" or (width is None and height is None):
        return None
    if width is None or height is None:
        raise ValueError(f"give both width and height (got width={width}, height={height})")
    return (width, height)


def _no_stream(path: Path, fmt: str, stream: int | str | None) -> None:
    if stream is not None and fmt != "aedat4":
        raise ValueError(f"{path}: stream= picks a stream of an AEDAT 4 file; this is {fmt}")


def _sized(events: Events, width: int | None, height: int | None) -> Events:
    if width is None and height is None:
        return events
    return Events(*events.columns(), width or events.width, height or events.height)


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        names = [c.strip().lower() for c in f.readline().split(",")]
        try:
            table = np.loadtxt(f, delimiter=",", dtype=np.int64, ndmin=2)
        except ValueError as e:
            raise ValueError(f"{path}: {e} (after the header line)") from None
    if table.size == 0:
        table = np.zeros((0, len(names)), np.int64)
    if table.shape[1] != len(names):
        raise ValueError(f"{path}: rows have {table.shape[1]} fields, the header {len(names)}")
    return {name: table[:, i] for i, name in enumerate(names)}


def read(
    path: PathLike,
    *,
    width: int | None = None,
    height: int | None = None,
    chip: str | None = None,
    stream: int | str | None = None,
) -> Events:
    """Read an event file into memory.

    Parameters
    ----------
    path : path-like
        An AEDAT 2.0 / 3.1 / 4, Prophesee RAW EVT, HDF5, dmt22 ``.npz``, EDAT24 ``.npy`` or CSV
        file (found from the content).
    width, height : int, optional
        Sensor size in pixels; by default the file's own (AEDAT chip line, EVT header, HDF5
        attributes, ``.npz``) or DAVIS240C. EVT and HDF5 files without a size need them.
    chip : str, optional
        AEDAT 2.0 only: the chip (``DAVIS240C``, ``DAVIS346``, ``DVS128``) when the header's
        ``#AEChip`` line is missing or unknown.
    stream : int or str, optional
        AEDAT 4 only: the stream to read, by id or by ``originalOutputName`` (default: the
        first event stream, ``EVTS``).

    Notes
    -----
    Raises :class:`dmt22.errors.BadFileError` (a ValueError) naming the file and byte offset
    for bad content or a file that is not a regular file, ``LimitError`` past a size limit
    (a sensor past 8192 pixels, npz members past 1 GiB), OSError subclasses for missing or
    unreadable files; warns TruncatedFileWarning for a truncated last record.
    """
    p = Path(path)
    fmt = detect_format(p)
    _no_stream(p, fmt, stream)
    if fmt == "hdf5":
        return io_h5.read(p, width=width, height=height)
    if fmt in _BINARY:
        sensor = _sensor_arg(fmt, width, height)
        out, info = _core.read_events(p, format=fmt, chip=chip, sensor=sensor, stream=stream)
        _warn_truncated(p, info)
        return _sized(Events._from_core(out), width, height)
    try:
        if fmt == "npz":
            return Events.from_mapping(read_npz(p), width, height)
        if fmt == "csv":
            return Events.from_mapping(_read_csv(p), width, height)
        arr = np.load(p, allow_pickle=False, mmap_mode="r")
        if arr.ndim != 2 or arr.shape[0] != 4 or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"expected the EDAT24 layout, an integer array of shape (4, N) with rows "
                f"x, y, t, p; got {arr.dtype} {arr.shape}"
            )
        return Events(arr[0], arr[1], arr[2], arr[3], width or DAVIS240C[0], height or DAVIS240C[1])
    except ValueError as e:
        if str(e).startswith(str(p)) and isinstance(e, Dmt22Error):
            raise
        if isinstance(e, Dmt22Error) and not isinstance(e, BadFileError):
            raise prefixed(e, str(p)) from None
        if str(e).startswith(str(p)):
            raise BadFileError(str(e), path=str(p)) from None
        raise BadFileError(f"{p}: {e}", path=str(p)) from None


def iter_chunks(
    path: PathLike,
    chunk_us: int | None = None,
    chunk_events: int | None = None,
    *,
    chip: str | None = None,
    width: int | None = None,
    height: int | None = None,
    stream: int | str | None = None,
) -> Iterator[Events]:
    """Read a file chunk by chunk, in bounded memory for AEDAT, EVT and HDF5.

    Parameters
    ----------
    chunk_us : int, optional
        Cut at ``t0 + k * chunk_us`` (us), ``t0`` the first timestamp; a slice with no
        events gives an empty chunk, so chunks stay evenly spaced in time.
    chunk_events : int, optional
        At most this many events per chunk (default 1,000,000 when `chunk_us` is not given).
        With both, a chunk ends at whichever comes first.
    chip, stream
        As for :func:`read`.
    width, height : int, optional
        EVT and HDF5: the sensor size when the file gives none.

    Notes
    -----
    The chunks joined are exactly ``read(path)``.
    """
    if chunk_us is not None and chunk_us <= 0:
        raise ValueError(f"chunk_us must be > 0 us, got {chunk_us}")
    if chunk_events is not None and chunk_events <= 0:
        raise ValueError(f"chunk_events must be > 0, got {chunk_events}")
    max_events = chunk_events or (1_000_000 if chunk_us is None else 1 << 62)
    p = Path(path)
    fmt = detect_format(p)
    _no_stream(p, fmt, stream)
    if fmt == "hdf5":
        yield from io_h5.iter_chunks(p, chunk_us, max_events, width=width, height=height)
        return
    if fmt in _BINARY:
        sensor = _sensor_arg(fmt, width, height)
        yield from _binary_chunks(p, fmt, chunk_us, max_events, chip, stream=stream, sensor=sensor)
        return
    events = read(p, chip=chip, width=width, height=height)
    yield from _slice_chunks(events, chunk_us, max_events)


def _binary_chunks(
    path: Path,
    fmt: str,
    chunk_us: int | None,
    max_events: int,
    chip: str | None,
    stream: int | str | None = None,
    sensor: tuple[int, int] | None = None,
) -> Iterator[Events]:
    reader = _core.EventReader(path, format=fmt, chip=chip, sensor=sensor, stream=stream)
    info = reader.info()
    # AEDAT 2.0 knows a truncated tail at once; AEDAT 3.1 and 4 when they reach it.
    warned = info["truncated_bytes"] > 0
    _warn_truncated(path, info)
    t0 = reader.peek_t()
    end = None if chunk_us is None or t0 is None else t0 + chunk_us
    while True:
        columns = None if t0 is None else reader.next_chunk(max_events, end)
        if columns is None:
            if not warned:
                _warn_truncated(path, reader.info())
            return
        n = len(columns["t"])
        yield Events._from_core(columns)
        if end is not None and n < max_events:
            end += chunk_us  # type: ignore[operator]


def _slice_chunks(events: Events, chunk_us: int | None, max_events: int) -> Iterator[Events]:
    if len(events) == 0:
        return
    if chunk_us is None:
        for a in range(0, len(events), max_events):
            yield events[a : a + max_events]
        return
    start = 0
    end_t = int(events.t[0]) + chunk_us
    while start < len(events):
        stop = int(np.searchsorted(events.t, end_t, side="left"))
        stop = min(stop, start + max_events)
        yield events[start:stop]
        if stop - start < max_events:
            end_t += chunk_us
        start = stop


def _format_for(path: Path, format: str | None) -> str:
    fmt = format or _EXTENSIONS.get(path.suffix.lower())
    if fmt in _READ_ONLY:
        raise ValueError(f"{path}: {FORMATS[fmt]}; write aedat2, aedat4, npz, npy or csv")
    if fmt not in FORMATS:
        raise ValueError(
            f"{path}: cannot tell the format to write from {path.suffix!r}; give format= one "
            f"of {', '.join(FORMATS)} (extensions {', '.join(_EXTENSIONS)})"
        )
    return fmt


def _chip_for(events: Events, chip: str | None) -> str:
    if chip is not None:
        return chip
    try:
        return _CHIPS[events.sensor]
    except KeyError:
        raise ValueError(
            f"no jAER chip has a {events.width} x {events.height} sensor; give chip= "
            f"({', '.join(CHIPS)}) to write AEDAT 2.0"
        ) from None


def sensor_of(
    path: PathLike, *, chip: str | None = None, stream: int | str | None = None
) -> tuple[int, int, str | None]:
    """Return a file's sensor ``(width, height, chip)`` without reading its events.

    The chip is the name the file gives (jAER's ``#AEChip`` class, AEDAT 3.1's ``#Source``,
    AEDAT 4's ``source``); None for formats that name none (npz, npy, CSV, which are read).
    """
    p = Path(path)
    fmt = detect_format(p)
    _no_stream(p, fmt, stream)
    if fmt in _BINARY:
        details = _core.EventReader(p, format=fmt, chip=chip, stream=stream).info()
        return details["width"], details["height"], details["chip"]
    events = read(p)
    return events.width, events.height, None


def _source_for(events: Events, chip: str | None) -> str:
    return chip or _CHIPS.get(events.sensor, f"dmt22 {events.width}x{events.height}")


def write(
    path: PathLike,
    events: Events,
    format: str | None = None,
    *,
    chip: str | None = None,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write events atomically; the format comes from the extension unless `format` is given.

    ``aedat2``: jAER's header lines and big-endian records for `chip` (default: the chip of the
    sensor size, DAVIS240C for 240 x 180); timestamps are stored modulo 2**32 us as jAER does.
    ``aedat4``: the DV software's layout (LZ4 event packets, the IOHeader and data table), one
    event stream whose ``source`` is `chip` (default: the chip of the sensor size).
    ``npz``: x, y, t, p, width, height and any `extra` per-event columns. ``npy``: the EDAT24
    (4, N) int32 layout (t must fit int32). ``csv``: a ``t,x,y,p`` header and one row per event.
    """
    p = Path(path)
    fmt = _format_for(p, format)
    if fmt == "aedat2":
        _core.write_aedat2(p, events, chip=_chip_for(events, chip))
    elif fmt == "aedat4":
        _core.write_aedat4(p, events, source=_source_for(events, chip))
    elif fmt == "npz":
        columns = {**events.to_dict(), **(extra or {})}
        with atomic_output(p) as f:
            np.savez(f, **columns)
    elif fmt == "npy":
        if len(events) and (int(events.t[-1]) > np.iinfo(np.int32).max or int(events.t[0]) < 0):
            raise ValueError(f"{p}: timestamps do not fit the int32 rows of the (4, N) layout")
        table = np.stack(
            [
                events.x.astype(np.int32),
                events.y.astype(np.int32),
                events.t.astype(np.int32),
                events.p.astype(np.int32),
            ]
        )
        with atomic_output(p) as f:
            np.save(f, table)
    else:
        with atomic_output(p) as f:
            _write_csv_rows(f, events, header=True)


def _write_csv_rows(f: Any, events: Events, *, header: bool) -> None:
    text = _io.TextIOWrapper(f, encoding="ascii", newline="\n", write_through=True)
    if header:
        text.write("t,x,y,p\n")
    table = np.column_stack([events.t, events.x, events.y, events.p.astype(np.int64)])
    np.savetxt(text, table, fmt="%d", delimiter=",")
    text.detach()


class EventWriter:
    """Write a stream chunk by chunk; the file appears under its name only on :meth:`close`.

    AEDAT 2.0, AEDAT 4 and CSV are streamed to disk; ``npz`` and ``npy`` gather the chunks in memory
    and write them on close. Use as a context manager: an exception discards the output.
    """

    def __init__(
        self,
        path: PathLike,
        format: str | None = None,
        *,
        chip: str | None = None,
        width: int = 240,
        height: int = 180,
    ) -> None:
        self.path = Path(path)
        self.format = _format_for(self.path, format)
        self._sensor = (width, height)
        self._chip = chip
        self._aedat: _core.EventWriter | None = None
        self._csv: contextlib.ExitStack | None = None
        self._csv_file: Any = None
        self._chunks: list[Events] = []
        self.events_written = 0
        if self.format == "aedat2":
            probe = Events.empty(width, height)
            self._aedat = _core.EventWriter(self.path, format="aedat2", chip=_chip_for(probe, chip))
        elif self.format == "aedat4":
            source = _source_for(Events.empty(width, height), chip)
            self._aedat = _core.EventWriter(
                self.path, format="aedat4", width=width, height=height, source=source
            )
        elif self.format == "csv":
            self._csv = contextlib.ExitStack()
            self._csv_file = self._csv.enter_context(atomic_output(self.path))
            self._csv_file.write(b"t,x,y,p\n")

    def write(self, events: Events) -> None:
        """Append a chunk (in time order, after the previous one)."""
        if events.sensor != self._sensor:
            raise ValueError(
                f"{self.path}: chunk is {events.width} x {events.height}, "
                f"the writer {self._sensor[0]} x {self._sensor[1]}"
            )
        if self._aedat is not None:
            self._aedat.append(events)
        elif self._csv_file is not None:
            _write_csv_rows(self._csv_file, events, header=False)
        else:
            self._chunks.append(events)
        self.events_written += len(events)

    def close(self) -> None:
        """Finish the file and move it into place."""
        if self._aedat is not None:
            self._aedat.finish()
        elif self._csv is not None:
            self._csv.close()
        else:
            w, h = self._sensor
            parts = self._chunks or [Events.empty(w, h)]
            x, y, t, p = (np.concatenate([getattr(c, k) for c in parts]) for k in "xytp")
            joined = Events(x, y, t, p, w, h)
            write(self.path, joined, self.format)

    def abort(self) -> None:
        """Discard the output: nothing appears under the file's name."""
        if self._aedat is not None:
            self._aedat.abort()
        elif self._csv is not None:
            with contextlib.suppress(_Abort):
                self._csv.__exit__(_Abort, _Abort(), None)
        self._chunks = []

    def __enter__(self) -> EventWriter:
        return self

    def __exit__(self, kind: object, value: object, tb: object) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


class _Abort(Exception):
    """Raised into the CSV writer's context to make it discard the temporary file."""


def info(
    path: PathLike,
    *,
    chip: str | None = None,
    width: int | None = None,
    height: int | None = None,
    stream: int | str | None = None,
) -> dict[str, Any]:
    """Describe an event file: format, sensor, events, duration (us) and rate (events/s).

    AEDAT, EVT and HDF5 files are scanned in bounded memory; AEDAT and EVT files also report
    the chip, header lines (AEDAT 4: its XML description), records, words or packets skipped
    (APS, IMU, external input, triggers; AEDAT 4 frame, IMU and trigger packets), timestamp
    wraps and truncated bytes. `chip` and `stream` are as for :func:`read`; `width` and
    `height` are for EVT and HDF5 files that give no size.
    """
    p = Path(path)
    fmt = detect_format(p)
    _no_stream(p, fmt, stream)
    out: dict[str, Any] = {"path": str(p), "format": fmt, "bytes": p.stat().st_size}
    first = last = None
    n = 0
    if fmt in _BINARY:
        sensor = _sensor_arg(fmt, width, height)
        reader = _core.EventReader(p, format=fmt, chip=chip, sensor=sensor, stream=stream)
        while (columns := reader.next_chunk(1 << 20)) is not None:
            t = columns["t"]
            if len(t):
                first = int(t[0]) if first is None else first
                last = int(t[-1])
                n += len(t)
        details = reader.info()
        out.update(
            sensor=(details["width"], details["height"]),
            chip=details["chip"],
            header=details["header"],
            skipped=details["skipped"],
            wraps=details["wraps"],
            truncated_bytes=details["truncated_bytes"],
        )
    elif fmt == "hdf5":
        for chunk in io_h5.iter_chunks(p, None, 1 << 20, width=width, height=height):
            out["sensor"] = chunk.sensor
            if len(chunk):
                first = int(chunk.t[0]) if first is None else first
                last = int(chunk.t[-1])
                n += len(chunk)
        if "sensor" not in out:
            with io_h5.Source(p, width, height) as src:
                out["sensor"] = (src.width, src.height)
    else:
        events = read(p)
        out["sensor"] = events.sensor
        n = len(events)
        if n:
            first, last = int(events.t[0]), int(events.t[-1])
    duration = (last - first) if first is not None and last is not None else 0
    out.update(
        events=n,
        first_us=first,
        last_us=last,
        duration_us=duration,
        rate_ev_s=n / (duration / 1e6) if duration > 0 else 0.0,
    )
    return out
