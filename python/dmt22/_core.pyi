"""Type stubs of the Rust extension ``dmt22._core`` (hand-written; checked by mypy.stubtest)."""

import os
from typing import Any, Protocol, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "BASELINE_DEFAULTS",
    "CHIPS",
    "CLASSES",
    "DEFAULT_MAX_BYTES",
    "FILTER_DEFAULTS",
    "MAX_SENSOR_SIDE",
    "MIN_EVENTS_PER_THREAD",
    "ORIGINS",
    "Baseline",
    "DvStreamDecoder",
    "EventReader",
    "EventWriter",
    "FilterChain",
    "JaerUdpDecoder",
    "OpenFile",
    "PipelineStream",
    "RoiAccumulator",
    "TbrAccumulator",
    "__version__",
    "check_pause",
    "check_sensor",
    "chunk_ends",
    "decode_libcaer",
    "decode_libcaer_cmp",
    "esr",
    "esr_packets",
    "filter_kernel",
    "filter_kernel_note",
    "filter_kernels",
    "grey_histogram",
    "jaer_udp_encode",
    "normalise_frames",
    "synth_noise",
    "synth_render",
    "validate_events",
    "write_aedat2",
    "write_aedat4",
]

__version__: str
MIN_EVENTS_PER_THREAD: int
MAX_SENSOR_SIDE: int
DEFAULT_MAX_BYTES: int
#: The filter chain's defaults (``FilterConfig::DEFAULT``), as its keyword arguments.
FILTER_DEFAULTS: dict[str, Any]
#: Each baseline's defaults: method -> keyword arguments.
BASELINE_DEFAULTS: dict[str, dict[str, Any]]
#: The known chips: name -> sensor size (width, height) in pixels.
CHIPS: dict[str, tuple[int, int]]
#: Origin names of labelled events, indexed by origin code.
ORIGINS: tuple[str, ...]
#: Class names, indexed by class index.
CLASSES: tuple[str, ...]

_U16 = npt.NDArray[np.uint16]
_I64 = npt.NDArray[np.int64]
_B = npt.NDArray[np.bool_]

class _Events(Protocol):
    """What the core reads from events (``dmt22.Events``), by attribute."""

    x: _U16
    y: _U16
    t: _I64
    p: _B
    width: int
    height: int

#: Events leaving the core: x, y, t, p, width, height (and ``origin`` for labelled events).
_EventsOut = dict[str, Any]

def check_sensor(width: int, height: int, source: str = "") -> tuple[int, int]:
    """Check a sensor size against MAX_SENSOR_SIDE; raises LimitError naming `source`."""

def filter_kernel() -> str:
    """Name the lean filter loop a chain made now runs: "AVX-512", "AVX2" or "portable".

    DMT22_KERNEL=portable|avx2|avx512 forces one; one the CPU lacks falls back.
    """

def filter_kernel_note() -> str | None:
    """Say why filter_kernel() is not the loop DMT22_KERNEL asks for; None when it is."""

def filter_kernels() -> list[str]:
    """List the lean filter loops this CPU runs, the slowest first ("portable" always)."""

def validate_events(events: _Events) -> None:
    """Check events against their sensor; raises BadEventsError naming the first bad index."""

@final
class Baseline:
    """A baseline denoiser (method "stcf" or "dwf") with its streaming state."""

    def __new__(
        cls,
        width: int,
        height: int,
        *,
        method: str,
        k: int,
        dt_us: int,
        window_len: int,
        dis_thr_px: int,
        double_window: bool,
    ) -> Baseline: ...
    def push(self, events: _Events) -> _EventsOut:
        """Filter one packet; returns the kept events."""
    def push_mask(self, events: _Events) -> _B:
        """Filter one packet; returns one bool per event (True = kept)."""
    def reset(self) -> None:
        """Forget the state."""

def esr(events: _Events) -> float:
    """E-MLB's Event Structural Ratio of a whole stream (NaN below 2 events)."""

def esr_packets(events: _Events, *, packet_events: int) -> npt.NDArray[np.float64]:
    """ESR of each complete packet of `packet_events` events."""

