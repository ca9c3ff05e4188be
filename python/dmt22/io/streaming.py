"""Streaming: chunks of a file, a writer of a stream chunk by chunk, a scan of a file.

Chunks are read in bounded memory and cut by the core's one chunk rule; the scan describes a
file without holding its events.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dmt22 import _core
from dmt22._atomic import atomic_output
from dmt22.events import Events
from dmt22.io import h5
from dmt22.io.codecs import (
    no_stream,
    read_memory,
    sensor_arg,
    warn_truncated,
    write_csv_rows,
    write_file,
)
from dmt22.io.registry import BINARY, PathLike, chip_for, detect_format, format_for, source_for


def iter_chunks(
    path: PathLike,
    step_us: int | None = None,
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
    step_us : int, optional
        Cut at ``t0 + k * step_us`` (us), ``t0`` the first timestamp; a slice with no
        events gives an empty chunk, so chunks stay evenly spaced in time.
    chunk_events : int, optional
        At most this many events per chunk (default 1,000,000 when `step_us` is not given).
        With both, a chunk ends at whichever comes first.
    chip, stream
        As for :func:`dmt22.io.read`.
    width, height : int, optional
        EVT and HDF5: the sensor size when the file gives none.

    Notes
    -----
    The chunks joined are exactly ``read(path)``. Where chunks end is the core's one rule
    (``dmt22_core::io::chunks::ChunkPlan``), for files and for events read whole alike.
    """
    if step_us is not None and step_us <= 0:
        raise ValueError(f"step_us must be > 0 us, got {step_us}")
    if chunk_events is not None and chunk_events <= 0:
        raise ValueError(f"chunk_events must be > 0, got {chunk_events}")
    max_events = chunk_events or (1_000_000 if step_us is None else 1 << 62)
    p = Path(path)
    fmt = detect_format(p)
    no_stream(p, fmt, stream)
    if fmt == "hdf5":
        yield from h5.iter_chunks(p, step_us, max_events, width=width, height=height)
        return
    if fmt in BINARY:
        reader = _core.EventReader(
            p,
            format=fmt,
            chip=chip,
            sensor=sensor_arg(fmt, width, height),
            stream=stream,
            step_us=step_us,
            max_events=max_events,
        )
        yield from _binary_chunks(p, reader)
        return
    events = read_memory(p, fmt, width, height)
    ends = _core.chunk_ends(events.t, step_us=step_us, max_events=max_events)
    start = 0
    for end in ends.tolist():
        yield events[start:end]
        start = end


def _binary_chunks(path: Path, reader: _core.EventReader) -> Iterator[Events]:
    info = reader.info()
    # AEDAT 2.0 knows a truncated tail at once; AEDAT 3.1 and 4 when they reach it.
    warned = info["truncated_bytes"] > 0
    warn_truncated(path, info)
    while (out := reader.next_chunk()) is not None:
        yield Events._from_core(out)
    if not warned:
        warn_truncated(path, reader.info())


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
        self.format = format_for(self.path, format)
        self._sensor = (width, height)
        self._chip = chip
        self._aedat: _core.EventWriter | None = None
        self._csv: contextlib.ExitStack | None = None
        self._csv_file: Any = None
        self._chunks: list[Events] = []
        self.events_written = 0
        if self.format == "aedat2":
            probe = Events.empty(width, height)
            self._aedat = _core.EventWriter(self.path, format="aedat2", chip=chip_for(probe, chip))
        elif self.format == "aedat4":
            source = source_for(Events.empty(width, height), chip)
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
            write_csv_rows(self._csv_file, events, header=False)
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
            write_file(self.path, self.format, joined, None, None)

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
    no_stream(p, fmt, stream)
    out: dict[str, Any] = {"path": str(p), "format": fmt, "bytes": p.stat().st_size}
    first = last = None
    n = 0
    if fmt in BINARY:
        sensor = sensor_arg(fmt, width, height)
        reader = _core.EventReader(p, format=fmt, chip=chip, sensor=sensor, stream=stream)
        while (columns := reader.next_chunk()) is not None:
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
        for chunk in h5.iter_chunks(p, None, 1 << 20, width=width, height=height):
            out["sensor"] = chunk.sensor
            if len(chunk):
                first = int(chunk.t[0]) if first is None else first
                last = int(chunk.t[-1])
                n += len(chunk)
        if "sensor" not in out:
            with h5.Source(p, width, height) as src:
                out["sensor"] = (src.width, src.height)
    else:
        events = read_memory(p, fmt, None, None)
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
