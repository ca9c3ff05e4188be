"""The one way to open an event file: :func:`open` gives an :class:`EventReader`.

The file is opened once (by the core, which refuses FIFOs and devices first), its format found
from that open file, and every use of it (the sensor, the whole events, chunks, the
description ``dmt22 info`` prints) reads through that one open, and
``EventWriter(out, like=reader)`` writes for the same sensor and chip. The core's readers read
through a duplicate of its descriptor; h5py, zipfile and numpy through a Python file object
made from it.
"""

from __future__ import annotations

import builtins
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, TypedDict

from dmt22 import _args, _core
from dmt22.errors import BadFileError, Dmt22Error, utf8_name
from dmt22.events import Events, sensor_side
from dmt22.io import h5, ros
from dmt22.io.codecs import no_stream, read_memory, warn_truncated
from dmt22.io.registry import BINARY, FORMATS, PathLike, sniff

if TYPE_CHECKING:
    from typing_extensions import Unpack

#: The chunk size when neither `step_us` nor `chunk_events` is given.
DEFAULT_CHUNK_EVENTS = 1_000_000


class ReadOptions(TypedDict, total=False):
    """How a file is read: the optional keywords of :func:`open` and the readers on it.

    :func:`dmt22.io.read`, :func:`dmt22.io.iter_chunks` and :func:`dmt22.io.info` take them too.

    - ``chip`` (str): AEDAT, a chip of :data:`dmt22.io.CHIPS` when the header names none or an
      unknown one (AEDAT 2.0's ``#AEChip`` line, AEDAT 3.1's ``#Source``).
    - ``width``, ``height`` (int, pixels): the sensor size in place of the file's (each side
      given replaces the file's; EVT takes both or neither, and HDF5 both); applied by the
      reader, so events outside it are an error naming where. EVT, DAT and HDF5 files without
      a size and Event Stream 1 DVS files need them.
    - ``stream`` (int or str): AEDAT 4 only, the stream to read by id or by
      ``originalOutputName`` (default: the first event stream, ``EVTS``).
    - ``topic`` (str): ROS bags only, the topic of event arrays to read (default: the only
      one).
    - ``flip_x`` (bool): give ``width - 1 - x`` for x, every format (default False: x as the
      file stores it). jAER's DVS128 and DAVIS extractors flip x so; this is jAER's view of
      an AEDAT file.
    """

    chip: str | None
    width: int | None
    height: int | None
    stream: int | str | None
    topic: str | None
    flip_x: bool


def _check_options(
    chip: Any, width: Any, height: Any, stream: Any, topic: Any, flip_x: Any
) -> None:
    """Check the :class:`ReadOptions` types before the file is opened (Dmt22Error naming one).

    The core takes a chip and topic as strings, a side as a u16 and a stream id as an i32: a
    value of another type would come back from pyo3 as a plain TypeError or OverflowError.
    """
    for name, value in (("chip", chip), ("topic", topic)):
        if value is not None and not isinstance(value, str):
            raise Dmt22Error(f"{name} must be a string or None, got {value!r:.60}")
    for name, value in (("width", width), ("height", height)):
        if value is not None:
            sensor_side(value, name)
    if stream is not None and not isinstance(stream, str):
        _args.whole(stream, "stream", "i32")
    _args.switch(flip_x, "flip_x")