@final
class FilterChain:
    """The filter chain of dmt22-core with its streaming state."""

    def __new__(
        cls,
        width: int = 240,
        height: int = 180,
        *,
        subsample: int = 4,
        dt_ba_us: int = 1500,
        dt_refr_us: int = 10,
        dt_pol_us: int = 5000,
        first_event: bool = True,
        background_activity: bool = True,
        hot_pixel: bool = True,
        refractory: bool = True,
        polarity: bool = False,
        hot_pixel_rule: str = "same-pixel",
        step_us: int | None = 30000,
        stats: bool = True,
    ) -> FilterChain: ...
    def push(self, events: _Events, *, threads: int = 0) -> _EventsOut:
        """Filter one packet; returns the kept events."""
    def push_into(
        self,
        events: _Events,
        out_x: _U16,
        out_y: _U16,
        out_t: _I64,
        out_p: _B,
        *,
        threads: int = 0,
    ) -> int:
        """Filter one packet into caller arrays; returns the number kept."""
    def push_mask(self, events: _Events, *, threads: int = 0) -> _B:
        """Filter one packet; returns one bool per event (True = kept)."""
    def stats(self) -> dict[str, Any]:
        """Statistics so far."""
    def reset(self) -> None:
        """Forget all state and statistics."""
    @property
    def width(self) -> int:
        """Sensor width (pixels)."""
    @property
    def height(self) -> int:
        """Sensor height (pixels)."""
    @property
    def cells(self) -> int:
        """Number of cells of the state."""
    def _set_min_events_per_thread(self, n: int) -> None:
        """Test knob: split calls across threads from `n` events per piece."""
    def threads_for(self, n: int, threads: int = 0) -> int:
        """Threads a call on `n` events would use."""
    def config(self) -> dict[str, Any]:
        """Return the configuration as constructor keywords."""

@final
class OpenFile:
    """A regular file opened once (FIFOs, sockets and devices refused before the open)."""

    def __new__(cls, path: str | os.PathLike[str]) -> OpenFile: ...
    @property
    def size(self) -> int:
        """The file's length in bytes when it was opened."""
    def read_at(self, offset: int, n: int) -> bytes:
        """Up to `n` bytes (at most 1 MiB) from byte `offset`, fewer at the end of the file."""
    def sniff(self) -> str | None:
        """Return the binary format of the content (aedat2, aedat3, aedat4, evt), or None."""
    def detach(self) -> int:
        """Hand the file descriptor over to the caller (who closes it)."""
    def close(self) -> None:
        """Close the file (readers made from it keep their own descriptor)."""

def write_aedat2(path: str | os.PathLike[str], events: _Events, *, chip: str = "DAVIS240C") -> None:
    """Write events as AEDAT 2.0 for `chip`, atomically."""

@final
class EventReader:
    """A streaming reader of AEDAT 2.0, 3.1, 4 or EVT, cut by one chunk plan."""

    def __new__(
        cls,
        file: str | os.PathLike[str] | OpenFile,
        *,
        format: str,
        chip: str | None = None,
        width: int | None = None,
        height: int | None = None,
        stream: int | str | None = None,
        step_us: int | None = None,
        max_events: int = 1048576,
    ) -> EventReader: ...
    def set_plan(self, *, step_us: int | None = None, max_events: int = 1048576) -> None:
        """Cut the chunks still to come by `step_us` and `max_events` from here on."""
    def read_all(self) -> _EventsOut:
        """Return every event left, decoded straight into numpy columns."""
    def next_chunk(self) -> _EventsOut | None:
        """Return the next chunk as `step_us` and `max_events` cut the stream; None at the end."""
    def info(self) -> dict[str, Any]:
        """Return chip, header and counts so far."""

def check_pause(end_us: int, next_t: int, step_us: int) -> None:
    """Raise LimitError past 2^27 empty chunks of `step_us` (us) before the event at `next_t`.

    `end_us` (us) is where the current chunk ends.
    """

def chunk_ends(t: _I64, *, step_us: int | None, max_events: int) -> npt.NDArray[np.uint64]:
    """End index of each chunk of the timestamps `t` (the chunk rule of EventReader)."""

def decode_libcaer(
    data: bytes,
    lengths: list[int],
    time_bases: list[int],
    *,
    width: int,
    height: int,
    what: str,
) -> dict[str, Any]:
    """Decode the libcaer events of consecutive ROS EventPacket messages (t in us)."""

