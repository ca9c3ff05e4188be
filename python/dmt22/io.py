"""Reading and writing event files.

Formats so far: dmt22's own ``.npz`` (columns x, y, t, p plus width and height) and the EDAT24
``.npy`` layout (an int (4, N) array whose rows are x, y, t, p, DAVIS240C). The AEDAT formats
and CSV come with the I/O work (issue 3). Every writer is atomic (temporary name, then rename).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from dmt22._atomic import atomic_output
from dmt22.events import DAVIS240C, Events

#: Extensions this module reads and writes.
FORMATS = {".npz": "dmt22 npz", ".npy": "EDAT24 npy (4, N)"}

_NPZ_MAGIC = b"PK\x03\x04"
_NPY_MAGIC = b"\x93NUMPY"


def _format_of(path: Path) -> str:
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(_NPZ_MAGIC):
        return ".npz"
    if head.startswith(_NPY_MAGIC):
        return ".npy"
    raise ValueError(
        f"{path}: not a format dmt22 reads yet (starts with {head!r}; "
        f"readable: {', '.join(FORMATS.values())})"
    )


def read(
    path: str | os.PathLike[str], *, width: int | None = None, height: int | None = None
) -> Events:
    """Read an event file; the format is detected from the content.

    Parameters
    ----------
    path : path-like
        A dmt22 ``.npz`` or an EDAT24 ``.npy`` (4, N) file.
    width, height : int, optional
        Sensor size in pixels; by default the file's own (``.npz``) or DAVIS240C.
    """
    p = Path(path)
    fmt = _format_of(p)
    if fmt == ".npz":
        with np.load(p, allow_pickle=False) as data:
            try:
                return Events.from_mapping(dict(data), width, height)
            except ValueError as e:
                raise ValueError(f"{p}: {e}") from None
    arr = np.load(p, allow_pickle=False, mmap_mode="r")
    if arr.ndim != 2 or arr.shape[0] != 4 or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(
            f"{p}: expected the EDAT24 layout, an integer array of shape (4, N) with rows "
            f"x, y, t, p; got {arr.dtype} {arr.shape}"
        )
    try:
        return Events(arr[0], arr[1], arr[2], arr[3], width or DAVIS240C[0], height or DAVIS240C[1])
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


def write(
    path: str | os.PathLike[str],
    events: Events,
    *,
    format: str | None = None,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write events atomically; the format comes from the extension unless `format` is given.

    ``.npz`` stores x, y, t, p, width, height and any `extra` per-event columns;
    ``.npy`` stores the EDAT24 (4, N) int32 layout (t must fit int32).
    """
    p = Path(path)
    fmt = format or p.suffix.lower()
    if fmt not in FORMATS:
        raise ValueError(f"{p}: cannot write format {fmt!r}; writable: {', '.join(FORMATS)}")
    if fmt == ".npz":
        columns = {**events.to_dict(), **(extra or {})}
        with atomic_output(p) as f:
            np.savez(f, **columns)
        return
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
