"""The core's pipeline stream against the composition it replaced, call by call.

``dmt22.features.PipelineStream`` runs the filters, the features and the crop in one core call
(``dmt22._core.PipelineStream``). The oracle here is the Python composition it replaced: a
``FilterChain`` push, the kept events back in numpy, a ``RoiAccumulator`` or ``TbrAccumulator``
started at the first raw event, ``advance`` to the packet's last raw event, and
``crop_frames`` on the full frames. Every call (push, advance, finish) must return the same
steps, and the counts must agree, for random streams, packet splits and quiet stretches.
"""

from __future__ import annotations

import itertools
from typing import Any

import dmt22
import numpy as np
import pytest
from dmt22 import _core
from dmt22.errors import LimitError
from dmt22.events import Events, EventsLike
from dmt22.features.accumulators import RoiAccumulator, TbrAccumulator, crop_frames
from dmt22.features.pipeline import Pipeline
from dmt22.filters.chain import FilterChain
from hypothesis import given, settings
from hypothesis import strategies as st

W, H = 24, 18


class OldStream:
    """The Python composition that ``PipelineStream`` was before the core stream."""

    def __init__(self, pipeline: Pipeline) -> None:
        self.pipeline = p = pipeline
        self._chain = FilterChain(p.width, p.height, **p.filters) if p.filters is not None else None
        self._acc: RoiAccumulator | TbrAccumulator | None = None
        self._t0: int | None = None
        self._last: int | None = None
        self.events_in = 0
        self.events_kept = 0

    def _empty(self) -> tuple[Any, Any]:
        p = self.pipeline
        dtype = np.float32 if p.kind == "roi" else np.uint8
        return np.zeros(0, np.int64), np.zeros((0, *p.feature_shape), dtype)

    def _start(self, t0: int) -> RoiAccumulator | TbrAccumulator:
        p = self.pipeline
        acc: RoiAccumulator | TbrAccumulator
        if p.kind == "roi":
            acc = RoiAccumulator(
                p.width,
                p.height,
                step_us=p.step_us,
                t0_us=t0,
                edge=p.roi_edge,
                min_events=p.roi_min_events,
            )
        else:
            acc = TbrAccumulator(
                p.width, p.height, dt_bin_us=p.step_us // p.tbr_bits, bits=p.tbr_bits, t0_us=t0
            )
        acc.advance(t0)
        self._t0 = t0
        return acc

    def _out(self, parts: list[tuple[Any, Any]]) -> tuple[Any, Any]:
        times = np.concatenate([a for a, _ in parts])
        feats = np.concatenate([b for _, b in parts])
        crop = self.pipeline.tbr_crop
        if self.pipeline.kind == "tbr" and crop is not None:
            feats = crop_frames(feats, crop)
        return times, feats

    def push(self, packet: EventsLike) -> tuple[Any, Any]:
        p = self.pipeline
        ev = Events.from_any(packet, p.width, p.height)
        if len(ev) == 0:
            return self._empty()
        if self._acc is None:
            self._acc = self._start(int(ev.t[0]))
        kept = self._chain.push(ev) if self._chain is not None else ev
        parts = [self._acc.push(kept), self._acc.advance(int(ev.t[-1]))]
        self.events_in += len(ev)
        self.events_kept += len(kept)
        self._last = int(ev.t[-1])
        return self._out(parts)

    def advance(self, t_us: int) -> tuple[Any, Any]:
        if self._acc is None:
            return self._empty()
        self._last = t_us if self._last is None else max(self._last, t_us)
        return self._out([self._acc.advance(int(t_us))])

    def finish(self) -> tuple[Any, Any]:
        if self._acc is None or self._t0 is None or self._last is None:
            return self._empty()
        step = self.pipeline.step_us
        end = self._t0 + ((self._last - self._t0) // step + 1) * step
        return self._out([self._acc.advance(end)])


@st.composite
def streams(draw: st.DrawFn) -> dmt22.Events:
    """Events on a small sensor: bursts of equal times, busy stretches and gaps of many steps."""
    n = draw(st.integers(0, 400))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    gaps = rng.choice([0, 1, 5, 40, 400, 9_000], size=n, p=[0.3, 0.2, 0.2, 0.2, 0.08, 0.02])
    t = draw(st.integers(0, 10**9)) + np.cumsum(gaps)
    x = rng.integers(0, W, n)
    y = rng.integers(0, H, n)
    # a busy patch, so the ROI finds edges
    patch = rng.random(n) < 0.5
    x[patch] = rng.integers(8, 14, int(patch.sum()))
    y[patch] = rng.integers(5, 10, int(patch.sum()))
    p = rng.random(n) < 0.5
    return dmt22.Events(x, y, t, p, W, H)


FILTERS = st.sampled_from(
    [
        None,
        {"subsample": 2, "dt_ba_us": 800, "hot_pixel": False},
        {"subsample": 1, "dt_ba_us": 2_000, "hot_pixel": False},
        {"subsample": 2, "first_event": False, "polarity": True, "dt_pol_us": 2_000},
        {"method": "baf", "dt_us": 500},
        {"method": "dwf"},
    ]
)
CROPS = st.sampled_from([None, (W, H), (20, 14), (31, 27), (9, 25), (1, 1), (25, 17)])


@st.composite
def pipelines(draw: st.DrawFn) -> Pipeline:
    kind = draw(st.sampled_from(["roi", "tbr"]))
    bits = draw(st.sampled_from([1, 4, 8]))
    step = draw(st.sampled_from([800, 2_000, 3_000]))
    return Pipeline(
        kind,
        W,
        H,
        filters=draw(FILTERS),
        step_us=step,
        roi_edge=draw(st.integers(1, 3)),
        roi_min_events=draw(st.integers(1, 8)),
        tbr_bits=bits,
        tbr_crop=draw(CROPS),
    )


def _same(got: tuple[Any, Any], want: tuple[Any, Any], what: str) -> None:
    assert got[0].dtype == np.int64, what
    assert got[1].dtype == want[1].dtype, what
    assert got[1].shape == want[1].shape, what
    np.testing.assert_array_equal(got[0], want[0], err_msg=what)
    np.testing.assert_array_equal(got[1], want[1], err_msg=what)


@settings(max_examples=400, deadline=None)
@given(
    pipe=pipelines(),
    events=streams(),
    cuts=st.lists(st.integers(0, 400), max_size=10),
    quiet=st.lists(st.integers(-3_000, 20_000), max_size=10),
)
def test_each_call_equals_the_old_composition(
    pipe: Pipeline, events: dmt22.Events, cuts: list[int], quiet: list[int]
) -> None:
    new, old = pipe.stream(), OldStream(pipe)
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    _same(new.advance(5), old.advance(5), "advance before any packet")
    for k, (a, b) in enumerate(itertools.pairwise(bounds)):
        packet = events[a:b]
        _same(new.push(packet), old.push(packet), f"push {a}:{b}")
        # a quiet stretch before the next packet (a quiet sensor), or a time already passed
        if k < len(quiet) and b < len(events):
            t = int(events.t[b - 1]) + quiet[k]
            t = min(t, int(events.t[b]))
            _same(new.advance(t), old.advance(t), f"advance to {t}")
        _same(new.push(events[b:b]), old.push(events[b:b]), "an empty packet")
        assert (new.events_in, new.events_kept) == (old.events_in, old.events_kept)
        assert new.t0_us == old._t0
    _same(new.finish(), old.finish(), "finish")
    _same(new.finish(), old.finish(), "finish again")
    assert (new.events_in, new.events_kept) == (old.events_in, old.events_kept)


@settings(max_examples=100, deadline=None)
@given(pipe=pipelines(), events=streams(), cuts=st.lists(st.integers(0, 400), max_size=6))
def test_any_split_equals_the_whole_and_any_threads(
    pipe: Pipeline, events: dmt22.Events, cuts: list[int]
) -> None:
    times, feats = pipe.steps(events)
    stream = pipe.stream()
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    parts = [stream.push(events[a:b]) for a, b in itertools.pairwise(bounds)]
    parts.append(stream.finish())
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), times)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), feats)
    # the core stream split across threads from one event per piece
    threaded = pipe.stream()
    threaded._core._set_min_events_per_thread(1)
    a = threaded._core.push(events, threads=3)
    b = threaded._core.finish()
    np.testing.assert_array_equal(np.concatenate([a[0], b[0]]), times)
    np.testing.assert_array_equal(np.concatenate([a[1], b[1]]).reshape(feats.shape), feats)


