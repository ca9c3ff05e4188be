"""Codecs: how each format's content becomes events and back.

The binary formats are decoded and encoded by the Rust core; dmt22's ``.npz``, the EDAT24
``.npy`` layout and CSV here. Every writer first checks what it writes as its reader will
(:func:`check_writable`): the columns of an :class:`Events` can have been changed in place.
"""

from __future__ import annotations

import io as _io
import itertools
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from dmt22 import _core
from dmt22._atomic import atomic_output, atomic_path, is_stream
from dmt22._paths import npy_header
from dmt22.errors import BadEventsError, BadFileError, Dmt22Error, prefixed
from dmt22.events import DAVIS240C, Events
from dmt22.io import csv_header
from dmt22.io.npz import read_npz
from dmt22.io.registry import chip_for, source_for

#: Longest line of a CSV file read (characters, not counting its newline): dmt22's rows are
#: under 60, a header naming a few dozen columns under 1 KiB.
MAX_CSV_LINE = 64 << 10


class TruncatedFileWarning(UserWarning):
    """A file ends inside a record: the complete records were read, the rest ignored."""


def warn_truncated(path: Path, info: dict[str, Any], stacklevel: int = 3) -> None:
    """Warn TruncatedFileWarning when a reader's `info` counts bytes after the last record."""
    n = info["truncated_bytes"]
    if n:
        warnings.warn(
            f"{path}: the file ends inside a record or packet; read the complete ones and "
            f"ignored the last {n} bytes (from byte {path.stat().st_size - n})",
            TruncatedFileWarning,
            stacklevel=stacklevel,
        )


def no_stream(path: Path, fmt: str, stream: int | str | None) -> None:
    """Refuse ``stream=`` for a format other than AEDAT 4."""
    if stream is not None and fmt != "aedat4":
        raise Dmt22Error(f"{path}: stream= picks a stream of an AEDAT 4 file; this is {fmt}")


def _line(path: Path, f: _io.TextIOWrapper, number: int) -> str:
    """Read line `number` (from 1) of the CSV `f`, at most MAX_CSV_LINE characters of it.

    Read with a bound, so a line of millions of columns is refused before it is split (an 80 MB
    header of 40 M names took 1.9 GB and ended in MemoryError).
    """
    line = f.readline(MAX_CSV_LINE + 1)
    if len(line) > MAX_CSV_LINE and not line.endswith("\n"):
        raise BadFileError(
            f"{path}: line {number} is longer than {MAX_CSV_LINE} characters, the most a CSV "
            "line of events may have",
            path=str(path),
        )
    return line


def _rows(path: Path, f: _io.TextIOWrapper) -> Iterator[str]:
    """Yield the lines after the header of the CSV `f`, each checked by :func:`_line`."""
    for number in itertools.count(2):
        line = _line(path, f, number)
        if not line:
            return
        yield line


def _read_csv(path: Path, file: BinaryIO) -> dict[str, np.ndarray]:
    f = _io.TextIOWrapper(file, encoding="utf-8-sig", errors="replace")
    try:
        names, sizes = csv_header.parse(_line(path, f, 1))
        try:
            table = np.loadtxt(_rows(path, f), delimiter=",", dtype=np.int64, ndmin=2)
        except BadFileError:
            raise
        except ValueError as e:
            raise BadFileError(f"{path}: {e} (after the header line)") from None
    finally:
        f.detach()  # the file stays open: its owner closes it
    if table.size == 0:
        table = np.zeros((0, len(names)), np.int64)
    if table.shape[1] != len(names):
        raise BadFileError(f"{path}: rows have {table.shape[1]} fields, the header {len(names)}")
    columns: dict[str, np.ndarray] = {name: table[:, i] for i, name in enumerate(names)}
    columns.update((k, np.asarray(v)) for k, v in sizes.items())  # faery's x@W, y@H
    return columns


