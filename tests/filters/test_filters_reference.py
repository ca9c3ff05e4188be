"""The Rust chain against the pure-Python reference, event by event, on random streams."""

from __future__ import annotations

import os

import dmt22
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import FILTERS, assert_stats_match, reference_filter

#: real sensors (DAVIS240C, DAVIS346, DVS128, Prophesee Gen3 VGA / IMX636): their maximum
#: coordinates and cell counts that do not divide by the subsample
SENSORS = [(240, 180), (346, 260), (128, 128), (640, 480), (1280, 720)]


@st.composite
def streams(draw: st.DrawFn) -> dmt22.Events:
    """Small sensors so cells and pixels repeat, or a real sensor with events at its edges and
    corners; equal timestamps, hot pixels, bursts, and gaps up to and past a 32-bit wrap."""
    real = draw(st.booleans())
    if real:
        width, height = draw(st.sampled_from(SENSORS))
    else:
        width, height = draw(st.integers(1, 40)), draw(st.integers(1, 30))
    n = draw(st.integers(0, 250))
    hot = (draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1)))
    # on a real sensor, most events near the far corner so cells repeat there
    near_x = st.integers(max(0, width - 12), width - 1)
    near_y = st.integers(max(0, height - 12), height - 1)
    xs, ys, ts, ps = [], [], [], []
    t = draw(st.integers(0, 10**12))
    for _ in range(n):
        kind = draw(st.sampled_from(["noise", "hot", "burst", "gap", "wrap"]))
        if kind == "hot":
            x, y = hot
        elif real and draw(st.integers(0, 3)):
            x, y = draw(near_x), draw(near_y)
        else:
            x, y = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
        t += {
            "noise": draw(st.integers(0, 400)),
            "hot": draw(st.integers(0, 20)),
            "burst": 0,
            "gap": draw(st.integers(1000, 20000)),
            "wrap": draw(st.sampled_from([2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**33 + 7])),
        }[kind]
        xs.append(x)
        ys.append(y)
        ts.append(t)
        ps.append(draw(st.booleans()))
    return dmt22.Events(
        np.array(xs, dtype=np.int64),
        np.array(ys, dtype=np.int64),
        np.array(ts, dtype=np.int64),
        np.array(ps, dtype=bool),
        width,
        height,
    )


configs = st.fixed_dictionaries(
    {
        "subsample": st.sampled_from([1, 2, 4, 8]),
        "dt_ba_us": st.sampled_from([0, 10, 300, 1500, 5000]),
        "dt_refr_us": st.sampled_from([0, 5, 10, 100]),
        "dt_pol_us": st.sampled_from([0, 50, 5000]),
        "hot_pixel_rule": st.sampled_from(["same-pixel", "paper-literal"]),
        "step_us": st.sampled_from([1, 700, 30000, None]),
        **{f: st.booleans() for f in FILTERS},
    }
)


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


@pytest.mark.parametrize("loop", ["AVX-512 where the CPU has it", "scalar"])
@settings(max_examples=300, deadline=None)
@given(events=streams(), config=configs)
def test_one_shot_calls_equal_the_reference(loop: str, events: dmt22.Events, config: dict) -> None:
    """`keep_mask` and `apply` run the chain's lean loop (no statistics): on x86-64 CPUs with
    AVX-512 eight events at a time, else (or with DMT22_NO_AVX512 set) one by one."""
    config = {k: v for k, v in config.items() if k != "step_us"}
    keep, _ = reference_filter(
        events.x, events.y, events.t, events.p, events.width, events.height, **config
    )
    if loop == "scalar":
        os.environ["DMT22_NO_AVX512"] = "1"
    try:
        mask = dmt22.filters.keep_mask(events, **config)
        kept = dmt22.filters.apply(events, **config)
    finally:
        os.environ.pop("DMT22_NO_AVX512", None)
    np.testing.assert_array_equal(mask, np.array(keep, dtype=bool))
    assert kept.equals(events[np.array(keep, dtype=bool)])
