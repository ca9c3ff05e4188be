"""Streaming: chunks of a file, a writer of a stream chunk by chunk, a scan of a file.

Chunks are read in bounded memory and cut by the core's one chunk rule; the scan describes a
file without holding its events. Both open the file through :class:`EventReader`; a writer
takes its sensor and chip from one (``like=``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dmt22 import _core
from dmt22._atomic import atomic_output, atomic_path, is_stream
from dmt22.errors import BadEventsError, Dmt22Error
from dmt22.events import Events
from dmt22.io import csv_header
from dmt22.io.codecs import check_writable, npy_writable, write_csv_rows, write_file
from dmt22.io.reader import EventReader, ReadOptions
from dmt22.io.registry import KEEPS_CHIP, PathLike, chip_for, format_for, source_for

if TYPE_CHECKING:
    from typing_extensions import Unpack


def iter_chunks(
    path: PathLike,
    step_us: int | None = None,
    chunk_events: int | None = None,
    **options: Unpack[ReadOptions],
) -> Iterator[Events]:
    """Read a file chunk by chunk, in bounded memory for AEDAT, EVT and HDF5.

    Parameters
    ----------
    step_us : int, optional
        Cut at ``t0 + k * step_us`` (us), ``t0`` the first timestamp; a slice with no
        events gives an empty chunk, so chunks stay evenly spaced in time. A pause of more
        than 2^27 empty chunks in a row (46 days of 30 ms) raises LimitError before them.
    chunk_events : int, optional
        At most this many events per chunk (default 1,000,000 when `step_us` is not given).
        With both, a chunk ends at whichever comes first.
    **options
        ``chip``, ``width``, ``height``, ``stream``, ``topic``, ``flip_x`` as for
        :func:`dmt22.io.read` (see :class:`ReadOptions`).

    Notes
    -----
    The chunks joined are exactly ``read(path)``. Where chunks end is the core's one rule
    (``dmt22_core::io::chunks::ChunkPlan``), for files and for events read whole alike. The
    file is opened when the first chunk is asked for (:meth:`EventReader.chunks` of
    :func:`dmt22.io.open`) and closed after the last.
    """
    with EventReader(path, **options) as reader:
        yield from reader.chunks(step_us, chunk_events)


class EventWriter:
    """Write a stream chunk by chunk; the file appears under its name only on :meth:`close`.

    AEDAT 2.0, AEDAT 4 and CSV are streamed to disk; ``npz`` and ``npy`` gather the chunks in memory
    and write them on close. Use as a context manager: an exception discards the output. Each
    chunk is checked as the output's reader will read it; a sensor the output cannot hold
    (``npy``: any but DAVIS240C) is refused when the writer is made.

    The sensor is `width` x `height` (default 240 x 180), or with ``like=reader`` (an
    :class:`EventReader`) the reader's sensor, and its chip name where the output can keep it
    (AEDAT 2.0 from an AEDAT 2.0 / 3.1 input, AEDAT 4 from any AEDAT input); `chip`, when
    given, is the chip written (AEDAT 2.0: the jAER chip, else the one of the sensor size;
    AEDAT 4: the ``source``).
    """

    def __init__(
        self,
        path: PathLike,
        format: str | None = None,
        *,
        chip: str | None = None,
        width: int | None = None,
        height: int | None = None,
        like: EventReader | None = None,
    ) -> None:
        self.path = Path(path)
        self.format = format_for(self.path, format)
        if like is not None:
            w, h = like.sensor
            width = w if width is None else width
            height = h if height is None else height
            if chip is None and like.format in KEEPS_CHIP.get(self.format, ()):
                chip = like.chip
        width = 240 if width is None else width
        height = 180 if height is None else height
        self._sensor = (width, height)
        self._chip = chip
        self._aedat: _core.EventWriter | None = None
        self._csv: contextlib.ExitStack | None = None
        self._csv_file: Any = None
        self._chunks: list[Events] = []
        self.events_written = 0
        # the core's writers rename into place: for a FIFO or device they write a private
        # temporary file, copied into it on close
        self._stream: contextlib.ExitStack | None = None
        target = self.path
        if self.format in ("aedat2", "aedat4") and is_stream(self.path):
            self._stream = contextlib.ExitStack()
            target = self._stream.enter_context(atomic_path(self.path, suffix=self.path.suffix))
        if self.format == "aedat2":
            probe = Events.empty(width, height)
            self._aedat = _core.EventWriter(target, format="aedat2", chip=chip_for(probe, chip))
        elif self.format == "aedat4":
            source = source_for(Events.empty(width, height), chip)
            self._aedat = _core.EventWriter(
                target, format="aedat4", width=width, height=height, source=source
            )
        elif self.format == "csv":
            self._csv = contextlib.ExitStack()
            self._csv_file = self._csv.enter_context(atomic_output(self.path))
            self._csv_file.write(csv_header.line(self._sensor).encode("ascii"))
        elif self.format == "npy":
            npy_writable(self.path, self._sensor)  # before any chunk is gathered
        self._last_t: int | None = None

    def write(self, events: Events) -> None:
        """Append a chunk (in time order, after the previous one).

        The chunk is checked as the output's reader will check it (``check_writable``; the
        AEDAT writers of the core check their own), also its first time against the previous
        chunk's last: BadEventsError, and the output is not written.
        """
        if events.sensor != self._sensor:
            raise Dmt22Error(
                f"{self.path}: chunk is {events.width} x {events.height}, "
                f"the writer {self._sensor[0]} x {self._sensor[1]}"
            )
        if self._aedat is not None:
            self._aedat.append(events)
        else:
            check_writable(self.path, self.format, events)
            if len(events) and self._last_t is not None and int(events.t[0]) < self._last_t:
                raise BadEventsError(
                    f"{self.path}: not written: t[0] = {int(events.t[0])} us is earlier than "
                    f"the last event already written ({self._last_t} us)",
                    "t",
                    0,
                )
            if self._csv_file is not None:
                write_csv_rows(self._csv_file, events, header=False)
            else:
                self._chunks.append(events)
        if len(events):
            self._last_t = int(events.t[-1])
        self.events_written += len(events)

    def close(self) -> None:
        """Finish the file and move it into place."""
        if self._aedat is not None:
            self._aedat.finish()
            if self._stream is not None:
                self._stream.close()
        elif self._csv is not None:
            self._csv.close()
        else:
            w, h = self._sensor
            parts = self._chunks or [Events.empty(w, h)]
            x, y, t, p = (np.concatenate([getattr(c, k) for c in parts]) for k in "xytp")
            joined = Events(x, y, t, p, w, h)
            write_file(self.path, self.format, joined, None, None)

    def abort(self) -> None:
        """Discard the output: nothing appears under the file's name."""
        if self._aedat is not None:
            self._aedat.abort()
            if self._stream is not None:
                with contextlib.suppress(_Abort):
                    self._stream.__exit__(_Abort, _Abort(), None)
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


def info(path: PathLike, **options: Unpack[ReadOptions]) -> dict[str, Any]:
    """Describe an event file: format, sensor, events, duration (us) and rate (events/s).

    AEDAT, EVT and HDF5 files are scanned in bounded memory; AEDAT and EVT files also report
    the chip, header lines (AEDAT 4: its XML description), records, words or packets skipped
    (APS, IMU, external input, triggers; AEDAT 4 frame, IMU and trigger packets), timestamp
    wraps and truncated bytes. The options are those of :func:`read` (:class:`ReadOptions`).
    :meth:`EventReader.info` of
    :func:`dmt22.io.open`.
    """
    with EventReader(path, **options) as reader:
        return reader.info()
