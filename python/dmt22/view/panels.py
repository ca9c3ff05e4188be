"""What ``dmt22 view`` and ``dmt22 render`` show, step by step: event frames, ROI, TBR, labels.

:func:`recording_panels` cuts a recording into 30 ms steps (aligned to its first raw event, as
:class:`dmt22.features.Pipeline` does) and yields one :class:`Panel` per step: the raw and the
filtered event frames, the hand ROI box, the TBR frame, the % of events the filters removed,
the predicted label and class probabilities (with a model) and the ground truth (with a labels
file). :class:`PanelStream` makes the same panels packet by packet for ``dmt22 live --view``.
Needs numpy only (a model needs onnxruntime).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _core
from dmt22.errors import Dmt22Error, LimitError
from dmt22.events import Events
from dmt22.features.accumulators import RoiAccumulator, TbrAccumulator
from dmt22.filters.chain import FilterChain
from dmt22.labels import CLASSES
from dmt22.run.infer import GAP_STEPS

I64_MAX = (1 << 63) - 1

#: Colours of ON and OFF events in the event frames (RGB).
ON_RGB = (255, 255, 255)
OFF_RGB = (70, 150, 255)

#: Most bytes of the images of one step as shown, counted with the copies made of them: a
#: video frame (``dmt22 render``, RGB: 256 MiB, some 9,600 x 9,600 pixels; drawing it takes a
#: few times that) or a panel's images and rerun's copy of them (``dmt22 view``). Checked by
#: :func:`check_step_bytes` before any work.
MAX_FRAME_BYTES = 256 << 20


def viewer_step_bytes(width: int, height: int, filters: bool = True) -> int:
    """Bytes of one step's images as ``dmt22 view`` logs them, for a `width` x `height` sensor.

    The raw (and filtered) RGB event frames and the grey TBR frame of a :class:`Panel`, twice:
    rerun copies each image it is given into its own buffer.
    """
    return 2 * width * height * ((6 if filters else 3) + 1)


def check_step_bytes(source: str, what: str, size: int, hint: str) -> None:
    """Refuse (LimitError) a step whose images take `size` bytes, over MAX_FRAME_BYTES.

    `source` names the recording, `what` the images (e.g. "video frames of 24,600 x 8,320
    pixels"), `hint` the way out.
    """
    if size > MAX_FRAME_BYTES:
        raise LimitError(
            f"{source}: {what} take {size:,} bytes a step, more than the {MAX_FRAME_BYTES:,} "
            f"bytes a step's images may hold; {hint}",
            what="images of a step",
            size=size,
            limit=MAX_FRAME_BYTES,
        )


@dataclass(frozen=True)
class Panel:
    """One step of a recording as shown.

    step: index from 0; start_us: step start (us). raw, filtered: event frames, uint8
    (height, width, 3) (filtered None without filters). roi: (x_min, y_min, side) in pixels,
    None when the step has no ROI. tbr: uint8 (height, width). removed_percent: % of the
    step's raw events the filters removed (NaN without events or filters). predicted / truth:
    class index (-1 none); probabilities: (classes,) or None without a model. events: the
    step's raw events.
    """

    step: int
    start_us: int
    raw: npt.NDArray[np.uint8]
    filtered: npt.NDArray[np.uint8] | None
    roi: tuple[float, float, float] | None
    tbr: npt.NDArray[np.uint8]
    removed_percent: float
    predicted: int
    probabilities: npt.NDArray[np.float32] | None
    truth: int
    events: int = 0

    @property
    def blank(self) -> bool:
        """Nothing to show: no event in the step, no ROI and a dark TBR frame (a pause)."""
        return self.events == 0 and self.roi is None and not self.tbr.any()


def event_frame(events: Events) -> npt.NDArray[np.uint8]:
    """Draw events as an RGB frame: ON white, OFF blue (a pixel's last event wins), black else."""
    img = np.zeros((events.height, events.width, 3), np.uint8)
    if len(events):
        img[events.y, events.x] = np.where(events.p[:, None], ON_RGB, OFF_RGB).astype(np.uint8)
    return img


def _roi_box(feat: npt.NDArray[np.float32]) -> tuple[float, float, float] | None:
    cx, cy, side = float(feat[0]), float(feat[1]), float(feat[2])
    if side <= 0:
        return None
    return cx - side / 2, cy - side / 2, side


class PanelStream:
    """Panels of a stream pushed packet by packet (time order); equal to whole-recording panels.

    Parameters
    ----------
    width, height : int
        Sensor (pixels).
    filters : dict or None
        Filter configuration (None: none; the ROI and TBR then use the raw events).
    step_us, roi_edge, roi_min_events, tbr_bits : int
        As in :class:`dmt22.features.pipeline.Pipeline`.
    """

    def __init__(
        self,
        width: int = 240,
        height: int = 180,
        filters: dict[str, Any] | None = None,
        *,
        step_us: int = 30_000,
        roi_edge: int = 2,
        roi_min_events: int = 50,
        tbr_bits: int = 8,
    ) -> None:
        if step_us <= 0 or step_us % tbr_bits:
            raise Dmt22Error(f"step_us must be > 0 and a multiple of tbr_bits, got {step_us}")
        self.width, self.height, self.step_us = width, height, step_us
        self._chain = FilterChain(width, height, **filters) if filters is not None else None
        self._opts = (roi_edge, roi_min_events, tbr_bits)
        self._roi: RoiAccumulator | None = None
        self._tbr: TbrAccumulator | None = None
        self._t0: int | None = None
        self._last: int | None = None
        self._pending_raw: list[Events] = []
        self._pending_kept: list[Events] = []
        self._step = 0

    def _start(self, t0: int) -> None:
        edge, min_events, bits = self._opts
        w, h, step = self.width, self.height, self.step_us
        self._roi = RoiAccumulator(w, h, step_us=step, t0_us=t0, edge=edge, min_events=min_events)
        self._tbr = TbrAccumulator(w, h, dt_bin_us=step // bits, bits=bits, t0_us=t0)
        self._t0 = t0

    def push(self, packet: Events) -> Iterator[Panel]:
        """Add the next raw packet; yield the panels of the steps it completed.

        A quiet stretch (a pause before the packet or inside it) is crossed in advances of at
        most ``GAP_STEPS`` steps, so however long it is, at most that many steps' panels are
        made at once: consume the panels before the next push.
        """
        if len(packet) == 0:
            return
        if self._t0 is None:
            self._start(int(packet.t[0]))
        # pieces spanning at most GAP_STEPS steps each, cut where the time moves to the next
        # block of GAP_STEPS steps (a long gap inside the packet is such a cut)
        span = GAP_STEPS * self.step_us
        assert self._t0 is not None
        block = (packet.t - self._t0) // span
        cuts = (np.flatnonzero(np.diff(block)) + 1).tolist() if len(packet) > 1 else []
        for a, b in zip([0, *cuts], [*cuts, len(packet)], strict=True):
            piece = packet[a:b] if cuts else packet
            yield from self._cross(int(piece.t[0]))
            yield from self._push_piece(piece)

    def _cross(self, t_us: int) -> Iterator[Panel]:
        """Advance the clock towards `t_us` in steps of at most ``GAP_STEPS``.

        A pause of more steps than reading by time allows (``MAX_EMPTY_CHUNKS``, 46 days of
        30 ms steps) is a LimitError before its first panel, not a walk of 10^14 steps.
        """
        assert self._roi is not None
        assert self._tbr is not None
        assert self._t0 is not None
        if self._last is not None:
            end = self._t0 + ((self._last - self._t0) // self.step_us + 1) * self.step_us
            _core.check_pause(min(end, I64_MAX), t_us, self.step_us)
        span, clock = GAP_STEPS * self.step_us, self._last
        while clock is not None and t_us - clock > span:
            clock += span
            yield from self._emit(self._roi.advance(clock), self._tbr.advance(clock))

    def _push_piece(self, piece: Events) -> Iterator[Panel]:
        assert self._roi is not None
        assert self._tbr is not None
        kept = self._chain.push(piece) if self._chain is not None else piece
        self._pending_raw.append(piece)
        self._pending_kept.append(kept)
        self._last = int(piece.t[-1])
        rois = _join(self._roi.push(kept), self._roi.advance(self._last))
        tbrs = _join(self._tbr.push(kept), self._tbr.advance(self._last))
        yield from self._emit(rois, tbrs)

    def finish(self) -> Iterator[Panel]:
        """End of the stream: yield the panels up to the step holding the last event."""
        if self._t0 is None or self._last is None:
            return
        assert self._roi is not None
        assert self._tbr is not None
        end = self._t0 + ((self._last - self._t0) // self.step_us + 1) * self.step_us
        yield from self._emit(self._roi.advance(end), self._tbr.advance(end))

    def _emit(self, rois: tuple[Any, Any], tbrs: tuple[Any, Any]) -> Iterator[Panel]:
        """Yield the panels of the steps the accumulators completed, one at a time.

        At most ``GAP_STEPS`` and a piece's span: :meth:`push` cuts the stream so. Each panel's
        images are drawn when it is asked for, so one panel's images are held at a time, not
        a piece's (a step's images are bounded by :func:`check_step_bytes`).
        """
        times, feats = rois
        if len(times) != len(tbrs[0]):  # both step on the same clock
            raise RuntimeError(f"ROI and TBR steps disagree: {len(times)} vs {len(tbrs[0])}")
        if not len(times):
            return
        raw = _concat(self._pending_raw, self.width, self.height)
        kept = _concat(self._pending_kept, self.width, self.height)
        done = int(times[-1]) + self.step_us
        self._pending_raw = [raw.time_slice(done, None)]
        self._pending_kept = [kept.time_slice(done, None)]
        first, self._step = self._step, self._step + len(times)
        for k, start in enumerate(times.tolist()):
            end = start + self.step_us
            r = raw.time_slice(start, end)
            f = kept.time_slice(start, end)
            filtering = self._chain is not None
            removed = 100 * (1 - len(f) / len(r)) if len(r) and filtering else float("nan")
            yield Panel(
                step=first + k,
                start_us=int(start),
                raw=event_frame(r),
                filtered=event_frame(f) if filtering else None,
                roi=_roi_box(feats[k]),
                tbr=np.ascontiguousarray(tbrs[1][k]),
                removed_percent=float(removed),
                predicted=-1,
                probabilities=None,
                truth=-1,
                events=len(r),
            )


def recording_panels(
    events: Events,
    filters: dict[str, Any] | None,
    *,
    prediction: Any = None,
    truth: npt.NDArray[np.integer[Any]] | None = None,
    packet_us: int = 1_000_000,
    **options: Any,
) -> Iterator[Panel]:
    """Yield the panels of a whole recording, step by step (memory: one packet's worth).

    Parameters
    ----------
    events : Events
        The recording.
    filters : dict or None
        Filter configuration, None = no filters.
    prediction : dmt22.run.infer.Prediction, optional
        The model's per-step labels and probabilities (``Classifier.predict(events)``).
    truth : int array (steps,), optional
        Ground-truth class per step (:func:`dmt22.labels.step_labels`), -1 = none.
    packet_us : int
        Events are pushed this many microseconds at a time (the result does not depend on it).
    **options
        step_us, roi_edge, roi_min_events, tbr_bits of :class:`PanelStream`.
    """
    stream = PanelStream(events.width, events.height, filters, **options)
    t = events.t
    if len(t) == 0:
        return
    # cut where the time enters the next packet_us (only where events are: a pause costs none)
    packet = (t - int(t[0])) // packet_us
    bounds = [0, *(np.flatnonzero(np.diff(packet)) + 1).tolist(), len(t)]
    for a, b in itertools.pairwise(bounds):
        for panel in stream.push(events[a:b]):
            yield _annotate(panel, prediction, truth)
    for panel in stream.finish():
        yield _annotate(panel, prediction, truth)


def _annotate(panel: Panel, prediction: Any, truth: Any) -> Panel:
    from dataclasses import replace

    k = panel.step
    changes: dict[str, Any] = {}
    if prediction is not None and k < len(prediction):
        changes["predicted"] = int(prediction.labels[k])
        changes["probabilities"] = np.asarray(prediction.probabilities[k], np.float32)
    if truth is not None and k < len(truth):
        changes["truth"] = int(truth[k])
    return replace(panel, **changes) if changes else panel


def class_name(index: int, classes: Sequence[str] = CLASSES) -> str:
    """Return the class name of an index, ``-`` for -1 (none)."""
    return classes[index] if 0 <= index < len(classes) else "-"


def _concat(parts: list[Events], width: int, height: int) -> Events:
    parts = [p for p in parts if len(p)]
    if not parts:
        return Events.empty(width, height)
    if len(parts) == 1:
        return parts[0]
    return Events._trusted(
        np.concatenate([p.x for p in parts]),
        np.concatenate([p.y for p in parts]),
        np.concatenate([p.t for p in parts]),
        np.concatenate([p.p for p in parts]),
        width,
        height,
    )


def _join(a: tuple[Any, Any], b: tuple[Any, Any]) -> tuple[Any, Any]:
    return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]])