class EventReader:
    """An event file opened once, for reading (made by :func:`dmt22.io.open`).

    Serves the sensor (:attr:`sensor`, :attr:`chip`), the whole events (:meth:`read`),
    chunks by count and by time (:meth:`chunks`) and the description (:meth:`info`), all from
    the one open file; ``EventWriter(out, like=reader)`` writes for its sensor and chip. Each of
    :meth:`read`, :meth:`chunks` and :meth:`info` reads the file from its start; a new one
    ends the chunks of an earlier :meth:`chunks` (their next step raises ValueError). Use as a
    context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        path: PathLike,
        format: str | None = None,
        *,
        chip: str | None = None,
        width: int | None = None,
        height: int | None = None,
        stream: int | str | None = None,
        topic: str | None = None,
        flip_x: bool = False,
    ) -> None:
        _check_options(chip, width, height, stream, topic, flip_x)
        self.path = Path(utf8_name(path))
        folder = ros.is_bag_folder(self.path)
        try:
            # the one open of the file (of a ROS 2 bag folder: its metadata.yaml)
            self._open = _core.OpenFile(self.path / "metadata.yaml" if folder else self.path)
        except IsADirectoryError:
            raise BadFileError(
                f"{self.path}: a folder, not an event file or a ROS 2 bag folder; give a file",
                path=str(self.path),
            ) from None
        self._py: BinaryIO | None = None
        try:
            self.size_bytes = self._open.size
            if folder:  # the bag's files together
                self.size_bytes = sum(f.stat().st_size for f in self.path.iterdir() if f.is_file())
            if folder and format in (None, "ros"):
                fmt = "ros"
            elif format is None:
                fmt = sniff(self._open, self.path)
            elif format in FORMATS:
                fmt = format
            else:
                raise Dmt22Error(f"unknown format {format!r}; known: {', '.join(FORMATS)}")
            no_stream(self.path, fmt, stream)
            if topic is not None and fmt != "ros":
                raise Dmt22Error(f"{self.path}: topic= picks a topic of a ROS bag; this is {fmt}")
            if fmt not in BINARY:
                # a format Python reads: the descriptor becomes a Python file object
                self._py = builtins.open(self._open.detach(), "rb")  # noqa: SIM115 (closed by close)
        except BaseException:
            self.close()
            raise
        #: The format name (see :data:`dmt22.io.FORMATS`).
        self.format = fmt
        self._size = (width, height)
        self._chip = chip
        self._stream = stream
        self._topic = topic
        self._flip_x = bool(flip_x)
        self._core: _core.EventReader | None = None  # a core reader not read from yet
        self._details: dict[str, Any] | None = None  # its chip, size and header
        self._events: tuple[Events, dict[str, Any]] | None = None  # a Python format, read
        self._h5_sensor: tuple[int, int] | None = None
        self._pass = 0
        self.closed = False

    # -- the open file ------------------------------------------------------------------------

    def close(self) -> None:
        """Close the file (idempotent)."""
        self.closed = True
        self._core = None
        self._open.close()
        if self._py is not None:
            self._py.close()

    def __enter__(self) -> EventReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"<dmt22.io.EventReader {str(self.path)!r} {self.format} ({state})>"

    def _check_open(self) -> None:
        if self.closed:
            raise Dmt22Error(f"{self.path}: the reader is closed")

    def _next_pass(self) -> int:
        self._check_open()
        self._pass += 1
        return self._pass

    def _new_core(self, step_us: int | None, max_events: int) -> _core.EventReader:
        width, height = self._size
        return _core.EventReader(
            self._open,
            format=self.format,
            chip=self._chip,
            width=width,
            height=height,
            stream=self._stream,
            step_us=step_us,
            max_events=max_events,
        )

    def _core_reader(
        self, step_us: int | None = None, max_events: int = 1 << 20
    ) -> _core.EventReader:
        """Return a core reader from the start of the file, cut by `step_us`, `max_events`."""
        core = self._core
        self._core = None
        if core is None:
            core = self._new_core(step_us, max_events)
        else:
            core.set_plan(step_us=step_us, max_events=max_events)
        if self._details is None:
            self._details = core.info()
        return core

    def _binary_details(self) -> dict[str, Any]:
        if self._details is None:
            self._check_open()
            self._core = self._new_core(None, 1 << 20)  # kept for the first read
            self._details = self._core.info()
        return self._details

    def _memory(self) -> tuple[Events, dict[str, Any]]:
        if self._events is None:
            self._check_open()
            assert self._py is not None
            self._py.seek(0)
            width, height = self._size
            if self.format == "ros":
                self._events = (ros.read(self.path, self._topic, width, height), {})
            else:
                self._events = read_memory(self.path, self.format, width, height, self._py)
        return self._events

    def _h5_source(self) -> h5.Source:
        self._check_open()
        width, height = self._size
        return h5.Source(self.path, width, height, self._py)

    # -- the sensor ---------------------------------------------------------------------------

    @property
    def sensor(self) -> tuple[int, int]:
        """The sensor size ``(width, height)``: the file's, or the one given to :func:`open`.

        AEDAT, EVT and HDF5 files give it from their header; a ``.npz``, ``.npy`` or CSV file
        is read for it (once: :meth:`read` and :meth:`chunks` use what was read).
        """
        if self.format in BINARY:
            d = self._binary_details()
            return d["width"], d["height"]
        if self.format == "hdf5":
            if self._h5_sensor is None:
                with self._h5_source() as src:
                    self._h5_sensor = (src.width, src.height)
            return self._h5_sensor
        return self._memory()[0].sensor

    @property
    def width(self) -> int:
        """The sensor width in pixels."""
        return self.sensor[0]

    @property
    def height(self) -> int:
        """The sensor height in pixels."""
        return self.sensor[1]

    @property
    def chip(self) -> str | None:
        """The chip the file names, or the one given; None for formats that name none.

        jAER's ``#AEChip`` class, AEDAT 3.1's ``#Source``, AEDAT 4's ``source``, the EVT
        sensor.
        """
        if self.format in BINARY:
            chip: str = self._binary_details()["chip"]
            return chip
        return None

    @property
    def extra(self) -> dict[str, Any]:
        """Per-event columns beyond x, y, t, p (a dmt22 ``.npz``: ``origin``...), else {}."""
        if self.format in BINARY or self.format == "hdf5":
            return {}
        return self._memory()[1]

    # -- the events ---------------------------------------------------------------------------

    def read(self) -> Events:
        """Read every event into memory (see :func:`dmt22.io.read`)."""
        return self._read()

    def _view(self, events: Events) -> Events:
        """`events` as the caller asked for them: x flipped for ``flip_x=True``."""
        if not self._flip_x:
            return events
        w, h = events.sensor
        return Events((w - 1) - events.x, events.y, events.t, events.p, w, h)

    def _read(self, stacklevel: int = 4) -> Events:
        return self._view(self._read_as_stored(stacklevel + 1))

    def _read_as_stored(self, stacklevel: int) -> Events:
        self._next_pass()
        if self.format in BINARY:
            core = self._core_reader()
            events = Events._from_core(core.read_all())
            warn_truncated(self.path, core.info(), stacklevel=stacklevel)
            return events
        if self.format == "hdf5":
            width, height = self._size
            return h5.read(self.path, width=width, height=height, file=self._py)
        return self._memory()[0]

    def chunks(
        self, step_us: int | None = None, chunk_events: int | None = None
    ) -> Iterator[Events]:
        """Chunks of the file from its start, in bounded memory but for npz, npy and CSV.

        `step_us` and `chunk_events` are as for :func:`dmt22.io.iter_chunks`: chunks end at
        ``t0 + k * step_us`` and after at most `chunk_events` events (default 1,000,000 when
        `step_us` is not given), by the core's one chunk rule. The chunks joined are
        :meth:`read`.
        """
        if step_us is not None and (not _args.is_whole(step_us) or step_us <= 0):
            raise Dmt22Error(f"step_us must be > 0 us, got {step_us!r:.60}")
        if chunk_events is not None and (not _args.is_whole(chunk_events) or chunk_events <= 0):
            raise Dmt22Error(f"chunk_events must be > 0, got {chunk_events!r:.60}")
        step_us = _args.optional(step_us, "step_us", "i64")
        chunk_events = _args.optional(chunk_events, "chunk_events", "usize")
        max_events = chunk_events or (DEFAULT_CHUNK_EVENTS if step_us is None else 1 << 62)
        mine = self._next_pass()
        if self.format in BINARY:
            return self._checked(mine, self._binary_chunks(step_us, max_events))
        if self.format == "ros":
            width, height = self._size
            chunks = ros.iter_chunks(self.path, self._topic, width, height, step_us, max_events)
            return self._checked(mine, chunks)
        if self.format == "hdf5":
            width, height = self._size
            chunks = h5.iter_chunks(
                self.path, step_us, max_events, width=width, height=height, file=self._py
            )
            return self._checked(mine, chunks)
        return self._checked(mine, self._memory_chunks(step_us, max_events))

    def _checked(self, mine: int, chunks: Iterator[Events]) -> Iterator[Events]:
        """`chunks`, ended with ValueError when a later pass or :meth:`close` came between."""
        try:
            while True:
                if self._pass != mine or self.closed:
                    raise Dmt22Error(
                        f"{self.path}: the reader was read again or closed while its chunks "
                        "were read; take the chunks of one pass at a time"
                    )
                chunk = next(chunks, None)
                if chunk is None:
                    return
                yield self._view(chunk)
        finally:
            close = getattr(chunks, "close", None)  # a generator: its files close now
            if close is not None:
                close()

    def _binary_chunks(self, step_us: int | None, max_events: int) -> Iterator[Events]:
        core = self._core_reader(step_us, max_events)
        info = core.info()
        # AEDAT 2.0 knows a truncated tail at once; AEDAT 3.1 and 4 when they reach it.
        warned = info["truncated_bytes"] > 0
        warn_truncated(self.path, info, stacklevel=4)
        while (out := core.next_chunk()) is not None:
            yield Events._from_core(out)
        if not warned:
            warn_truncated(self.path, core.info(), stacklevel=4)

    def _memory_chunks(self, step_us: int | None, max_events: int) -> Iterator[Events]:
        events = self._memory()[0]
        ends = _core.chunk_ends(events.t, step_us=step_us, max_events=max_events)
        start = 0
        for end in ends.tolist():
            yield events[start:end]
            start = end

    # -- the description ----------------------------------------------------------------------

    def info(self) -> dict[str, Any]:
        """Describe the file: format, sensor, events, duration (us) and rate (events/s).

        The rows of :func:`dmt22.io.info`: AEDAT, EVT and HDF5 files are scanned in bounded
        memory; AEDAT and EVT files also give the chip, header lines, what was skipped,
        timestamp wraps and truncated bytes.
        """
        out: dict[str, Any] = {
            "path": str(self.path),
            "format": self.format,
            "bytes": self.size_bytes,
        }
        first = last = None
        n = 0
        self._next_pass()
        if self.format in BINARY:
            core = self._core_reader()
            while (columns := core.next_chunk()) is not None:
                t = columns["t"]
                if len(t):
                    first = int(t[0]) if first is None else first
                    last = int(t[-1])
                    n += len(t)
            details = core.info()
            out.update(
                sensor=(details["width"], details["height"]),
                chip=details["chip"],
                header=details["header"],
                skipped=details["skipped"],
                wraps=details["wraps"],
                truncated_bytes=details["truncated_bytes"],
            )
        elif self.format == "hdf5":
            width, height = self._size
            for chunk in h5.iter_chunks(
                self.path, None, 1 << 20, width=width, height=height, file=self._py
            ):
                out["sensor"] = chunk.sensor
                if len(chunk):
                    first = int(chunk.t[0]) if first is None else first
                    last = int(chunk.t[-1])
                    n += len(chunk)
            if "sensor" not in out:
                out["sensor"] = self.sensor
        elif self.format == "ros":  # streamed: one message at a time
            width, height = self._size
            with ros.Bag(self.path, self._topic) as bag:
                out["topics"], out["topic"] = bag.topics, bag.topic
            for chunk in ros.iter_chunks(self.path, self._topic, width, height, None, 1 << 20):
                out["sensor"] = chunk.sensor
                if len(chunk):
                    first = int(chunk.t[0]) if first is None else first
                    last = int(chunk.t[-1])
                    n += len(chunk)
            out.setdefault("sensor", (width or 0, height or 0))
        else:
            events = self._memory()[0]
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


def open(path: PathLike, format: str | None = None, **options: Unpack[ReadOptions]) -> EventReader:
    """Open an event file once for reading: an :class:`EventReader` (a context manager).

    Parameters
    ----------
    path : path-like
        An AEDAT 2.0 / 3.1 / 4, Prophesee RAW EVT, HDF5, dmt22 ``.npz``, EDAT24 ``.npy`` or CSV
        file.
    format : str, optional
        A name of :data:`dmt22.io.FORMATS`; by default found from the content (the core sniffs
        the binary formats).
    **options
        ``chip``, ``width``, ``height``, ``stream``, ``topic``, ``flip_x``: see
        :class:`ReadOptions`.

    Examples
    --------
    >>> with dmt22.io.open("recording.aedat") as reader:          # doctest: +SKIP
    ...     chain = dmt22.FilterChain(*reader.sensor)
    ...     with dmt22.io.EventWriter("filtered.aedat4", like=reader) as out:
    ...         for chunk in reader.chunks(step_us=30_000):
    ...             out.write(chain.push(chunk))
    """
    return EventReader(path, format, **options)


def detect_format(path: PathLike) -> str:
    """Return the format name of a file from its content (see :data:`dmt22.io.FORMATS`).

    The first bytes decide (the HDF5 signature, the magic numbers, Prophesee's ``%`` header, a
    CSV header line); the extension only makes the error clearer when nothing matches.
    """
    with EventReader(path) as reader:
        return reader.format
