"""FilterChain.push_into: kept events written into caller buffers reused across packets."""

from __future__ import annotations

import dmt22
import numpy as np
import pytest
from dmt22.errors import Dmt22Error
from helpers import random_stream
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import chain_configs as configs
from strategies import chain_streams as streams


def _buffers(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return np.empty(n, np.uint16), np.empty(n, np.uint16), np.empty(n, np.int64), np.empty(n, bool)


@settings(max_examples=100, deadline=None)
@given(events=streams(), config=configs, threads=st.integers(1, 3), cut=st.integers(0, 250))
def test_into_reused_buffers_equals_push(
    events: dmt22.Events, config: dict, threads: int, cut: int
) -> None:
    """Two packets through one set of buffers (split path on) give what process gives."""
    expected = dmt22.filters.FilterChain(events.width, events.height, **config).push(events)
    chain = dmt22.filters.FilterChain(events.width, events.height, **config)
    chain._chain._set_min_events_per_thread(1)
    out = _buffers(len(events) + 3)
    for b in out:
        b[:] = 1  # stale contents must not leak into the result
    parts = []
    cut = min(cut, len(events))
    for piece in (events[:cut], events[cut:]):
        k = chain.push_into(piece, out, threads=threads)
        parts.append(dmt22.Events(*(b[:k].copy() for b in out), events.width, events.height))
    joined = dmt22.Events(
        *(np.concatenate([getattr(q, c) for q in parts]) for c in "xytp"),
        events.width,
        events.height,
    )
    assert joined.equals(expected)


def test_into_large_call_on_two_threads() -> None:
    events = random_stream(1_100_000, seed=5)
    out = _buffers(len(events))
    chain = dmt22.filters.FilterChain()
    assert chain._chain.threads_for(len(events), 2) == 2
    k = chain.push_into(events, out, threads=2)
    expected = dmt22.filters.apply(events, threads=1)
    assert dmt22.Events(*(b[:k] for b in out)).equals(expected)


def test_short_buffers_are_refused_and_change_nothing() -> None:
    events = random_stream(1000, seed=1)
    chain = dmt22.filters.FilterChain()
    with pytest.raises(Dmt22Error, match=r"out\[0\] holds 999 slots, fewer than the 1000"):
        chain.push_into(events, _buffers(999))
    assert chain.stats.total.events_in == 0
    with pytest.raises(Dmt22Error, match=r"out\[3\] must be a 1-D array of bool"):
        chain.push_into(events, (*_buffers(1000)[:3], np.empty(1000, np.uint8)))
    k = chain.push_into(events, _buffers(1000))
    assert k == len(dmt22.filters.apply(events))