def _map_npy(file: BinaryIO) -> np.ndarray:
    """Return the array of the npy file `file`, memory-mapped through the open file.

    As ``np.load`` with ``mmap_mode="r"`` maps it, without opening the file again by name.
    """
    try:
        shape, fortran, dtype = npy_header(file)
    except ValueError as e:
        raise BadFileError(f"not a readable npy file ({e})") from None
    order = "F" if fortran else "C"
    mapped: np.ndarray = np.memmap(
        file,  # type: ignore[call-overload]  # any object with fileno(), numpy's stubs say RW
        dtype=dtype,
        mode="r",
        offset=file.tell(),
        shape=shape,
        order=order,
    )
    return mapped


def read_memory(
    p: Path, fmt: str, width: int | None, height: int | None, file: BinaryIO
) -> tuple[Events, dict[str, np.ndarray]]:
    """Read a dmt22 ``.npz``, an EDAT24 ``.npy`` or a CSV file from `file` (open, at its start).

    Returns the events and the other columns (npz members); errors name the file.
    """
    try:
        if fmt == "npz":
            columns = read_npz(p, file=file)
            extra = {k: v for k, v in columns.items() if k not in ("x", "y", "t", "p")}
            extra.pop("width", None)
            extra.pop("height", None)
            return Events.from_mapping(columns, width, height), extra
        if fmt == "csv":
            return Events.from_mapping(_read_csv(p, file), width, height), {}
        arr = _map_npy(file)
        if arr.ndim != 2 or arr.shape[0] != 4 or not np.issubdtype(arr.dtype, np.integer):
            raise BadFileError(
                f"expected the EDAT24 layout, an integer array of shape (4, N) with rows "
                f"x, y, t, p; got {arr.dtype} {arr.shape}"
            )
        w, h = width or DAVIS240C[0], height or DAVIS240C[1]
        return Events(arr[0], arr[1], arr[2], arr[3], w, h), {}
    except ValueError as e:
        if str(e).startswith(str(p)) and isinstance(e, Dmt22Error):
            raise
        if isinstance(e, Dmt22Error) and not isinstance(e, BadFileError):
            raise prefixed(e, str(p)) from None
        if str(e).startswith(str(p)):
            raise BadFileError(str(e), path=str(p)) from None
        raise BadFileError(f"{p}: {e}", path=str(p)) from None


#: npz members the reader takes as the events and their sensor, never an `extra` column.
EVENT_MEMBERS = ("x", "y", "t", "p", "width", "height")


def write_file(
    p: Path, fmt: str, events: Events, chip: str | None, extra: Mapping[str, Any] | None
) -> None:
    """Write `events` as `fmt` (see :func:`dmt22.io.write`), atomically.

    What is written is first checked as its reader will check it (:func:`check_writable`,
    :func:`extra_columns`), so a file that would not read back, or would read back as other
    events, is an error and nothing is written.
    """
    check_writable(p, fmt, events)
    columns = extra_columns(p, fmt, events, extra)
    if fmt in ("aedat2", "aedat4") and is_stream(p):
        # the core's writers rename into place: a FIFO or device gets their finished file
        with atomic_path(p, suffix=p.suffix) as tmp:
            write_file(tmp, fmt, events, chip, extra)
    elif fmt == "aedat2":
        _core.write_aedat2(p, events, chip=chip_for(events, chip))
    elif fmt == "aedat4":
        _core.write_aedat4(p, events, source=source_for(events, chip))
    elif fmt == "npz":
        with atomic_output(p) as f:
            np.savez(f, **{**events.to_dict(), **columns})
    elif fmt == "npy":
        with atomic_output(p) as f:
            np.save(f, np.stack([c.astype(np.int32) for c in events.columns()]))
    else:
        with atomic_output(p) as f:
            write_csv_rows(f, events, header=True)


