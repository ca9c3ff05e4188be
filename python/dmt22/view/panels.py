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

from dmt22.errors import Dmt22Error
from dmt22.events import Events
from dmt22.features.accumulators import RoiAccumulator, TbrAccumulator
from dmt22.filters.chain import FilterChain
from dmt22.labels import CLASSES

#: Colours of ON and OFF events in the event frames (RGB).
ON_RGB = (255, 255, 255)
OFF_RGB = (70, 150, 255)


@dataclass(frozen=True)
class Panel:
    """One step of a recording as shown.

    step: index from 0; start_us: step start (us). raw, filtered: event frames, uint8
    (height, width, 3) (filtered None without filters). roi: (x_min, y_min, side) in pixels,
    None when the step has no ROI. tbr: uint8 (height, width). removed_percent: % of the
    step's raw events the filters removed (NaN without events or filters). predicted / truth:
    class index (-1 none); probabilities: (classes,) or None without a model.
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

    def push(self, packet: Events) -> list[Panel]:
        """Add the next raw packet; return the panels of the steps it completed."""
        if len(packet) == 0:
            return []
        if self._t0 is None:
            self._start(int(packet.t[0]))
        assert self._roi is not None
        assert self._tbr is not None
        kept = self._chain.push(packet) if self._chain is not None else packet
        self._pending_raw.append(packet)
        self._pending_kept.append(kept)
        self._last = int(packet.t[-1])
        rois = _join(self._roi.push(kept), self._roi.advance(self._last))
        tbrs = _join(self._tbr.push(kept), self._tbr.advance(self._last))
        return self._emit(rois, tbrs)

    def finish(self) -> list[Panel]:
        """End of the stream: the panels up to the step holding the last event."""
        if self._t0 is None or self._last is None:
            return []
        assert self._roi is not None
        assert self._tbr is not None
        end = self._t0 + ((self._last - self._t0) // self.step_us + 1) * self.step_us
        return self._emit(self._roi.advance(end), self._tbr.advance(end))

    def _emit(self, rois: tuple[Any, Any], tbrs: tuple[Any, Any]) -> list[Panel]:
        times, feats = rois
        if len(times) != len(tbrs[0]):  # both step on the same clock
            raise RuntimeError(f"ROI and TBR steps disagree: {len(times)} vs {len(tbrs[0])}")
        if not len(times):
            return []
        raw = _concat(self._pending_raw, self.width, self.height)
        kept = _concat(self._pending_kept, self.width, self.height)
        out = []
        for k, start in enumerate(times.tolist()):
            end = start + self.step_us
            r = raw.time_slice(start, end)
            f = kept.time_slice(start, end)
            filtering = self._chain is not None
            removed = 100 * (1 - len(f) / len(r)) if len(r) and filtering else float("nan")
            out.append(
                Panel(
                    step=self._step,
                    start_us=int(start),
                    raw=event_frame(r),
                    filtered=event_frame(f) if filtering else None,
                    roi=_roi_box(feats[k]),
                    tbr=np.ascontiguousarray(tbrs[1][k]),
                    removed_percent=float(removed),
                    predicted=-1,
                    probabilities=None,
                    truth=-1,
                )
            )
            self._step += 1
        done = int(times[-1]) + self.step_us
        self._pending_raw = [raw.time_slice(done, None)]
        self._pending_kept = [kept.time_slice(done, None)]
        return out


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
    cuts = np.searchsorted(t, np.arange(int(t[0]), int(t[-1]) + packet_us, packet_us))
    bounds = [*cuts.tolist(), len(t)]
    for a, b in itertools.pairwise(bounds):
        for panel in stream.push(events[a:b]) if b > a else []:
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
