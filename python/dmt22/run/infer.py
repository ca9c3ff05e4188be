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
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _schema as schema
from dmt22.errors import BadModelError
from dmt22.events import EventsLike
from dmt22.features.pipeline import Pipeline, PipelineStream
from dmt22.labels import Segment, segments_of
from dmt22.run.builtin import resolve

#: Version of the model metadata layout this dmt22 reads and writes.
MODEL_FORMAT = 1
INPUT, OUTPUT = "features", "logits"


def _softmax(logits: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    z = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(z)
    out: npt.NDArray[np.float32] = (e / e.sum(axis=-1, keepdims=True)).astype(np.float32)
    return out


@dataclass(frozen=True)
class Prediction:
    """Per-step results: start times (us), class indices and probabilities (steps, classes)."""

    times: npt.NDArray[np.int64]
    labels: npt.NDArray[np.int64]
    probabilities: npt.NDArray[np.float32]
    classes: tuple[str, ...]
    step_us: int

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
            raise ValueError("nothing to join")
        return Prediction(
            np.concatenate([p.times for p in parts]),
            np.concatenate([p.labels for p in parts]),
            np.concatenate([p.probabilities for p in parts]),
            parts[0].classes,
            parts[0].step_us,
        )


class Classifier:
    """An exported dmt22 model with its preprocessing.

    Parameters
    ----------
    path : path-like or str
        ONNX file written by ``dmt22 export``, or a built-in model: ``"builtin:rn-roi"``
        (:mod:`dmt22.run.builtin`).
    threads : int
        onnxruntime intra-op threads (default 1: lowest latency for one stream).

    Notes
    -----
    Raises ValueError naming what does not match when the file is not a dmt22 model, has
    another metadata version, or its input / output shapes disagree with its metadata.
    """

    def __init__(self, path: str | os.PathLike[str], *, threads: int = 1) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise ImportError("inference needs onnxruntime: pip install 'dmt22[onnx]'") from None
        self.path = resolve(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such model file")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            self._sess = ort.InferenceSession(
                str(self.path), opts, providers=["CPUExecutionProvider"]
            )
        except Exception as e:  # onnxruntime raises its own exception types
            raise BadModelError(f"{self.path}: not a readable ONNX model ({e})") from None
        meta = self._sess.get_modelmeta().custom_metadata_map
        self.metadata = self._check_metadata(meta)
        self.pipeline = Pipeline.from_dict(self.metadata["pipeline"])
        self.classes: tuple[str, ...] = tuple(self.metadata["classes"])
        self.method: str = self.metadata.get("method", "?")
        self._check_shapes()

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
        """Run the network on raw (not normalised) features of consecutive steps."""
        x = self.pipeline.normalise(features)
        if len(x) == 0:
            return np.zeros((0, len(self.classes)), np.float32)
        out: npt.NDArray[np.float32] = self._sess.run([OUTPUT], {INPUT: x[None]})[0][0]
        return out

    def _prediction(self, times: npt.NDArray[np.int64], logits: Any) -> Prediction:
        probs = _softmax(np.asarray(logits, np.float32).reshape(len(times), len(self.classes)))
        return Prediction(
            times, probs.argmax(-1).astype(np.int64), probs, self.classes, self.pipeline.step_us
        )

    def predict(self, events: EventsLike) -> Prediction:
        """Classify a whole recording: filters, features and the BiLSTM over all its steps."""
        times, feats = self.pipeline.steps(events)
        return self._prediction(times, self.logits(feats))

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
    stream was cut into packets, so the labels do not either. ``latencies_s`` holds, per push
    that decided steps, the seconds from the call to the decision.
    """

    def __init__(self, classifier: Classifier, context_steps: int, lookahead_steps: int) -> None:
        if context_steps < 1 or lookahead_steps < 0 or lookahead_steps >= context_steps:
            raise ValueError(
                "need context_steps >= 1 and 0 <= lookahead_steps < context_steps, got "
                f"{context_steps} and {lookahead_steps}"
            )
        self.classifier = classifier
        self.context_steps, self.lookahead_steps = context_steps, lookahead_steps
        self._pipe: PipelineStream = classifier.pipeline.stream()
        shape = classifier.pipeline.feature_shape
        self._feats = np.zeros((0, *shape), np.float32)
        self._times = np.zeros(0, np.int64)
        self._offset = 0  # step index of _feats[0]
        self._decided = 0  # steps decided so far
        self.latencies_s: list[float] = []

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

    def _decide(self, upto: int, started: float) -> Prediction:
        """Decide steps [decided, upto), each by its own window (see the class docs)."""
        clf = self.classifier
        total, d = self.steps_seen, self._decided
        if upto <= d:
            return clf._prediction(np.zeros(0, np.int64), np.zeros((0, len(clf.classes))))
        steps = np.arange(d, upto)
        ends = np.minimum(steps + 1 + self.lookahead_steps, total)
        starts = np.maximum(0, ends - self.context_steps)
        logits = np.zeros((len(steps), len(clf.classes)), np.float32)
        windows: dict[tuple[int, int], list[int]] = {}
        for r, key in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
            windows.setdefault(key, []).append(r)
        full = [k for k in windows if k[1] - k[0] == self.context_steps]
        # distinct full-length windows run together as one batch; shorter ones one by one
        batches = [full[i : i + 64] for i in range(0, len(full), 64)]
        batches += [[k] for k in windows if k[1] - k[0] != self.context_steps]
        for batch in batches:
            x = np.stack([self._feats[a - self._offset : e - self._offset] for a, e in batch])
            out = clf._sess.run([OUTPUT], {INPUT: x})[0]
            for b, key in enumerate(batch):
                rows = windows[key]
                logits[rows] = out[b, steps[rows] - key[0]]
        times = self._times[d - self._offset : upto - self._offset]
        self._decided = upto
        # later windows start after decided - context_steps: drop what is older
        keep = max(0, self._decided - self.context_steps) - self._offset
        if keep > 0:
            self._feats, self._times = self._feats[keep:], self._times[keep:]
            self._offset += keep
        pred = clf._prediction(times.copy(), logits)
        self.latencies_s.append(time.perf_counter() - started)
        return pred

    def push(self, packet: EventsLike) -> Prediction:
        """Add the next raw packet; return the steps it decided (possibly none)."""
        started = time.perf_counter()
        self._add(*self._pipe.push(packet))
        return self._decide(max(self._decided, self.steps_seen - self.lookahead_steps), started)

    def advance(self, t_us: int) -> Prediction:
        """Mark the sensor quiet up to `t_us`: complete and decide the steps that ended."""
        started = time.perf_counter()
        self._add(*self._pipe.advance(t_us))
        return self._decide(max(self._decided, self.steps_seen - self.lookahead_steps), started)

    def finish(self) -> Prediction:
        """End of stream: complete the last step and decide every remaining step."""
        started = time.perf_counter()
        self._add(*self._pipe.finish())
        return self._decide(self.steps_seen, started)
