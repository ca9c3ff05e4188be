"""Reading and writing event files; the format is found from the content, not the extension.

Formats: jAER AEDAT 2.0 and AEDAT 4 (read and write), AEDAT 3.1, Prophesee RAW EVT 2.0 / 2.1
/ 3.0, Prophesee DAT and Event Stream 2 (read), decoded and encoded in Rust and streamed; HDF5
``events/x, y, t, p`` and v2e's ``/events`` (read with h5py, in chunks); ROS bags of event
arrays (read with rosbags);
dmt22's own ``.npz``
(columns x, y, t, p, width, height and any extra per-event column), the EDAT24 ``.npy`` layout
(an int (4, N) array whose rows are x, y, t, p, DAVIS240C), and CSV of events (``t,x,y,p`` with a
header, a UTF-8 byte-order mark allowed, or faery's ``t,x@W,y@H,on``). Every writer is atomic
(a temporary name beside the target, then a rename), and first checks what it writes as its
reader will read it.

Every input is opened once, by :func:`open` (an :class:`EventReader`: sensor, whole events,
chunks, description and a writer of the same sensor from that one open); :func:`read`,
:func:`iter_chunks`, :func:`info`, :func:`sensor_of` and :func:`detect_format` open through it.

>>> events = dmt22.io.read("recording.aedat")                    # doctest: +SKIP
>>> for chunk in dmt22.io.iter_chunks("big.aedat", step_us=30_000):   # doctest: +SKIP
...     ...
>>> with dmt22.io.open("big.aedat") as reader:                   # doctest: +SKIP
...     print(reader.sensor, reader.chip)
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from dmt22.events import Events
from dmt22.io.codecs import TruncatedFileWarning, write_file
from dmt22.io.reader import EventReader, ReadOptions, detect_format, open
from dmt22.io.registry import CHIPS, FORMATS, PathLike, format_for
from dmt22.io.streaming import EventWriter, info, iter_chunks

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = [
    "CHIPS",
    "FORMATS",
    "EventReader",
    "EventWriter",
    "PathLike",
    "ReadOptions",
    "TruncatedFileWarning",
    "detect_format",
    "info",
    "iter_chunks",
    "open",
    "read",
    "sensor_of",
    "write",
]


def read(path: PathLike, **options: Unpack[ReadOptions]) -> Events:
    """Read an event file into memory.

    Parameters
    ----------
    path : path-like
        An AEDAT 2.0 / 3.1 / 4, Prophesee RAW EVT or DAT, Event Stream, HDF5, dmt22 ``.npz``,
        EDAT24 ``.npy`` or CSV file, or a ROS bag (a file or a ROS 2 bag folder), found from
        the content.
    **options
        ``chip``, ``width``, ``height``, ``stream``, ``topic``, ``flip_x``: see
        :class:`ReadOptions`. By default the sensor size is the file's own (AEDAT chip line,
        EVT, DAT or Event Stream header, HDF5 attributes, ROS messages, ``.npz``, faery's CSV
        header) or DAVIS240C.

    Notes
    -----
    Raises :class:`dmt22.errors.BadFileError` (a ValueError) naming the file and byte offset
    for bad content or a file that is not a regular file, ``LimitError`` past a size limit
    (a sensor past 8192 pixels, npz members past 1 GiB), OSError subclasses for missing or
    unreadable files; warns TruncatedFileWarning for a truncated last record.
    """
    with EventReader(path, **options) as reader:
        return reader._read()  # its warnings name the caller of read


def sensor_of(path: PathLike, **options: Unpack[ReadOptions]) -> tuple[int, int, str | None]:
    """Return a file's sensor ``(width, height, chip)`` without reading its events.

    The chip is the name the file gives (jAER's ``#AEChip`` class, AEDAT 3.1's ``#Source``,
    AEDAT 4's ``source``); None for formats that name none (npz, npy, CSV, which are read).
    `options` are those of :func:`read` (:class:`ReadOptions`): ``width=`` and ``height=``
    give the size of a file that has none (a header-less EVT file) or replace the file's.
    """
    with EventReader(path, **options) as reader:
        width, height = reader.sensor
        return width, height, reader.chip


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
    ``npz``: x, y, t, p, width, height and any `extra` per-event columns (plain names other
    than those six, one value per event; npz only). ``npy``: the EDAT24 (4, N) int32 layout
    (DAVIS240C only: it holds no size; t in 0..2^31-1 us). ``csv``: a ``t,x@W,y@H,p`` header
    (faery's way of giving the sensor size) and one row per event.

    The events are checked first as the format's reader will check them (their columns can
    have been changed in place): BadEventsError naming the column and index, or Dmt22Error
    for a sensor or `extra` the format cannot hold; nothing is written then.
    """
    p = Path(path)
    write_file(p, format_for(p, format), events, chip, extra)
