"""The Rust chain against the pure-Python reference, event by event, on random streams."""

from __future__ import annotations

import os
from contextlib import nullcontext

import dmt22
import numpy as np
import pytest
from helpers import FILTER_KERNELS, forced_filter_kernel, random_stream
from hypothesis import given, settings
from reference import assert_stats_match, reference_filter
from strategies import chain_configs as configs
from strategies import chain_streams as streams


@settings(max_examples=600, deadline=None)
@given(events=streams(), config=configs)
def test_mask_and_stats_equal_the_reference(events: dmt22.Events, config: dict) -> None:
    keep, ref = reference_filter(
        events.x, events.y, events.t, events.p, events.width, events.height, **config
    )
    chain = dmt22.filters.FilterChain(events.width, events.height, **config)
    mask = chain.push_mask(events)
    np.testing.assert_array_equal(mask, np.array(keep, dtype=bool))
    assert_stats_match(chain.stats, ref)


@settings(max_examples=200, deadline=None)
@given(events=streams(), config=configs)
def test_apply_keeps_exactly_the_masked_events(events: dmt22.Events, config: dict) -> None:
    mask = dmt22.filters.keep_mask(events, **config)
    kept = dmt22.filters.apply(events, **config)
    assert kept.equals(events[mask])
    structured = dmt22.filters.apply(
        events.to_structured(), width=events.width, height=events.height, **config
    )
    np.testing.assert_array_equal(structured, events.to_structured()[mask])


@pytest.mark.parametrize("loop", ["fastest", *FILTER_KERNELS, "old switch"])
@settings(max_examples=300, deadline=None)
@given(events=streams(), config=configs)
def test_one_shot_calls_equal_the_reference(loop: str, events: dmt22.Events, config: dict) -> None:
    """`keep_mask` and `apply` run the chain's lean loop (no statistics): on x86-64 CPUs with
    AVX-512 or AVX2 eight events at a time, else the portable loop one by one. Each loop the
    CPU has, forced by DMT22_KERNEL (a loop it lacks is reported as a skip); the older
    DMT22_NO_AVX512 forces the portable one. ("fastest" keeps the outer DMT22_KERNEL, if any:
    a suite run with a path forced.)"""
    config = {k: v for k, v in config.items() if k != "step_us"}
    keep, _ = reference_filter(
        events.x, events.y, events.t, events.p, events.width, events.height, **config
    )
    if loop == "old switch":
        before = os.environ.get("DMT22_NO_AVX512")
        os.environ["DMT22_NO_AVX512"] = "1"
        try:
            assert dmt22._core.filter_kernel() == "portable"
            mask = dmt22.filters.keep_mask(events, **config)
            kept = dmt22.filters.apply(events, **config)
        finally:
            if before is None:
                os.environ.pop("DMT22_NO_AVX512", None)
            else:
                os.environ["DMT22_NO_AVX512"] = before
    else:
        with forced_filter_kernel(loop) if loop in FILTER_KERNELS else nullcontext():
            mask = dmt22.filters.keep_mask(events, **config)
            kept = dmt22.filters.apply(events, **config)
    np.testing.assert_array_equal(mask, np.array(keep, dtype=bool))
    assert kept.equals(events[np.array(keep, dtype=bool)])


@pytest.mark.parametrize("loop", list(FILTER_KERNELS))
def test_large_calls_check_inside_each_loop(loop: str) -> None:
    """Calls too large to validate first are checked inside the lean loop, block by block. With
    each loop forced, a large call keeps what the portable loop keeps; and an event outside the
    sensor or out of time order, written into the columns after they were validated (numpy
    arrays stay writable), in a later block and mid-vector, fails the call as the portable loop
    fails it and leaves the chain as it was."""
    events = random_stream(300_001, seed=11)
    head, rest = events[:1000], events[1000:]
    with forced_filter_kernel("portable"):
        expected = dmt22.filters.keep_mask(events, threads=1)
    bad_at = 250_003

    def failures() -> list[tuple[type, str]]:
        """The error of each broken call, after which the chain goes on as if it was not made."""
        found = []
        for column in "xyt":
            cols = {c: getattr(rest, c).copy() for c in "xytp"}
            broken = dmt22.Events(*(cols[c] for c in "xytp"), events.width, events.height)
            bad = {"x": events.width, "y": events.height + 5, "t": cols["t"][bad_at - 1] - 1}
            getattr(broken, column)[bad_at] = bad[column]
            chain = dmt22.filters.FilterChain._one_shot(events.width, events.height, {})
            first = chain.push_mask(head, threads=1)
            with pytest.raises(dmt22.errors.Dmt22Error) as caught:
                chain.push_mask(broken, threads=1)
            found.append((type(caught.value), str(caught.value)))
            later = chain.push_mask(rest, threads=1)
            np.testing.assert_array_equal(np.concatenate([first, later]), expected)
        return found

    with forced_filter_kernel("portable"):
        expected_failures = failures()
    assert [str(bad_at) in message for _, message in expected_failures] == [True] * 3
    with forced_filter_kernel(loop):
        np.testing.assert_array_equal(dmt22.filters.keep_mask(events, threads=1), expected)
        assert dmt22.filters.apply(events, threads=1).equals(events[expected])
        assert failures() == expected_failures