def decode_libcaer_cmp(
    data: bytes,
    time_base: int,
    *,
    width: int,
    height: int,
    state: tuple[int, int, bool],
    what: str,
) -> tuple[dict[str, Any], tuple[int, int, bool]]:
    """Decode one libcaer_cmp EventPacket (t in us), carrying the decoder state across packets."""

def write_aedat4(path: str | os.PathLike[str], events: _Events, *, source: str) -> None:
    """Write events as AEDAT 4 (LZ4) for a sensor named `source`, atomically."""

@final
class EventWriter:
    """A streaming AEDAT 2.0 (for `chip`) or AEDAT 4 (`width`, `height`, `source`) writer."""

    def __new__(
        cls,
        path: str | os.PathLike[str],
        *,
        format: str,
        chip: str = "DAVIS240C",
        width: int = 240,
        height: int = 180,
        source: str = "",
    ) -> EventWriter: ...
    def append(self, events: _Events) -> None:
        """Append events after those already written."""
    def finish(self) -> None:
        """Write what is buffered, sync and rename the file into place."""
    def abort(self) -> None:
        """Drop the temporary file."""

def synth_render(
    shapes: npt.NDArray[np.float32],
    t0_us: int,
    *,
    width: int,
    height: int,
    step_us: int,
    threshold: float,
    threshold_sigma: float,
    refractory_us: int,
    bench: float,
    hand: float,
    object: float,
    seed: int,
    bench_texture: float = 0.35,
    fingers: bool = False,
    skin_texture: float = 0.0,
    arm_texture: float = 0.0,
    shading: float = 0.0,
    arm: float | None = None,
) -> _EventsOut:
    """Render a scene (steps x 16 shape parameters, flattened) into signal events.

    With `fingers`, `skin_texture`, `arm_texture`, `shading` or an `arm` intensity other than
    `hand`, the hand is drawn with fingers, texture and shading (its whole area fires as it
    moves).
    """

def synth_noise(
    *,
    width: int,
    height: int,
    duration_us: int,
    leak_hz: float,
    leak_sigma: float,
    leak_on_fraction: float,
    shot_hz: float,
    hot_pixels: int,
    hot_hz_min: float,
    hot_hz_max: float,
    burst_events: int,
    burst_us: int,
    flicker_hz: float,
    seed: int,
) -> _EventsOut:
    """Make the labelled noise events of one recording."""

def grey_histogram(frames: npt.NDArray[np.uint8]) -> npt.NDArray[np.int64]:
    """How many bytes of `frames` (1-D, contiguous) hold each value 0-255: shape (256,)."""

def normalise_frames(
    frames: npt.NDArray[np.uint8], mean: float, std: float
) -> npt.NDArray[np.float32]:
    """TBR frame bytes (1-D, contiguous) as float32 ``(byte - mean) / std``."""

@final
class TbrAccumulator:
    """Streaming TBR frames."""

    def __new__(
        cls,
        width: int,
        height: int,
        *,
        dt_bin_us: int = 3750,
        bits: int = 8,
        t0_us: int | None = None,
        max_bytes: int | None = None,
    ) -> TbrAccumulator: ...
    def push(
        self, events: _Events, *, finish: bool = False, threads: int = 1
    ) -> tuple[_I64, npt.NDArray[np.uint8]]:
        """Add a packet; return (start_us, flat frames) it completed (finish: the last too)."""
    def _set_min_events_per_thread(self, n: int) -> None: ...
    def advance(self, t_us: int) -> tuple[_I64, npt.NDArray[np.uint8]]:
        """Return the frames ending at or before t_us."""
    def finish(self) -> tuple[_I64, npt.NDArray[np.uint8]]:
        """Return the frame holding the last event."""