def check_writable(p: Path, fmt: str, events: Events) -> None:
    """Refuse `events` that `fmt`'s reader would refuse or read back as others.

    The columns of :class:`Events` are writable numpy arrays, so they are checked again here
    (``_core.validate_events``: lengths, coordinates on the sensor, time order), for every
    format; the EDAT24 ``.npy`` layout also holds no sensor size (it reads back as DAVIS240C)
    and only int32 times of 0 us or more. Raises BadEventsError naming the column and index,
    Dmt22Error for a sensor the format cannot hold; the message starts with the file.
    """
    try:
        _core.validate_events(events)
    except Dmt22Error as e:
        raise prefixed(e, f"{p}: not written") from None
    if fmt == "npy":
        npy_writable(p, events.sensor)
        t = events.t
        if len(t) and (int(t[0]) < 0 or int(t[-1]) > np.iinfo(np.int32).max):
            i = 0 if int(t[0]) < 0 else int(np.argmax(t > np.iinfo(np.int32).max))
            raise BadEventsError(
                f"{p}: not written: t[{i}] = {int(t[i])} us does not fit the int32 rows of "
                "the EDAT24 (4, N) layout (0 to 2^31 - 1 us); write .npz, .csv or .aedat4",
                "t",
                i,
            )


def npy_writable(p: Path, sensor: tuple[int, int]) -> None:
    """Refuse a sensor other than DAVIS240C for the EDAT24 ``.npy`` layout (Dmt22Error).

    The layout holds no sensor size, and its reader gives DAVIS240C; another size would read
    back as 240 x 180 (or not at all, for events past it).
    """
    if sensor != DAVIS240C:
        raise Dmt22Error(
            f"{p}: the EDAT24 .npy layout holds no sensor size (it reads back as DAVIS240C, "
            f"{DAVIS240C[0]} x {DAVIS240C[1]}), and these events are {sensor[0]} x "
            f"{sensor[1]}; write .npz, .csv or .aedat4, which keep the size"
        )


def extra_columns(
    p: Path, fmt: str, events: Events, extra: Mapping[str, Any] | None
) -> dict[str, np.ndarray]:
    """Return the `extra` per-event columns to write beside `events` in an npz, checked.

    Each is named by a plain name (letters, digits and ``_``, not starting with a digit: the
    npz member ``NAME.npy``, so no ``/``, ``..`` or NUL reaches the zip) other than the
    members the reader takes as the events (:data:`EVENT_MEMBERS`), and holds one value per
    event (its first axis has the events' length) of a non-object dtype (the reader refuses
    pickled members). Only npz holds extra columns. Raises Dmt22Error, or BadEventsError for
    a length.
    """
    if not extra:
        return {}
    if fmt != "npz":
        raise Dmt22Error(f"{p}: extra= columns are written to .npz only, not to {fmt}")
    if not isinstance(extra, Mapping):
        raise Dmt22Error(f"{p}: extra= must map column names to values, got {type(extra).__name__}")
    out: dict[str, np.ndarray] = {}
    for name, values in extra.items():
        if not (isinstance(name, str) and name.isascii() and name.isidentifier()):
            raise Dmt22Error(
                f"{p}: extra column name {name!r:.60} is not a plain name (letters, digits "
                "and _, not starting with a digit)"
            )
        if name in EVENT_MEMBERS:
            raise Dmt22Error(
                f"{p}: extra column {name!r} would replace the events' own member "
                f"({', '.join(EVENT_MEMBERS)} are written from the events)"
            )
        arr = np.asarray(values)
        if arr.dtype.hasobject:
            raise Dmt22Error(f"{p}: extra column {name!r} holds Python objects ({arr.dtype})")
        if arr.ndim == 0 or len(arr) != len(events):
            got = "a single value" if arr.ndim == 0 else f"{len(arr)} values"
            raise BadEventsError(
                f"{p}: extra column {name!r} has {got}; an extra column holds one value per "
                f"event ({len(events)})"
            )
        out[name] = arr
    return out


def write_csv_rows(f: Any, events: Events, *, header: bool) -> None:
    """Write events as CSV rows ``t,x,y,p`` (after a ``t,x@W,y@H,p`` header if `header`) to `f`."""
    text = _io.TextIOWrapper(f, encoding="ascii", newline="\n", write_through=True)
    if header:
        text.write(csv_header.line(events.sensor))
    table = np.column_stack([events.t, events.x, events.y, events.p.astype(np.int64)])
    np.savetxt(text, table, fmt="%d", delimiter=",")
    text.detach()
