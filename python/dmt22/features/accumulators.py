"""The classifiers' inputs: hand-ROI features and TBR frames, by the Rust core.

Design notes: docs/design.md, Features.

Both are aligned to a start time (default: the first event) and evenly spaced, empty windows
included; streaming accumulators give exactly the batch result for any chunking.

>>> times, feats = dmt22.features.roi(events)   # (steps,), (steps, 4) float32  # doctest: +SKIP
>>> times, frames = dmt22.features.tbr(events)  # (n,), (n, 180, 240) uint8     # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22.errors import Dmt22Error, LimitError
from dmt22.events import Events, EventsLike, sensor_side
from dmt22.filters.chain import _threads

#: AlexNet's input size (width, height), the paper's crop of TBR frames.
ALEXNET = (227, 227)


def _frames(flat: npt.NDArray[np.uint8], n: int, width: int, height: int) -> npt.NDArray[np.uint8]:
    return flat.reshape(n, height, width)


class TbrAccumulator:
    """Streaming TBR frames: `push` returns the frames a packet completed, `finish` the last.

    Parameters: sensor `width`, `height` (pixels); `dt_bin_us` (us) per bin; `bits` bins per
    frame (1-8, bin 0 the oldest, weighted 2**i); `t0_us` the first frame's start (default: the
    first event); `crop` as in :func:`tbr`; `max_bytes` the most bytes one call may return
    (default ``_core.DEFAULT_MAX_BYTES``, 1 GiB): past it a call raises
    :class:`dmt22.errors.LimitError` before allocating (a long gap, many timestamp wraps).
    """

    def __init__(
        self,
        width: int = 240,
        height: int = 180,
        *,
        dt_bin_us: int = 3750,
        bits: int = 8,
        t0_us: int | None = None,
        crop: str | tuple[int, int] | None = None,
        max_bytes: int | None = None,
    ) -> None:
        self.width, self.height = sensor_side(width, "width"), sensor_side(height, "height")
        self._crop = _crop_size(crop)
        self._max_bytes = _args.optional(max_bytes, "max_bytes", "u64")
        self._acc = _core.TbrAccumulator(
            self.width,
            self.height,
            dt_bin_us=_args.whole(dt_bin_us, "dt_bin_us", "i64"),
            bits=_args.whole(bits, "bits", "u32"),
            t0_us=_args.optional(t0_us, "t0_us", "i64"),
            max_bytes=self._max_bytes,
        )

    def _out(self, raw: tuple[Any, Any]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
        times, flat = raw
        frames = _frames(flat, len(times), self.width, self.height)
        if self._crop is None:
            return times, frames
        return times, crop_frames(frames, self._crop, max_bytes=self._max_bytes)

    def push(self, events: EventsLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
        """Add a packet (in time order); return (start_us, frames) of the frames it completed."""
        ev = Events.from_any(events, self.width, self.height)
        return self._out(self._acc.push(ev))

    def advance(self, t_us: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
        """Mark that the stream reached `t_us` (us); return the frames ending at or before it.

        Empty frames included, so frames keep coming while no events do; later events must
        not be before `t_us`. Before any event, `t_us` starts the first frame unless `t0_us`
        was given.
        """
        return self._out(self._acc.advance(_args.whole(t_us, "t_us", "i64")))

    def finish(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
        """End the stream: return the frame holding the last event."""
        return self._out(self._acc.finish())


class RoiAccumulator:
    """Streaming ROI features: `push` returns the steps a packet completed, `finish` the last.

    Parameters: sensor `width`, `height`; `step_us` (us) per step; `t0_us` the first step's start
    (default: the first event); `edge` consecutive above-mean indices make an edge;
    `min_events` fewer events in a window give no ROI (centre held, side 0, 0 %); `max_bytes`
    the most bytes one call may allocate (48 per step: the steps and their copy as arrays;
    default 1 GiB), past which a call raises :class:`dmt22.errors.LimitError` before allocating.
    """

    def __init__(
        self,
        width: int = 240,
        height: int = 180,
        *,
        step_us: int = 30_000,
        t0_us: int | None = None,
        edge: int = 2,
        min_events: int = 50,
        max_bytes: int | None = None,
    ) -> None:
        self.width, self.height = sensor_side(width, "width"), sensor_side(height, "height")
        self._acc = _core.RoiAccumulator(
            self.width,
            self.height,
            step_us=_args.whole(step_us, "step_us", "i64"),
            t0_us=_args.optional(t0_us, "t0_us", "i64"),
            edge=_args.whole(edge, "edge", "usize", minimum=1, maximum=_core.MAX_SENSOR_SIDE),
            min_events=_args.whole(min_events, "min_events", "u32"),
            max_bytes=_args.optional(max_bytes, "max_bytes", "u64"),
        )

    @staticmethod
    def _out(raw: tuple[Any, Any]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
        times, flat = raw
        return times, flat.reshape(len(times), 4)

    def push(
        self, events: EventsLike, *, threads: int | None = 1
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
        """Add a packet (in time order); return (start_us, features) of the steps it completed.

        `threads`: None = all cores; a packet of at least 2^20 events splits by time, at window
        starts, with the same steps as on one thread.
        """
        ev = Events.from_any(events, self.width, self.height)
        return self._out(self._acc.push(ev, threads=_threads(threads)))

    def advance(self, t_us: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
        """Mark that the stream reached `t_us` (us); return the steps ending at or before it.

        Empty steps included (centre held, side 0, 0 %), so steps keep coming while no events
        do; later events must not be before `t_us`. Before any event, `t_us` starts the first
        step unless `t0_us` was given.
        """
        return self._out(self._acc.advance(_args.whole(t_us, "t_us", "i64")))

    def finish(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
        """End the stream: return the step holding the last event."""
        return self._out(self._acc.finish())


def _whole(
    events: EventsLike, make: Callable[[int, int], RoiAccumulator], threads: int | None
) -> tuple[Any, Any]:
    """Run a whole stream through the ROI accumulator `make(width, height)`: push, finish."""
    ev = Events.from_any(events)
    acc = make(ev.width, ev.height)
    a, b = acc.push(ev, threads=threads), acc.finish()
    return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]])


def tbr(
    events: EventsLike,
    dt_bin_us: int = 3750,
    bits: int = 8,
    t0_us: int | None = None,
    crop: str | tuple[int, int] | None = None,
    *,
    max_bytes: int | None = None,
    threads: int | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
    """TBR frames: per pixel, bit i set when an event fell in bin i (bin 0 the oldest).

    Parameters
    ----------
    dt_bin_us : int
        Bin length (us); the default 3750 makes an 8-bin frame span 30 ms.
    bits : int
        Bins per frame, 1-8.
    t0_us : int, optional
        Start of the first frame (default: the first event).
    crop : "alexnet" or (width, height), optional
        Crop (centred) or zero-pad (centred) each axis to this size; "alexnet" = 227 x 227
        (the paper: width 240 -> 227, height 180 -> 227).
    max_bytes : int, optional
        Most bytes of frames to return (default 1 GiB); past it (frames over a long gap)
        :class:`dmt22.errors.LimitError` is raised before allocating: stream the recording
        with :class:`TbrAccumulator`, or raise the limit.
    threads : int, optional
        Threads (default: all cores); the frames split by time, the result is the same for
        any number. Calls below ~2**19 events per thread run on one.

    Returns
    -------
    start_us : int64 (frames,)
        Frame start times (us).
    frames : uint8 (frames, height, width)
    """
    ev = Events.from_any(events)
    acc = TbrAccumulator(
        ev.width,
        ev.height,
        dt_bin_us=dt_bin_us,
        bits=bits,
        t0_us=t0_us,
        crop=crop,
        max_bytes=max_bytes,
    )
    # one call writes every frame, the last one included, into one array
    return acc._out(acc._acc.push(ev, finish=True, threads=_threads(threads)))


def roi(
    events: EventsLike,
    step_us: int = 30_000,
    t0_us: int | None = None,
    *,
    edge: int = 2,
    min_events: int = 50,
    max_bytes: int | None = None,
    threads: int | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32]]:
    """ROI features every `step_us` (us): centre x, centre y (pixels), side (pixels), % active.

    Returns (start_us int64 (steps,), features float32 (steps, 4)); see
    :class:`RoiAccumulator` for the options (`max_bytes` included) and the Rust core's docs
    for the algorithm. `threads`: None = all cores (a stream of 2^20 events or more splits by
    time; the same steps on any number of threads).
    """
    make = partial(
        RoiAccumulator,
        step_us=step_us,
        t0_us=t0_us,
        edge=edge,
        min_events=min_events,
        max_bytes=max_bytes,
    )
    return _whole(events, make, threads)


def _crop_size(crop: str | tuple[int, int] | None) -> tuple[int, int] | None:
    if crop is None:
        return None
    if crop == "alexnet":
        return ALEXNET
    if (
        isinstance(crop, tuple)
        and len(crop) == 2
        and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in crop)
        and all(int(v) > 0 for v in crop)
    ):
        # a crop is a frame size: at most the largest sensor's side (LimitError past it)
        w, h = _core.check_sensor(int(crop[0]), int(crop[1]), "crop")
        return w, h
    raise Dmt22Error(f"crop must be 'alexnet' or (width, height) > 0, got {crop!r}")


def crop_frames(
    frames: npt.NDArray[np.uint8], size: tuple[int, int], *, max_bytes: int | None = None
) -> npt.NDArray[np.uint8]:
    """Crop (centred) or zero-pad (centred) frames (n, h, w) to `size` = (width, height).

    The cropped frames are at most `max_bytes` (default 1 GiB) and `size` at most the
    largest sensor's side: past either, :class:`dmt22.errors.LimitError` before allocating.
    Frames that are not a 3-D array of numbers, or a `size` that is not two whole numbers
    >= 1, raise Dmt22Error.
    """
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.dtype.kind not in "biuf":
        raise Dmt22Error(
            f"frames must be an array of numbers shaped (n, height, width), got "
            f"{frames.ndim}-D {frames.dtype}"
        )
    if not isinstance(size, (tuple, list)) or len(size) != 2:
        raise Dmt22Error(f"size must be (width, height), got {size!r:.60}")
    n, h, w = frames.shape
    checked = _crop_size((size[0], size[1]))
    assert checked is not None
    tw, th = checked
    limit = (
        _core.DEFAULT_MAX_BYTES if max_bytes is None else _args.whole(max_bytes, "max_bytes", "u64")
    )
    size_bytes = n * th * tw * frames.dtype.itemsize
    if size_bytes > limit:
        raise LimitError(
            f"cropped TBR frames ({n} frames of {tw} x {th} pixels): {size_bytes} bytes is over "
            f"the limit of {limit} bytes; crop fewer frames at a time (TbrAccumulator), or "
            "raise max_bytes",
            what="cropped TBR frames",
            size=size_bytes,
            limit=limit,
        )
    try:
        out = np.zeros((n, th, tw), frames.dtype)
    except MemoryError:
        raise LimitError(
            f"cropped TBR frames: cannot allocate {size_bytes} bytes (out of memory)",
            what="cropped TBR frames",
            size=size_bytes,
        ) from None
    # source and destination ranges per axis: crop when the target is smaller, else pad
    sx, dx = ((w - tw) // 2, 0) if tw <= w else (0, (tw - w) // 2)
    sy, dy = ((h - th) // 2, 0) if th <= h else (0, (th - h) // 2)
    cw, ch = min(w, tw), min(h, th)
    out[:, dy : dy + ch, dx : dx + cw] = frames[:, sy : sy + ch, sx : sx + cw]
    return out


def mirror(events: EventsLike) -> Events:
    """Mirror events left-right: x -> width - 1 - x (the paper's augmentation).

    The events are checked first (``_core.validate_events``: the columns of an Events can have
    been changed in place), so an x outside the sensor is BadEventsError, not a wrapped x.
    """
    ev = Events.from_any(events)
    _core.validate_events(ev)
    x = (ev.width - 1 - ev.x.astype(np.int32)).astype(np.uint16)
    return Events._trusted(x, ev.y, ev.t, ev.p, ev.width, ev.height)


def mirror_roi(features: npt.NDArray[np.float32], width: int = 240) -> npt.NDArray[np.float32]:
    """Return the ROI features of the mirrored events: centre x -> width - 1 - centre x.

    Equal to ``roi(mirror(events))`` except where the densest-window choice had a tie (the
    first window wins, which is a different one after mirroring). `features` is shaped
    (steps, 4) as :func:`roi` gives them and `width` a sensor width (1..8192 pixels); else
    Dmt22Error (LimitError past the largest sensor).
    """
    width = sensor_side(width, "width")
    arr = _args.array(features, "features", ndim=2)
    if arr.shape[1] != 4:
        raise Dmt22Error(f"features must be ROI steps shaped (steps, 4), got {arr.shape}")
    out = np.array(arr, dtype=np.float32, copy=True)
    out[:, 0] = width - 1 - out[:, 0]
    return out
