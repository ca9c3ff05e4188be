"""TBR frames split by time across threads, and written straight into numpy's arrays.

A push splits across threads only from 2^19 events per piece; the hidden knob
``_set_min_events_per_thread`` lowers that for one accumulator, so these small streams are cut
into pieces of whole frames on real threads. Every result is compared with the slow reference of
tests/reference_features.py, chunked and whole, and a bad event in any piece must give the error
and the unchanged accumulator of a one-thread push.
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
from reference_features import reference_tbr
from strategies import feature_streams as streams


def _split_acc(events: dmt22.Events, dt: int, bits: int) -> _core.TbrAccumulator:
    return split_everywhere(
        _core.TbrAccumulator(events.width, events.height, dt_bin_us=dt, bits=bits)
    )


@settings(max_examples=100, deadline=None)
@given(
    events=streams(),
    bits=st.integers(1, 8),
    dt=st.sampled_from([500, 3750]),
    threads=st.integers(2, 4),
    cuts=st.lists(st.integers(0, 300), max_size=4),
)
def test_threaded_chunked_pushes_equal_the_reference(
    events: dmt22.Events, bits: int, dt: int, threads: int, cuts: list[int]
) -> None:
    ref_t, ref_f = reference_tbr(
        events.x, events.y, events.t, events.width, events.height, dt, bits
    )
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    acc = _split_acc(events, dt, bits)
    times, frames = [], []
    for k, (a, b) in enumerate(itertools.pairwise(bounds)):
        last = k == len(bounds) - 2
        t, f = acc.push(events[a:b], finish=last, threads=threads)
        times.append(t)
        frames.append(f)
    if len(bounds) < 2:  # no events: nothing was pushed
        times.append(acc.finish()[0])
    assert np.concatenate(times).tolist() == ref_t
    flat = np.concatenate(frames) if frames else np.zeros(0, np.uint8)
    np.testing.assert_array_equal(flat.reshape(-1, events.height, events.width), ref_f)


def _long_stream(n: int = 300_000) -> dmt22.Events:
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.integers(0, 3, n)).astype(np.int64)
    return dmt22.Events(rng.integers(0, 240, n), rng.integers(0, 180, n), t, rng.random(n) < 0.5)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_whole_call_is_the_same_on_any_number_of_threads(threads: int) -> None:
    events = _long_stream()
    one = dmt22.features.tbr(events, threads=1)
    acc = _split_acc(events, 3750, 8)
    t, f = acc.push(events, finish=True, threads=threads)
    np.testing.assert_array_equal(t, one[0])
    np.testing.assert_array_equal(f.reshape(one[1].shape), one[1])


@pytest.mark.parametrize(
    ("where", "column", "value"),
    [
        (250_000, "x", 240),  # off the sensor, in a later piece
        (90_000, "y", 180),  # in the first piece
        (200_000, "t", -1),  # earlier than the event before it
        (299_999, "t", -1),  # the open frame's last event
    ],
)
def test_a_bad_event_in_any_piece_fails_as_on_one_thread_and_changes_nothing(
    where: int, column: str, value: int
) -> None:
    events = _long_stream()
    cols = {c: getattr(events, c).copy() for c in "xytp"}
    cols[column][where] = value if column != "t" else cols["t"][where - 1] - 1
    bad = dmt22.Events._trusted(cols["x"], cols["y"], cols["t"], cols["p"], 240, 180)
    whole = dmt22.features.tbr(events)
    errors = []
    for threads in (1, 2, 3):
        acc = _split_acc(events, 3750, 8)
        t0, f0 = acc.push(events[:1000])
        with pytest.raises(dmt22.errors.BadEventsError) as e:
            acc.push(bad[1000:], threads=threads)
        errors.append(str(e.value))
        # unchanged: the good rest gives the frames of one whole call
        t1, f1 = acc.push(events[1000:], finish=True, threads=threads)
        np.testing.assert_array_equal(np.concatenate([t0, t1]), whole[0])
        np.testing.assert_array_equal(np.concatenate([f0, f1]).reshape(whole[1].shape), whole[1])
    assert errors[0] == errors[1] == errors[2]
    assert str(where - 1000) in errors[0]


def test_a_push_writes_exactly_the_frames_it_completes() -> None:
    """The output is allocated once at its final size: no frame is added or lost at a cut."""
    events = _long_stream()
    acc = _core.TbrAccumulator(240, 180)
    t1, f1 = acc.push(events[:150_000])
    t2, f2 = acc.push(events[150_000:], finish=True)
    assert f1.size == len(t1) * 240 * 180
    assert f2.size == len(t2) * 240 * 180
    whole = dmt22.features.tbr(events)
    np.testing.assert_array_equal(np.concatenate([t1, t2]), whole[0])
    np.testing.assert_array_equal(np.concatenate([f1, f2]).reshape(whole[1].shape), whole[1])
