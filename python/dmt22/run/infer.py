"""Classify recordings and live streams with an exported model, by onnxruntime.

Design notes: docs/design.md, Export and inference.

Needs onnxruntime (``dmt22[onnx]``), never torch. The model file says how it was trained (see
:mod:`dmt22.learn.export`); :class:`Classifier` checks that and applies exactly that preprocessing.

>>> clf = Classifier("model.onnx")                    # doctest: +SKIP
>>> pred = clf.predict(dmt22.io.read("take.aedat"))   # doctest: +SKIP
>>> pred.segments()                   # [Segment("Idle", t0, t1), ...]  # doctest: +SKIP
>>> live = clf.stream(context_steps=100, lookahead_steps=5)  # doctest: +SKIP
>>> decided = live.push(packet)       # the steps this packet decided  # doctest: +SKIP

Streaming and offline agree exactly when the whole recording is in one context window and every
step waits for the end (``context_steps`` and ``lookahead_steps`` >= the recording's steps):
then the BiLSTM runs once over the same inputs. Otherwise a step is decided by a window of at
most ``context_steps`` steps that ends ``lookahead_steps`` after it: its backward direction sees
only that look-ahead and its forward direction only the window's past, so labels can differ,
mostly next to changes of primitive (the tests measure how often).
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args
from dmt22 import _schema as schema
from dmt22._paths import read_input
from dmt22.errors import BadModelError, Dmt22Error, LimitError
from dmt22.events import Events, EventsLike
from dmt22.features.pipeline import Pipeline, PipelineStream
from dmt22.labels import Segment, class_names_problem, segments_of
from dmt22.run.builtin import resolve
from dmt22.run.latency import Latencies

#: Version of the model metadata layout this dmt22 reads and writes.
MODEL_FORMAT = 1
#: Largest model file read (bytes); dmt22 models are a few MB.
MAX_MODEL_BYTES = 1 << 30

# A live stream crosses a quiet stretch (a pause in the recording, a sensor left running) in
# advances of at most this many steps, each decided and dropped before the next: memory stays
# that of a few steps whatever the gap (TBR 240 x 180: 64 frames, 2.8 MB, 11 MB as float32).
GAP_STEPS = 64
#: The longest pause (steps) a ClassifierStream crosses: 2^22, 35 hours of 30 ms steps; each
#: step's decision is held until the call returns (about 100 bytes a step: at most ~0.4 GB).
MAX_PAUSE_STEPS = 1 << 22


class Stopped(Exception):
    """A stream's ``stop`` asked it to end inside a pause (not an error: the caller stops)."""


# Most bytes of float32 features one network call of a live stream takes (its batch of windows).
BATCH_BYTES = 64 << 20
INPUT, OUTPUT = "features", "logits"


#: onnxruntime's words when its memory arena cannot get a buffer (a batch too long for memory).
_ORT_NO_MEMORY = re.compile(r"Failed to allocate memory for requested buffer of size (\d+)")


def _refused_allocation(message: str) -> int | None:
    """Return the bytes onnxruntime could not allocate, from its error `message` (None: other)."""
    m = _ORT_NO_MEMORY.search(message)
    return int(m.group(1)) if m else None