def test_a_long_gap_is_a_limit_error_and_changes_nothing() -> None:
    pipe = Pipeline("tbr", W, H, tbr_crop=(227, 227))
    core = _core.PipelineStream(W, H, kind="tbr", tbr_crop=(227, 227), max_bytes=1 << 20)
    stream = pipe.stream()
    stream._core = core
    x = np.array([1, 2, 3], np.uint16)
    first = dmt22.Events(x, x, np.array([0, 10, 20]), np.ones(3, bool), W, H)
    stream.push(first)
    gap = dmt22.Events(x[:1], x[:1], np.array([3_600_000_000]), np.ones(1, bool), W, H)
    with pytest.raises(LimitError):
        stream.push(gap)
    with pytest.raises(LimitError):
        stream.advance(3_600_000_000)
    assert (stream.events_in, stream.t0_us) == (3, 0)
    times, frames = stream.finish()
    assert times.tolist() == [0]
    assert frames.shape == (1, 227, 227)


def test_bad_input_is_refused_by_the_core() -> None:
    with pytest.raises(ValueError, match="tbr_bits"):
        _core.PipelineStream(W, H, kind="tbr", step_us=30_000, tbr_bits=7)
    with pytest.raises(ValueError, match="kind"):
        _core.PipelineStream(W, H, kind="frames")
    with pytest.raises(TypeError, match="FilterChain"):
        _core.PipelineStream(W, H, kind="roi", filters=object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="sensor"):
        _core.PipelineStream(W, H, kind="roi", filters=_core.FilterChain(W + 1, H))
    stream = Pipeline("roi", W, H).stream()
    x = np.array([1, W], np.uint16)
    bad = dmt22.Events._trusted(x, x, np.array([0, 1]), np.ones(2, bool), W, H)
    with pytest.raises(dmt22.errors.BadEventsError):
        stream.push(bad)
    assert (stream.events_in, stream.t0_us) == (0, None)
