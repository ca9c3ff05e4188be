"""The baseline denoisers (STCF, BAF, DWF) against their slow references, event by event;
streaming equals one call; method= on keep_mask / apply / FilterChain; bad parameters."""

from __future__ import annotations

import itertools

import dmt22
import numpy as np
import pytest
import reference_baselines as ref
from helpers import random_stream
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import chain_streams as streams


def _columns(ev: dmt22.Events):
    return ev.x.astype(np.int64), ev.y.astype(np.int64), ev.t


@settings(max_examples=50, deadline=None)
@given(ev=streams(), k=st.integers(1, 8), dt_us=st.sampled_from([0, 1, 50, 300, 10_000]))
def test_stcf_matches_reference(ev: dmt22.Events, k: int, dt_us: int) -> None:
    x, y, t = _columns(ev)
    want = ref.stcf(x, y, t, ev.width, ev.height, k=k, dt_us=dt_us)
    got = dmt22.filters.keep_mask(ev, method="stcf", k=k, dt_us=dt_us)
    np.testing.assert_array_equal(got, want)


@settings(max_examples=25, deadline=None)
@given(ev=streams(), dt_us=st.sampled_from([0, 300, 30_000]))
def test_baf_is_stcf_with_k1(ev: dmt22.Events, dt_us: int) -> None:
    x, y, t = _columns(ev)
    want = ref.stcf(x, y, t, ev.width, ev.height, k=1, dt_us=dt_us)
    np.testing.assert_array_equal(dmt22.filters.keep_mask(ev, method="baf", dt_us=dt_us), want)


@settings(max_examples=50, deadline=None)
@given(
    ev=streams(),
    window_len=st.integers(1, 12),
    dis_thr_px=st.integers(0, 30),
    k=st.integers(1, 4),
    double_window=st.booleans(),
)
def test_dwf_matches_reference(
    ev: dmt22.Events, window_len: int, dis_thr_px: int, k: int, double_window: bool
) -> None:
    x, y, _ = _columns(ev)
    params = {"window_len": window_len, "dis_thr_px": dis_thr_px, "k": k}
    want = ref.dwf(x, y, double_window=double_window, **params)
    got = dmt22.filters.keep_mask(ev, method="dwf", double_window=double_window, **params)
    np.testing.assert_array_equal(got, want)


@settings(max_examples=25, deadline=None)
@given(
    ev=streams(),
    method=st.sampled_from(["stcf", "baf", "dwf"]),
    cuts=st.lists(st.integers(0, 250), max_size=5),
)
def test_streaming_equals_one_call(ev: dmt22.Events, method: str, cuts: list[int]) -> None:
    whole = dmt22.filters.keep_mask(ev, method=method)
    chain = dmt22.filters.FilterChain(ev.width, ev.height, method=method)
    bounds = [0, *sorted(min(c, len(ev)) for c in cuts), len(ev)]
    parts = [chain.push_mask(ev[a:b]) for a, b in itertools.pairwise(bounds)]
    np.testing.assert_array_equal(np.concatenate([*parts, np.zeros(0, bool)]), whole)
    assert chain.stats.total.events_in == len(ev)
    assert chain.stats.total.events_kept == int(whole.sum())


@pytest.mark.parametrize("method", ["stcf", "baf", "dwf"])
def test_apply_gathers_and_default_is_the_chain(method: str) -> None:
    ev = random_stream(20_000, seed=3)
    mask = dmt22.filters.keep_mask(ev, method=method)
    kept = dmt22.filters.apply(ev, method=method)
    np.testing.assert_array_equal(kept.t, ev.t[mask])
    np.testing.assert_array_equal(kept.x, ev.x[mask])
    assert 0 < mask.sum() < len(ev)
    structured = dmt22.filters.apply(ev.to_structured(), method=method)
    np.testing.assert_array_equal(structured["t"], ev.t[mask])
    np.testing.assert_array_equal(
        dmt22.filters.keep_mask(ev), dmt22.filters.keep_mask(ev, method="chain")
    )


def test_config_and_reset() -> None:
    chain = dmt22.filters.FilterChain(240, 180, method="stcf", k=3)
    assert chain.config == {"method": "stcf", "k": 3, "dt_us": 10_000}
    ev = random_stream(5_000, seed=1)
    first = chain.push_mask(ev)
    chain.reset()
    np.testing.assert_array_equal(chain.push_mask(ev), first)
    assert dmt22.filters.FilterChain(method="dwf").config["window_len"] == 36
    assert "method" not in dmt22.filters.FilterChain().config  # the chain's keywords unchanged


@pytest.mark.parametrize(
    ("method", "params", "match"),
    [
        ("stcf", {"k": 0}, "k"),
        ("stcf", {"k": 9}, "k"),
        ("stcf", {"dt_us": -1}, "dt_us"),
        ("stcf", {"dt_us": 1.5}, "dt_us"),
        ("baf", {"k": 2}, "unknown option"),
        ("dwf", {"window_len": 0}, "window_len"),
        ("dwf", {"window_len": 5000}, "window_len"),
        ("dwf", {"dis_thr_px": -1}, "dis_thr_px"),
        ("stcf", {"subsample": 2}, "unknown option"),
        ("median", {}, "unknown method"),
    ],
)
def test_bad_parameters_are_named(method: str, params: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        dmt22.filters.keep_mask(random_stream(10), method=method, **params)


def test_bad_events_and_order_across_calls() -> None:
    chain = dmt22.filters.FilterChain(240, 180, method="stcf")
    with pytest.raises(ValueError, match="x"):
        chain.push_mask({"x": [300], "y": [0], "t": [0], "p": [True]})
    chain.push_mask({"x": [1], "y": [1], "t": [100], "p": [True]})
    with pytest.raises(ValueError, match="earlier"):
        chain.push_mask({"x": [1], "y": [1], "t": [99], "p": [True]})
    assert len(dmt22.filters.keep_mask(random_stream(0), method="dwf")) == 0