def _softmax(logits: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    out: npt.NDArray[np.float32] = (e / e.sum(axis=-1, keepdims=True)).astype(np.float32)
    return out


@dataclass(frozen=True)
class Prediction:
    """Per-step results: start times (us), class indices and probabilities (steps, classes).

    `rois`: for ROI features in the sensor frame, each step's hand ROI (steps, 3): centre x,
    centre y and side in pixels, as the features were before normalisation; None for TBR
    features and the motion frame (its features hold no position).
    """

    times: npt.NDArray[np.int64]
    labels: npt.NDArray[np.int64]
    probabilities: npt.NDArray[np.float32]
    classes: tuple[str, ...]
    step_us: int
    rois: npt.NDArray[np.float32] | None = None

    def __len__(self) -> int:
        return len(self.times)

    @property
    def names(self) -> list[str]:
        """The class name of every step."""
        return [self.classes[i] for i in self.labels]

    def segments(self) -> list[Segment]:
        """Merge runs of equal labels into segments ``label, start_us, end_us``."""
        return [
            Segment(self.classes[k], a, b)
            for k, a, b in segments_of(self.labels, self.times, self.step_us)
        ]

    @staticmethod
    def join(parts: list[Prediction]) -> Prediction:
        """Concatenate predictions in order (e.g. the results of a stream's pushes)."""
        if not parts:
            raise Dmt22Error("nothing to join")
        return Prediction(
            np.concatenate([p.times for p in parts]),
            np.concatenate([p.labels for p in parts]),
            np.concatenate([p.probabilities for p in parts]),
            parts[0].classes,
            parts[0].step_us,
            None
            if any(p.rois is None for p in parts)
            else np.concatenate([p.rois for p in parts if p.rois is not None]),
        )


class Classifier:
    """An exported dmt22 model with its preprocessing.

    Parameters
    ----------
    path : path-like or str
        ONNX file written by ``dmt22 export``, or a built-in model: ``"builtin:rn-roi"``
        (:mod:`dmt22.run.builtin`).
    threads : int
        onnxruntime intra-op threads (default 1: lowest latency for one stream), 1..1024.

    Notes
    -----
    Raises ValueError naming what does not match when the file is not a dmt22 model, has
    another metadata version, or its input / output shapes disagree with its metadata.
    """

    def __init__(self, path: str | os.PathLike[str], *, threads: int = 1) -> None:
        threads = _args.threads(threads)
        self.path = resolve(path)
        # read through the one way in (a regular file, bounded); from bytes, so a model cannot
        # pull external data from other files by name
        self._open(read_input(self.path, MAX_MODEL_BYTES), threads)

    @classmethod
    def from_bytes(cls, model: bytes, name: str, *, threads: int = 1) -> Classifier:
        """Check and load an ONNX model held in memory; `name` stands for its file in errors.

        The same checks as a file's (metadata, input and output shapes), so a writer can apply
        the reader's rules to a model before it writes it (:func:`dmt22.learn.export.export`).
        """
        clf = cls.__new__(cls)
        clf.path = Path(name)
        clf._open(bytes(model), _args.threads(threads))
        return clf

    def _open(self, model: bytes, threads: int) -> None:
        """Start the onnxruntime session of the ONNX bytes `model`; check metadata and shapes."""
        try:
            import onnxruntime as ort
        except ImportError:
            raise ImportError("inference needs onnxruntime: pip install 'dmt22[onnx]'") from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        # onnxruntime's own log lines (a failed run logs its error before raising it) stay
        # quiet: every failure reaches the user once, as the dmt22.errors class it maps to
        opts.log_severity_level = 4
        try:
            self._sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise BadModelError(f"{self.path}: not a readable ONNX model ({e})") from None
        meta = self._sess.get_modelmeta().custom_metadata_map
        self.metadata = self._check_metadata(meta)
        self.pipeline = Pipeline.from_dict(self.metadata["pipeline"])
        self.classes: tuple[str, ...] = tuple(self.metadata["classes"])
        self.method: str = self.metadata.get("method", "?")
        self._check_shapes()

    def _run(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Run the model on a batch `x`; onnxruntime's run-time errors become BadModelError."""
        try:
            out: npt.NDArray[np.float32] = self._sess.run([OUTPUT], {INPUT: x})[0]
        except Exception as e:  # onnxruntime raises its own exception types
            size = _refused_allocation(str(e))
            if size is None:
                raise BadModelError(f"{self.path}: the model failed to run ({e})") from None
            raise LimitError(
                f"{self.path}: cannot allocate {size} bytes (out of memory) to run the model over "
                f"{x.shape[0]} x {x.shape[1]} steps at once; classify it as a stream "
                "(dmt22 classify --stream, Classifier.stream()), which holds a few steps at a "
                "time",
                what="model run",
                size=size,
            ) from None
        return self._checked_scores(out)

    def _checked_scores(self, out: Any) -> npt.NDArray[np.float32]:
        """Return the network's logits `out` if they are real, finite numbers.

        A NaN or infinite score would pass argmax as class 0 on every step (and fail every
        published decision afterwards): the model is at fault, so a BadModelError here, the one
        place the network's outputs come back.
        """
        scores = np.asarray(out)
        if scores.dtype.kind not in "fiu":
            raise BadModelError(
                f"{self.path}: the model's scores are {scores.dtype}, not numbers", key=OUTPUT
            )
        if not np.isfinite(scores).all():
            bad = int(np.count_nonzero(~np.isfinite(scores)))
            raise BadModelError(
                f"{self.path}: the model's scores are not finite ({bad} of {scores.size} are NaN "
                "or infinite)",
                key=OUTPUT,
            )
        return scores.astype(np.float32, copy=False)

    def _check_metadata(self, meta: dict[str, str]) -> dict[str, Any]:
        where = str(self.path)
        if "dmt22" not in meta:
            raise BadModelError(
                f"{where}: not a dmt22 model (no 'dmt22' metadata entry); export one with "
                "dmt22 export",
                key="dmt22",
            )
        info = schema.load_json(meta["dmt22"], f"{where}: 'dmt22' metadata", error=BadModelError)
        info = schema.check_model_metadata(info, where, MODEL_FORMAT)
        # the class names go into label files (classify -o, live -o): the label reader's rule
        why = class_names_problem(info["classes"])
        if why is not None:
            raise BadModelError(f"{where}: classes: {why}", key="classes")
        try:
            Pipeline.from_dict(info["pipeline"])
        except (ValueError, TypeError) as e:
            raise BadModelError(
                f"{where}: bad pipeline in the metadata: {e}", key="pipeline"
            ) from None
        return info

    def _check_shapes(self) -> None:
        inputs, outputs = self._sess.get_inputs(), self._sess.get_outputs()
        if [i.name for i in inputs] != [INPUT] or OUTPUT not in [o.name for o in outputs]:
            raise BadModelError(
                f"{self.path}: expected input {INPUT!r} and output {OUTPUT!r}, got inputs "
                f"{[i.name for i in inputs]} and outputs {[o.name for o in outputs]}",
                key="input",
            )
        shape = list(inputs[0].shape)
        want = list(self.pipeline.feature_shape)
        if len(shape) != 2 + len(want) or shape[2:] != want:
            raise BadModelError(
                f"{self.path}: input shape {shape} does not match the metadata's features: "
                f"expected (batch, steps, {', '.join(map(str, want))}) for "
                f"{self.pipeline.kind} features",
                key="pipeline",
            )
        out = next(o for o in outputs if o.name == OUTPUT).shape
        if out[-1] != len(self.classes):
            raise BadModelError(
                f"{self.path}: the model gives {out[-1]} classes, the metadata names "
                f"{len(self.classes)}",
                key="classes",
            )

    def logits(self, features: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Run the network on raw (not normalised) features of consecutive steps.

        `features` is shaped ``(steps, *pipeline.feature_shape)``; else Dmt22Error.
        """
        raw = self.pipeline.check_features(features, "features")
        shape = self.pipeline.feature_shape
        if raw.ndim != 1 + len(shape):
            raise Dmt22Error(
                f"features must be shaped (steps, {', '.join(map(str, shape))}), got {raw.shape}"
            )
        x = self.pipeline.normalise(raw)
        if len(x) == 0:
            return np.zeros((0, len(self.classes)), np.float32)
        out: npt.NDArray[np.float32] = self._run(x[None])[0]
        return out

    def _prediction(
        self, times: npt.NDArray[np.int64], logits: Any, rois: Any = None
    ) -> Prediction:
        probs = _softmax(np.asarray(logits, np.float32).reshape(len(times), len(self.classes)))
        return Prediction(
            times,
            probs.argmax(-1).astype(np.int64),
            probs,
            self.classes,
            self.pipeline.step_us,
            None if rois is None else np.asarray(rois, np.float32).reshape(len(times), 3),
        )

    def _rois(self, feats: npt.NDArray[Any]) -> npt.NDArray[np.float32] | None:
        """Return the hand ROI (centre x, centre y, side) of raw ROI features.

        None for TBR frames and for the motion frame, whose features hold no position (the
        centre's change and its offset from its running mean): their decisions carry no ROI.
        """
        if self.pipeline.kind != "roi" or self.pipeline.roi_frame != "sensor":
            return None
        rois: npt.NDArray[np.float32] = np.asarray(feats, np.float32).reshape(-1, 4)[:, :3]
        return np.array(rois, np.float32)

    def predict(self, events: EventsLike) -> Prediction:
        """Classify a whole recording: filters, features and the BiLSTM over all its steps."""
        times, feats = self.pipeline.steps(events)
        return self._prediction(times, self.logits(feats), self._rois(feats))

    def stream(self, context_steps: int = 100, lookahead_steps: int = 5) -> ClassifierStream:
        """Start a live classifier; see :class:`ClassifierStream`."""
        return ClassifierStream(self, context_steps, lookahead_steps)

    def __repr__(self) -> str:
        p = self.pipeline
        return (
            f"Classifier({str(self.path)!r}: {self.method}, {p.kind} features every "
            f"{p.step_us / 1000:g} ms, filters {'on' if p.filters else 'off'}, "
            f"{p.width} x {p.height})"
        )


class ClassifierStream:
    """Live classification packet by packet.

    ``push(packet)`` filters the packet, completes steps as the stream's clock passes their end
    (also when the filters removed every event) and returns the steps it *decided*. Step i is
    decided once `lookahead_steps` later steps exist, by the BiLSTM over its own window: the
    `context_steps` steps ending `lookahead_steps` after it (fewer at the start; at
    ``finish()``, windows end at the last step). The window depends only on i, never on how the
    stream was cut into packets, so the labels do not either. ``latencies`` counts, per call that
    decided steps, the seconds from the call to the decision (a
    :class:`dmt22.run.latency.Latencies` histogram: flat memory however long the stream).

    A quiet stretch (a pause between packets or inside one, an ``advance`` far ahead) is
    crossed in advances of at most ``GAP_STEPS`` steps, each decided before the next, so a
    10-minute pause costs the memory of a few steps, not of the 20,000 steps it holds; the
    steps and labels are those of one call.
    """

    def __init__(self, classifier: Classifier, context_steps: int, lookahead_steps: int) -> None:
        context_steps = _args.whole(context_steps, "context_steps", "u32", maximum=MAX_PAUSE_STEPS)
        lookahead_steps = _args.whole(lookahead_steps, "lookahead_steps", "u32")
        if context_steps < 1 or lookahead_steps < 0 or lookahead_steps >= context_steps:
            raise Dmt22Error(
                "need context_steps >= 1 and 0 <= lookahead_steps < context_steps, got "
                f"{context_steps} and {lookahead_steps}"
            )
        self.classifier = classifier
        self.context_steps, self.lookahead_steps = context_steps, lookahead_steps
        self._pipe: PipelineStream = classifier.pipeline.stream()
        shape = classifier.pipeline.feature_shape
        self._feats = np.zeros((0, *shape), np.float32)
        self._times = np.zeros(0, np.int64)
        self._rois = classifier._rois(np.zeros((0, *shape), np.float32))
        self._offset = 0  # step index of _feats[0]
        self._decided = 0  # steps decided so far
        self._clock: int | None = None  # the last raw event's time, or a later advance (us)
        self.latencies = Latencies()
        #: asked between the advances that cross a pause: True raises Stopped (a live run's
        #: deadline or stop request, honoured inside a long pause)
        self.stop: Callable[[], bool] | None = None

    @property
    def steps_seen(self) -> int:
        """Steps completed so far."""
        return self._offset + len(self._times)

    @property
    def events_in(self) -> int:
        """Raw events pushed."""
        return self._pipe.events_in

    @property
    def events_kept(self) -> int:
        """Events the filters kept."""
        return self._pipe.events_kept

    def _add(self, times: npt.NDArray[np.int64], feats: npt.NDArray[Any]) -> None:
        if len(times):
            x = self.classifier.pipeline.normalise(feats)
            self._feats = np.concatenate([self._feats, x])
            self._times = np.concatenate([self._times, times])
            rois = self.classifier._rois(feats)
            if self._rois is not None and rois is not None:
                self._rois = np.concatenate([self._rois, rois])

    def _decide(self, upto: int) -> Prediction:
        """Decide steps [decided, upto), each by its own window (see the class docs)."""
        clf = self.classifier
        total, d = self.steps_seen, self._decided
        if upto <= d:
            none = None if self._rois is None else self._rois[:0]
            return clf._prediction(np.zeros(0, np.int64), np.zeros((0, len(clf.classes))), none)
        steps = np.arange(d, upto)
        ends = np.minimum(steps + 1 + self.lookahead_steps, total)
        starts = np.maximum(0, ends - self.context_steps)
        logits = np.zeros((len(steps), len(clf.classes)), np.float32)
        windows: dict[tuple[int, int], list[int]] = {}
        for r, key in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
            windows.setdefault(key, []).append(r)
        full = [k for k in windows if k[1] - k[0] == self.context_steps]
        # distinct full-length windows run together in batches of up to 64 and BATCH_BYTES
        # (TBR frames of 240 x 180 over 100 steps are 17 MB a window); shorter ones one by one
        window_bytes = self.context_steps * int(np.prod(clf.pipeline.feature_shape)) * 4
        per = max(1, min(64, BATCH_BYTES // max(1, window_bytes)))
        batches = [full[i : i + per] for i in range(0, len(full), per)]
        batches += [[k] for k in windows if k[1] - k[0] != self.context_steps]
        for batch in batches:
            x = np.stack([self._feats[a - self._offset : e - self._offset] for a, e in batch])
            out = clf._run(x)
            for b, key in enumerate(batch):
                rows = windows[key]
                logits[rows] = out[b, steps[rows] - key[0]]
        times = self._times[d - self._offset : upto - self._offset]
        rois = None if self._rois is None else self._rois[d - self._offset : upto - self._offset]
        self._decided = upto
        # later windows start after decided - context_steps: drop what is older
        keep = max(0, self._decided - self.context_steps) - self._offset
        if keep > 0:
            self._feats, self._times = self._feats[keep:], self._times[keep:]
            if self._rois is not None:
                self._rois = self._rois[keep:]
            self._offset += keep
        return clf._prediction(times.copy(), logits, None if rois is None else rois.copy())

    def _ready(self) -> int:
        """Return the steps that can be decided now: all but the last `lookahead_steps`."""
        return max(self._decided, self.steps_seen - self.lookahead_steps)

    def _gap_us(self) -> int:
        return GAP_STEPS * self.classifier.pipeline.step_us

    def _cross(self, t_us: int, parts: list[Prediction]) -> None:
        """Advance the clock to `t_us` in steps of at most ``GAP_STEPS``, deciding as it goes.

        A pause of more than ``MAX_PAUSE_STEPS`` steps is a LimitError before its first step
        (its decisions would be held until the call returns); ``stop`` (when set) is asked
        between advances, and True ends the crossing with :class:`Stopped`.
        """
        gap = self._gap_us()
        if self._clock is not None and t_us - self._clock > gap:
            steps = (t_us - self._clock) // self.classifier.pipeline.step_us
            if steps > MAX_PAUSE_STEPS:
                raise LimitError(
                    f"a pause of {steps} steps of {self.classifier.pipeline.step_us} us before "
                    f"the event at {t_us} us: {steps} steps is over the limit of "
                    f"{MAX_PAUSE_STEPS} steps a live classifier crosses; cut the recording at "
                    "the pause (or start a new stream after it)",
                    what="pause",
                    size=steps,
                    limit=MAX_PAUSE_STEPS,
                )
        while self._clock is not None and t_us - self._clock > gap:
            if self.stop is not None and self.stop():
                raise Stopped("stopped while crossing a pause")
            self._clock += gap
            self._add(*self._pipe.advance(self._clock))
            parts.append(self._decide(self._ready()))

    def _one_latency(self, before: int, started: float) -> None:
        """Count one latency for this call (from `started`) if it decided any step."""
        if self._decided > before:
            self.latencies.add(time.perf_counter() - started)

    def _joined(self, parts: list[Prediction]) -> Prediction:
        if not parts:
            clf = self.classifier
            return clf._prediction(np.zeros(0, np.int64), np.zeros((0, len(clf.classes))))
        return parts[0] if len(parts) == 1 else Prediction.join(parts)

    def push(self, packet: EventsLike) -> Prediction:
        """Add the next raw packet; return the steps it decided (possibly none)."""
        started, before = time.perf_counter(), self._decided
        p = self.classifier.pipeline
        ev = Events.from_any(packet, p.width, p.height)
        # cut at quiet stretches longer than the gap (times are checked by the core's push); a
        # packet that spans less than the gap has none (a live packet: no pass over its times)
        gap = self._gap_us()
        cuts: list[int] = (
            (np.flatnonzero(np.diff(ev.t) > gap) + 1).tolist()
            if len(ev) > 1 and int(ev.t[-1]) - int(ev.t[0]) > gap
            else []
        )
        parts: list[Prediction] = []
        for a, b in zip([0, *cuts], [*cuts, len(ev)], strict=True):
            piece = ev[a:b] if len(cuts) else ev
            if len(piece):
                self._cross(int(piece.t[0]), parts)
            self._add(*self._pipe.push(piece))
            if len(piece):
                last = int(piece.t[-1])
                self._clock = last if self._clock is None else max(self._clock, last)
            parts.append(self._decide(self._ready()))
        self._one_latency(before, started)
        return self._joined(parts)

    def advance(self, t_us: int) -> Prediction:
        """Mark the sensor quiet up to `t_us`: complete and decide the steps that ended."""
        t_us = _args.whole(t_us, "t_us", "i64")
        started, before = time.perf_counter(), self._decided
        parts: list[Prediction] = []
        self._cross(t_us, parts)
        self._add(*self._pipe.advance(t_us))
        if self._clock is not None:
            self._clock = max(self._clock, t_us)
        parts.append(self._decide(self._ready()))
        self._one_latency(before, started)
        return self._joined(parts)

    def finish(self) -> Prediction:
        """End of stream: complete the last step and decide every remaining step."""
        started, before = time.perf_counter(), self._decided
        self._add(*self._pipe.finish())
        pred = self._decide(self.steps_seen)
        self._one_latency(before, started)
        return pred
