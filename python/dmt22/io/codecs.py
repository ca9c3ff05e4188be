"""Codecs: how each format's content becomes events and back.

The binary formats are decoded and encoded by the Rust core; dmt22's ``.npz``, the EDAT24
``.npy`` layout and CSV here.
"""

from __future__ import annotations

import io as _io
import itertools
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from dmt22 import _core
from dmt22._atomic import atomic_output, atomic_path, is_stream
from dmt22._paths import npy_header
from dmt22.errors import BadFileError, Dmt22Error, prefixed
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


def write_file(
    p: Path, fmt: str, events: Events, chip: str | None, extra: dict[str, Any] | None
) -> None:
    """Write `events` as `fmt` (see :func:`dmt22.io.write`), atomically."""
    if fmt in ("aedat2", "aedat4") and is_stream(p):
        # the core's writers rename into place: a FIFO or device gets their finished file
        with atomic_path(p, suffix=p.suffix) as tmp:
            write_file(tmp, fmt, events, chip, extra)
    elif fmt == "aedat2":
        _core.write_aedat2(p, events, chip=chip_for(events, chip))
    elif fmt == "aedat4":
        _core.write_aedat4(p, events, source=source_for(events, chip))
    elif fmt == "npz":
        columns = {**events.to_dict(), **(extra or {})}
        with atomic_output(p) as f:
            np.savez(f, **columns)
    elif fmt == "npy":
        if len(events) and (int(events.t[-1]) > np.iinfo(np.int32).max or int(events.t[0]) < 0):
            raise BadFileError(f"{p}: timestamps do not fit the int32 rows of the (4, N) layout")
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
            write_csv_rows(f, events, header=True)


def write_csv_rows(f: Any, events: Events, *, header: bool) -> None:
    """Write events as CSV rows ``t,x,y,p`` (after the header line when `header`) to `f`."""
    text = _io.TextIOWrapper(f, encoding="ascii", newline="\n", write_through=True)
    if header:
        text.write("t,x,y,p\n")
    table = np.column_stack([events.t, events.x, events.y, events.p.astype(np.int64)])
    np.savetxt(text, table, fmt="%d", delimiter=",")
    text.detach()