@final
class PipelineStream:
    """A classifier's preprocessing as one stream: raw packets in, completed steps out.

    Steps of `step_us` (us) start at the first raw event and come evenly spaced, empty ones
    included. `filters` (a copy of a FilterChain or Baseline, with its state) run first; their
    kept events stay in the core. kind "roi": 4 float32 per step (centre x, centre y, side in
    pixels, active %; `roi_edge` indices, `roi_min_events` events). kind "tbr": one uint8 frame
    per step of `tbr_bits` bins of ``step_us / tbr_bits`` us, ``height x width`` pixels, or
    `tbr_crop` = (width, height) pixels, centred crop or zero-pad. `max_bytes`: the most bytes
    one call may return (default DEFAULT_MAX_BYTES); past it LimitError, changing nothing.
    """

    def __new__(
        cls,
        width: int,
        height: int,
        *,
        kind: str,
        filters: FilterChain | Baseline | None = None,
        step_us: int = 30000,
        roi_edge: int = 2,
        roi_min_events: int = 50,
        tbr_bits: int = 8,
        tbr_crop: tuple[int, int] | None = None,
        max_bytes: int | None = None,
    ) -> PipelineStream: ...
    def push(
        self, events: _Events, *, threads: int = 0
    ) -> tuple[_I64, npt.NDArray[np.float32] | npt.NDArray[np.uint8]]:
        """Add a raw packet; return (start_us, flat features) of the steps up to its last event."""
    def advance(self, t_us: int) -> tuple[_I64, npt.NDArray[np.float32] | npt.NDArray[np.uint8]]:
        """Mark that the stream reached t_us (us); return the steps ending at or before it."""
    def finish(self) -> tuple[_I64, npt.NDArray[np.float32] | npt.NDArray[np.uint8]]:
        """Return the steps up to the one holding the last event (or the last advance, us)."""
    def _set_min_events_per_thread(self, n: int) -> None: ...
    @property
    def t0_us(self) -> int | None:
        """Start of the first step (us): the first raw event, once a packet came."""
    @property
    def events_in(self) -> int:
        """Raw events pushed so far."""
    @property
    def events_kept(self) -> int:
        """Events the filters kept so far (all of them without filters)."""

@final
class RoiAccumulator:
    """Streaming ROI features."""

    def __new__(
        cls,
        width: int,
        height: int,
        *,
        step_us: int = 30000,
        t0_us: int | None = None,
        edge: int = 2,
        min_events: int = 50,
        max_bytes: int | None = None,
    ) -> RoiAccumulator: ...
    def push(self, events: _Events, *, threads: int = 1) -> tuple[_I64, npt.NDArray[np.float32]]:
        """Add a packet; return (start_us, flat features) it completed (threads: 0 = all)."""
    def _set_min_events_per_thread(self, n: int) -> None: ...
    def advance(self, t_us: int) -> tuple[_I64, npt.NDArray[np.float32]]:
        """Return the steps ending at or before t_us."""
    def finish(self) -> tuple[_I64, npt.NDArray[np.float32]]:
        """Return the step holding the last event."""

@final
class JaerUdpDecoder:
    """Decodes jAER UDP datagrams into one time-ordered stream."""

    def __new__(
        cls, chip: str = "DAVIS240C", *, sequence_numbers: bool = True, little_endian: bool = False
    ) -> JaerUdpDecoder: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    def decode(self, datagrams: list[bytes]) -> _EventsOut:
        """Decode datagrams in order into one packet of events."""
    def counts(self) -> dict[str, int]:
        """Return the counts so far (``held``: datagrams waiting to be confirmed)."""

def jaer_udp_encode(
    events: _Events,
    *,
    chip: str = "DAVIS240C",
    max_events: int = 7874,
    first_seq: int = 1,
    last_t: int | None = None,
) -> list[bytes]:
    """Encode events as jAER datagrams (checked against the chip's sensor).

    Their times are checked as the AEDAT 2.0 writer checks them (BadEventsError), also from
    `last_t`, the last time already sent.
    """

@final
class DvStreamDecoder:
    """Decodes a DV network event stream (AEDAT 4 over TCP) from its bytes."""

    def __new__(cls, name: str, *, max_events: int = ...) -> DvStreamDecoder:
        """Decode one connection; one `feed` returns at most `max_events` (default 4 Mi)."""
    def feed(self, data: bytes) -> _EventsOut:
        """Add received bytes; return the events of the packets they completed.

        At most `max_events`: event packets past it are dropped, counted as ``dropped``.
        Bad bytes after some events: those are returned, and every later call raises.
        """
    def header(self) -> dict[str, Any] | None:
        """Return the stream's header once received."""
    def counts(self) -> dict[str, int]:
        """Return the counts so far."""
