"""Streaming: any split into chunks, and any number of threads, gives the one-call result."""

from __future__ import annotations

import concurrent.futures
import itertools
import threading

import dmt22
import numpy as np
import pytest
from helpers import assert_chunks_join_to, random_stream
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import chain_configs as configs
from strategies import chain_streams as streams


def _same_stats(a: dmt22.filters.FilterStats, b: dmt22.filters.FilterStats) -> None:
    assert a.total == b.total
    for name in ("start_us", "events_in", "events_kept", "first_removed", "alone_removed"):
        np.testing.assert_array_equal(getattr(a.packets, name), getattr(b.packets, name))


@settings(max_examples=300, deadline=None)
@given(events=streams(), config=configs, cuts=st.lists(st.integers(0, 250), max_size=8))
def test_any_chunking_gives_the_whole_result(
    events: dmt22.Events, config: dict, cuts: list[int]
) -> None:
    whole = dmt22.filters.FilterChain(events.width, events.height, **config)
    mask = whole.push_mask(events)
    kept = whole.stats
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    chain = dmt22.filters.FilterChain(events.width, events.height, **config)
    parts = [chain.push(events[a:b]) for a, b in itertools.pairwise(bounds)]
    assert_chunks_join_to(parts, events[mask])
    if config["step_us"] is not None:
        _same_stats(chain.stats, kept)
        return
    # per-call packets: the totals are the whole result's, each non-empty call is one row
    assert chain.stats.total == kept.total
    calls = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
    p = chain.stats.packets
    assert p.start_us.tolist() == [int(events.t[a]) for a, _ in calls]
    assert p.events_in.tolist() == [b - a for a, b in calls]
    assert p.events_kept.tolist() == [int(mask[a:b].sum()) for a, b in calls]


def test_packet_per_call_mode_counts_each_call() -> None:
    events = random_stream(10_000, seed=3)
    chain = dmt22.filters.FilterChain(step_us=None)
    for a in range(0, 10_000, 2500):
        chain.push(events[a : a + 2500])
    s = chain.stats
    assert s.packets.events_in.tolist() == [2500] * 4
    assert s.packets.start_us.tolist() == [int(events.t[a]) for a in range(0, 10_000, 2500)]


@pytest.mark.parametrize("subsample", [1, 2, 4, 8])
@pytest.mark.parametrize("rule", ["same-pixel", "paper-literal"])
def test_threads_give_identical_output(subsample: int, rule: str) -> None:
    events = random_stream(1_100_000, seed=subsample)
    config = {"subsample": subsample, "hot_pixel_rule": rule}
    one = dmt22.filters.FilterChain(**config)
    two = dmt22.filters.FilterChain(**config)
    assert two._chain.threads_for(len(events), 2) == 2
    a = one.push(events, threads=1)
    b = two.push(events, threads=2)
    assert a.equals(b)
    _same_stats(one.stats, two.stats)
    np.testing.assert_array_equal(
        dmt22.filters.keep_mask(events, threads=1, **config),
        dmt22.filters.keep_mask(events, threads=2, **config),
    )


def test_concurrent_calls_from_python_threads() -> None:
    events = [random_stream(50_000, seed=s) for s in range(8)]
    expected = [dmt22.filters.keep_mask(e) for e in events]
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        got = list(pool.map(dmt22.filters.keep_mask, events))
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_array_equal(e, g)


def test_one_chain_shared_by_threads() -> None:
    """Four threads feed one chain its chunks in turn (time order, handed over by a condition)
    while two more read its statistics: every call is whole (the statistics only ever show
    whole chunks), and the result is the one-thread result."""
    stream = random_stream(400_000, seed=9)
    size = 10_000
    chunks = [stream[i : i + size] for i in range(0, len(stream), size)]
    chain = dmt22.filters.FilterChain()
    masks: dict[int, np.ndarray] = {}
    turn = [0]
    cond = threading.Condition()
    done = threading.Event()
    seen: list[int] = []
    errors: list[BaseException] = []

    def feeder(me: int) -> None:
        try:
            for k in range(me, len(chunks), 4):
                with cond:
                    cond.wait_for(lambda k=k: turn[0] == k)
                masks[k] = chain.push_mask(chunks[k])
                with cond:
                    turn[0] += 1
                    cond.notify_all()
        except BaseException as e:  # reported below, and the others must not wait forever
            errors.append(e)
            with cond:
                turn[0] = -(10**9)
                cond.notify_all()

    def reader() -> None:
        while not done.is_set():
            seen.append(chain.stats.total.events_in)

    readers = [threading.Thread(target=reader) for _ in range(2)]
    feeders = [threading.Thread(target=feeder, args=(i,)) for i in range(4)]
    for th in readers + feeders:
        th.start()
    for th in feeders:
        th.join()
    done.set()
    for th in readers:
        th.join()
    assert not errors, errors
    joined = np.concatenate([masks[k] for k in range(len(chunks))])
    one = dmt22.filters.FilterChain()
    np.testing.assert_array_equal(joined, one.push_mask(stream))
    _same_stats(chain.stats, one.stats)
    assert seen, "the readers never ran"
    assert all(n % size == 0 for n in seen), sorted({n % size for n in seen})
