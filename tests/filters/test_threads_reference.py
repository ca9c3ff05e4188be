"""The threaded split path against the slow reference.

Calls split across threads only from ``MIN_EVENTS_PER_THREAD`` (2^19) events per piece, far above
what a hypothesis example can afford. The hidden knob ``_set_min_events_per_thread`` lowers the
threshold of one chain, so these small streams are cut into pieces on real threads (blank grids,
fix-ups of each cell's first event, compacted runs moved together) and every result is compared
event by event with tests/reference.py.
"""

from __future__ import annotations

import dmt22
import numpy as np
import pytest
from helpers import FILTER_KERNELS, forced_filter_kernel
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import assert_stats_match, reference_filter
from strategies import chain_configs as configs
from strategies import chain_streams as streams


def _split_chain(events: dmt22.Events, config: dict, *, stats: bool) -> dmt22.filters.FilterChain:
    chain = dmt22.filters.FilterChain(events.width, events.height, **config)
    if not stats:
        chain = dmt22.filters.FilterChain._one_shot(events.width, events.height, config)
    chain._chain._set_min_events_per_thread(1)
    return chain


@pytest.mark.parametrize("loop", list(FILTER_KERNELS))
@settings(max_examples=200, deadline=None)
@given(events=streams(), config=configs, threads=st.integers(2, 4), stats=st.booleans())
def test_threaded_split_equals_the_reference(
    loop: str, events: dmt22.Events, config: dict, threads: int, stats: bool
) -> None:
    """Each lean loop the CPU has, forced in turn (it records the pieces' fix-ups); calls with
    statistics or the polarity filter run the general loop whatever is forced."""
    with forced_filter_kernel(loop):
        _check_threaded_split(events, config, threads, stats)


def _check_threaded_split(events: dmt22.Events, config: dict, threads: int, stats: bool) -> None:
    keep, ref = reference_filter(
        events.x, events.y, events.t, events.p, events.width, events.height, **config
    )
    expected = np.array(keep, dtype=bool)
    n = len(events)
    chain = _split_chain(events, config, stats=stats)
    used = chain._chain.threads_for(n, threads)
    assert used == (1 if config["polarity"] else max(1, min(threads, n)))
    np.testing.assert_array_equal(chain.push_mask(events, threads=threads), expected)
    if stats:
        assert_stats_match(chain.stats, ref)
    kept = _split_chain(events, config, stats=stats).push(events, threads=threads)
    assert kept.equals(events[expected])


def test_the_knob_really_splits_a_small_call() -> None:
    """Without the knob a small call stays on one thread; with it, it takes as many as asked."""
    events = dmt22.Events(
        np.arange(1000) % 240, np.arange(1000) % 180, np.arange(1000) * 7, np.arange(1000) % 2 == 0
    )
    plain = dmt22.filters.FilterChain()
    assert plain._chain.threads_for(len(events), 3) == 1
    split = dmt22.filters.FilterChain()
    split._chain._set_min_events_per_thread(1)
    assert split._chain.threads_for(len(events), 3) == 3
    np.testing.assert_array_equal(
        split.push_mask(events, threads=3), plain.push_mask(events, threads=1)
    )
