"""The live counters, the live loop and the classifier stream's windows, by their definitions.

No model and no network: the stream runs on a stand-in pipeline and session that report which
window decided each step, and the loop on a scripted source. What the tests expect is computed
here from the inputs (the window rule of :class:`dmt22.run.infer.ClassifierStream`'s docs, the
changes of a label sequence), never read back from the objects under test.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from dmt22.events import Events
from dmt22.labels import CLASSES
from dmt22.run import live
from dmt22.run.infer import INPUT, OUTPUT, Classifier, ClassifierStream, Prediction
from helpers import socketless_queue

STEP = 30_000

# ---------------------------------------------------------------- the bounded queue


def test_the_queue_counts_the_sizes_of_what_it_drops() -> None:
    q = socketless_queue(limit=100, max_events=10)
    q._put(("a", 4))
    q._put(("b", 5))
    q._put(("c", 3))  # 12 > 10: "a" (4 events) goes
    c = q.counts()
    assert (c["overflow"], c["overflow_events"]) == (1, 4)
    q._put(("d", 9))  # 8 + 9 > 10: "b" (5) goes, 3 + 9 > 10: "c" (3) goes
    c = q.counts()
    assert (c["overflow"], c["overflow_events"]) == (3, 12)
    with q._ready:
        assert q._take_all() == [("d", 9)]
    q._put(("e", 2))
    q._put(("f", 11))  # larger than the bound: "e" makes room in vain, then "f" goes itself
    c = q.counts()
    assert (c["overflow"], c["overflow_events"]) == (5, 12 + 2 + 11)
    with q._ready:
        assert q._take_all() == []
    q._put(("g", 10))  # exactly the bound: held
    with q._ready:
        assert q._take_all() == [("g", 10)]
    q._put(("h", 4))
    q._put(("i", 6))  # 4 + 6 is the bound: both held, nothing more dropped
    with q._ready:
        assert q._take_all() == [("h", 4), ("i", 6)]
    assert q.counts()["overflow"] == 5
    q.close()


def test_the_item_bound_drops_the_oldest_and_counts_their_events() -> None:
    q = socketless_queue(limit=2, max_events=1000)
    for tag, n in (("a", 7), ("b", 1), ("c", 2), ("d", 5)):
        q._put((tag, n))
    with q._ready:
        assert q._take_all() == [("c", 2), ("d", 5)]
    assert (q.counts()["overflow"], q.counts()["overflow_events"]) == (2, 8)
    q.close()


# ---------------------------------------------------------------- the classifier stream


class _Steps:
    """A pipeline stream whose packet of n events completes n steps; step k's features are
    (k, 0, 0, 0)."""

    def __init__(self) -> None:
        self.n = 0
        self.events_in = self.events_kept = 0

    def _emit(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        k = np.arange(self.n, self.n + n)
        self.n += n
        feats = np.zeros((n, 4), np.float32)
        feats[:, 0] = k
        return k * STEP, feats

    def push(self, packet: Events) -> tuple[np.ndarray, np.ndarray]:
        return self._emit(len(packet))

    def advance(self, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        return self._emit(max(0, t_us // STEP - self.n))

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        return self._emit(1)  # the last, incomplete step


class _Pipeline:
    width, height, step_us, feature_shape, kind, roi_frame = 240, 180, STEP, (4,), "roi", "sensor"

    def stream(self) -> _Steps:
        return _Steps()

    @staticmethod
    def normalise(x: Any) -> np.ndarray:
        return np.asarray(x, np.float32)


class _Session:
    """Logits that say which window decided a step: (first step, length, position, 0, 0)."""

    def run(self, names: list[str], feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        assert names == [OUTPUT]
        x = feeds[INPUT]
        out = np.zeros((*x.shape[:2], 5), np.float32)
        out[:, :, 0] = x[:, :1, 0]
        out[:, :, 1] = x.shape[1]
        out[:, :, 2] = np.arange(x.shape[1])
        # the window must be consecutive steps
        offsets = x[:, :, 0] - x[:, :1, 0]
        want = np.broadcast_to(np.arange(x.shape[1]), offsets.shape)
        np.testing.assert_array_equal(offsets, want)
        return [out]


def _classifier() -> Classifier:
    clf = object.__new__(Classifier)
    clf.pipeline = _Pipeline()  # type: ignore[assignment]
    clf.classes = CLASSES
    clf._sess = _Session()
    return clf


def _windows(pred: Prediction) -> list[tuple[int, int, int]]:
    """(step, window start, window length) of every step, read back from the logits."""
    logp = np.log(pred.probabilities.astype(np.float64))
    logits = logp - logp[:, 4:5]
    start, length, pos = (np.rint(logits[:, c]).astype(int) for c in range(3))
    steps = (pred.times // STEP).astype(int)
    np.testing.assert_array_equal(start + pos, steps)  # each step's own logits
    return list(zip(steps.tolist(), start.tolist(), length.tolist(), strict=True))


def _expected(step: int, total: int, context: int, lookahead: int) -> tuple[int, int, int]:
    # the docs: the `context` steps ending `lookahead` after the step (fewer at the start, and
    # at finish() ending at the last step)
    end = min(step + 1 + lookahead, total)
    start = max(0, end - context)
    return step, start, end - start


def _packet(n: int, first: int) -> Events:
    """n events 1 us apart from `first` us (no quiet stretch for the stream to cross)."""
    t = first + np.arange(n, dtype=np.int64)
    return Events(np.zeros(n, np.uint16), np.zeros(n, np.uint16), t, np.ones(n, bool), 240, 180)


@pytest.mark.parametrize(("context", "lookahead"), [(6, 2), (5, 0), (4, 3)])
def test_each_step_is_decided_by_its_own_window(context: int, lookahead: int) -> None:
    stream = ClassifierStream(_classifier(), context, lookahead)
    seen, decided = 0, 0
    got: list[tuple[int, int, int]] = []
    for n in (1, 3, 0, 7, 2, 5, 1):
        pred = stream.push(_packet(n, seen))
        seen += n
        # every step with `lookahead` successors is decided, by a window ending at step + 1 + L
        assert len(pred) == max(0, seen - lookahead) - decided
        got += _windows(pred)
        _assert_own_rois(pred)
        decided += len(pred)
    pred = stream.finish()
    seen += 1
    assert len(pred) == seen - decided
    tail = _windows(pred)
    _assert_own_rois(pred)
    assert [s for s, _, _ in got + tail] == list(range(seen))
    want = [_expected(s, s + 1 + lookahead, context, lookahead) for s, _, _ in got]
    want += [_expected(s, seen, context, lookahead) for s, _, _ in tail]
    assert got + tail == want
    # full windows hold exactly `context` steps
    assert any(length == context for _, _, length in got)


def _assert_own_rois(pred: Prediction) -> None:
    """Each decided step carries its own raw ROI (step k's features are (k, 0, 0, 0))."""
    assert pred.rois is not None
    steps = (pred.times // STEP).astype(np.float32)
    np.testing.assert_array_equal(pred.rois, np.stack([steps, 0 * steps, 0 * steps], 1))


def test_stream_bounds() -> None:
    with pytest.raises(ValueError, match="lookahead_steps < context_steps"):
        ClassifierStream(_classifier(), 3, 3)
    with pytest.raises(ValueError, match="context_steps >= 1"):
        ClassifierStream(_classifier(), 0, 0)
    ClassifierStream(_classifier(), 1, 0)


# ---------------------------------------------------------------- the live loop


def _pred(labels: list[int], first: int) -> Prediction:
    k = len(labels)
    probs = np.full((k, len(CLASSES)), 0.1, np.float32)
    probs[np.arange(k), labels] = 0.6
    times = (first + np.arange(k, dtype=np.int64)) * STEP
    return Prediction(times, np.array(labels, np.int64), probs, CLASSES, STEP)


class _ScriptedStream:
    def __init__(self, script: list[list[int]], final: list[int]) -> None:
        self.script, self.final, self.n = list(script), final, 0
        self.events_in, self.events_kept = 0, 0

    def _next(self, labels: list[int]) -> Prediction:
        pred = _pred(labels, self.n)
        self.n += len(labels)
        return pred

    def push(self, packet: Events) -> Prediction:
        self.events_in += len(packet)
        self.events_kept += len(packet) // 2
        return self._next(self.script.pop(0))

    def finish(self) -> Prediction:
        return self._next(self.final)


class _ScriptedClassifier:
    def __init__(self, stream: _ScriptedStream) -> None:
        self.pipeline = _Pipeline()
        self._stream = stream

    def stream(self, context_steps: int, lookahead_steps: int) -> _ScriptedStream:
        return self._stream


class _Source:
    width, height = 240, 180

    def __init__(self, sizes: list[int]) -> None:
        self.sizes, self.closed = sizes, False

    def packets(self, timeout_s: float) -> Iterator[tuple[Events, float] | None]:
        for n in self.sizes:
            ev = Events(np.zeros(n, int), np.zeros(n, int), np.arange(n), np.ones(n, int), 240, 180)
            yield ev, 0.0

    def counts(self) -> dict[str, int]:
        return {"lost": 2}

    def close(self) -> None:
        self.closed = True


def test_live_reports_each_change_of_label_once() -> None:
    script = [[4, 4, 3], [3, 3, 0], [], [0], [2, 4]]
    final = [4, 1]
    labels = [k for part in [*script, final] for k in part]
    # the changes, from the label sequence itself: a step whose label differs from the one before
    want = [(i * STEP, CLASSES[k]) for i, k in enumerate(labels) if i == 0 or k != labels[i - 1]]
    assert len(want) == 6  # Idle (4) carries over into the final flush: no change there
    seen: list[tuple[int, str]] = []
    source = _Source([10, 4, 0, 6, 8])
    summary = live.run(
        _ScriptedClassifier(_ScriptedStream(script, final)),  # type: ignore[arg-type]
        source,
        on_change=lambda t, name, latency: seen.append((t, name)),
        keep=True,
    )
    assert seen == want
    assert [(t, name) for t, name, _ in summary.changes] == want
    assert summary.steps == len(labels)
    assert summary.events_in == 28
    assert summary.events_kept == 5 + 2 + 0 + 3 + 4
    assert summary.counts == {"lost": 2}
    assert source.closed
    # a latency per packet that decided steps (not the empty one, not the final flush)
    assert summary.latencies.count == 4
    assert summary.label_changes == len(want)
    assert len(summary.predictions) == 5


def test_live_hands_every_step_to_on_decision_in_order() -> None:
    """Each decided step, numbered from 0, with its label, to the callback (in its own thread,
    while the switch interval is the one asked for); the interval is restored after the run."""
    import sys
    import threading

    script = [[4, 4, 3], [3, 3, 0], [], [0], [2, 4]]
    final = [4, 1]
    labels = [CLASSES[k] for part in [*script, final] for k in part]
    got: list[tuple[int, str, float, str]] = []
    before = sys.getswitchinterval()

    def take(d: Any) -> None:
        got.append((d.seq, d.label, sys.getswitchinterval(), threading.current_thread().name))

    summary = live.run(
        _ScriptedClassifier(_ScriptedStream(script, final)),  # type: ignore[arg-type]
        _Source([10, 4, 0, 6, 8]),
        on_decision=take,
        switch_interval_s=0.0005,
    )
    assert [(s, name) for s, name, _, _ in got] == list(enumerate(labels))
    assert {interval for _, _, interval, _ in got} == {min(before, 0.0005)}
    assert {thread for _, _, _, thread in got} != {threading.current_thread().name}
    assert sys.getswitchinterval() == before
    assert summary.published == [
        f"callback:take: sent {len(labels)} of {len(labels)}, dropped 0, failed 0"
    ]


def test_live_refuses_another_sensor() -> None:
    class Small(_Source):
        width, height = 128, 128

    with pytest.raises(ValueError, match="128 x 128"):
        live.run(_ScriptedClassifier(_ScriptedStream([], [])), Small([]))  # type: ignore[arg-type]
