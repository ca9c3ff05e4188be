"""The Rust chain against the pure-Python reference, event by event, on random streams."""

from __future__ import annotations

import os

import dmt22
import numpy as np
import pytest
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


@pytest.mark.parametrize("loop", ["AVX-512 where the CPU has it", "portable", "old switch"])
@settings(max_examples=300, deadline=None)
@given(events=streams(), config=configs)
def test_one_shot_calls_equal_the_reference(loop: str, events: dmt22.Events, config: dict) -> None:
    """`keep_mask` and `apply` run the chain's lean loop (no statistics): on x86-64 CPUs with
    AVX-512 eight events at a time, else (or with DMT22_KERNEL=portable, or the older
    DMT22_NO_AVX512, set) the portable loop one by one. (The outer DMT22_KERNEL, if any, stays
    for the first case: a suite run with each path forced.)"""
    config = {k: v for k, v in config.items() if k != "step_us"}
    keep, _ = reference_filter(
        events.x, events.y, events.t, events.p, events.width, events.height, **config
    )
    switch = {"portable": ("DMT22_KERNEL", "portable"), "old switch": ("DMT22_NO_AVX512", "1")}
    name, value = switch.get(loop, ("", ""))
    before = os.environ.get(name) if name else None
    if name:
        os.environ[name] = value
    try:
        if name:
            assert dmt22._core.filter_kernel() == "portable"
        mask = dmt22.filters.keep_mask(events, **config)
        kept = dmt22.filters.apply(events, **config)
    finally:
        if name and before is None:
            os.environ.pop(name, None)
        elif name and before is not None:
            os.environ[name] = before
    np.testing.assert_array_equal(mask, np.array(keep, dtype=bool))
    assert kept.equals(events[np.array(keep, dtype=bool)])
