"""ROI features split by time across threads.

A push splits across threads only from 2^19 events per piece; the hidden knob
``_set_min_events_per_thread`` lowers that for one accumulator, so these small streams are cut
at window starts into pieces on real threads. A window without an ROI keeps the previous
centre, so a later piece's leading empty windows must take the centre the pieces before it
left: every result is compared with the slow reference of tests/reference_features.py, chunked
and whole, and a bad event in any piece must give the error and the unchanged accumulator of a
one-thread push.
"""

from __future__ import annotations

import itertools

import dmt22
import numpy as np
import pytest
from dmt22 import _core
from helpers import split_everywhere
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_features import reference_roi
from strategies import ROI_OPTIONS
from strategies import feature_streams as streams


def _split_acc(events: dmt22.Events, dt: int, edge: int, min_events: int) -> _core.RoiAccumulator:
    options = {"step_us": dt, "edge": edge, "min_events": min_events}
    return split_everywhere(_core.RoiAccumulator(events.width, events.height, **options))


@settings(max_examples=150, deadline=None)
@given(
    events=streams(),
    **ROI_OPTIONS,
    threads=st.integers(2, 4),
    cuts=st.lists(st.integers(0, 300), max_size=4),
)
def test_threaded_chunked_pushes_equal_the_reference(
    events: dmt22.Events, min_events: int, edge: int, dt: int, threads: int, cuts: list[int]
) -> None:
    ref_t, ref_f = reference_roi(
        events.x, events.y, events.t, events.width, events.height, dt, None, edge, min_events
    )
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    acc = _split_acc(events, dt, edge, min_events)
    times, feats = [], []
    for a, b in itertools.pairwise(bounds):
        t, f = acc.push(events[a:b], threads=threads)
        times.append(t)
        feats.append(f)
    t, f = acc.finish()
    times.append(t)
    feats.append(f)
    assert np.concatenate(times).tolist() == ref_t
    np.testing.assert_allclose(np.concatenate(feats).reshape(-1, 4), ref_f, rtol=1e-6, atol=1e-4)


def _long_stream(n: int = 300_000) -> dmt22.Events:
    """A hand that comes and goes: windows with and without an ROI at every cut."""
    rng = np.random.default_rng(11)
    t = np.cumsum(rng.integers(0, 6, n)).astype(np.int64)
    hand = (t // 90_000) % 3 != 0
    x = np.where(hand, rng.integers(100, 140, n), rng.integers(0, 240, n))
    y = np.where(hand, rng.integers(60, 100, n), rng.integers(0, 180, n))
    keep = hand | (rng.random(n) < 0.002)  # few background events: windows without an ROI
    return dmt22.Events(x[keep], y[keep], t[keep], rng.random(int(keep.sum())) < 0.5)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_whole_call_is_the_same_on_any_number_of_threads(threads: int) -> None:
    events = _long_stream()
    one = dmt22.features.roi(events, threads=1)
    assert (one[1][:, 2] == 0).any()  # windows without an ROI
    assert (one[1][:, 2] > 0).any()
    acc = _split_acc(events, 30_000, 2, 50)
    t, f = acc.push(events, threads=threads)
    t2, f2 = acc.finish()
    np.testing.assert_array_equal(np.concatenate([t, t2]), one[0])
    np.testing.assert_array_equal(np.concatenate([f, f2]).reshape(-1, 4), one[1])
    assert dmt22.features.roi(events, threads=None)[1].tobytes() == one[1].tobytes()


@pytest.mark.parametrize(
    ("where", "column", "value"),
    [
        (150_000, "x", 240),  # off the sensor, in a later piece
        (40_000, "y", 180),  # in the first piece
        (120_000, "t", -1),  # earlier than the event before it
    ],
)
def test_a_bad_event_in_any_piece_fails_as_on_one_thread_and_changes_nothing(
    where: int, column: str, value: int
) -> None:
    events = _long_stream()
    where = min(where, len(events) - 1)
    cols = {c: getattr(events, c).copy() for c in "xytp"}
    cols[column][where] = value if column != "t" else cols["t"][where - 1] - 1
    bad = dmt22.Events._trusted(cols["x"], cols["y"], cols["t"], cols["p"], 240, 180)
    whole = dmt22.features.roi(events, threads=1)
    errors = []
    for threads in (1, 2, 3):
        acc = _split_acc(events, 30_000, 2, 50)
        t0, f0 = acc.push(events[:1000])
        with pytest.raises(dmt22.errors.BadEventsError) as e:
            acc.push(bad[1000:], threads=threads)
        errors.append(str(e.value))
        # unchanged: the good rest gives the steps of one whole call
        t1, f1 = acc.push(events[1000:], threads=threads)
        t2, f2 = acc.finish()
        np.testing.assert_array_equal(np.concatenate([t0, t1, t2]), whole[0])
        np.testing.assert_array_equal(np.concatenate([f0, f1, f2]).reshape(-1, 4), whole[1])
    assert errors[0] == errors[1] == errors[2]
    assert str(where - 1000) in errors[0]
