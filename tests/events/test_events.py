"""Events: construction, no numpy copy, bad input errors, inputs never mutated.

Design notes: docs/design.md, Events."""

from __future__ import annotations

import dmt22
import numpy as np
import pytest
from helpers import random_stream


def columns(n: int = 5) -> dict[str, np.ndarray]:
    return {
        "x": np.arange(n, dtype=np.uint16),
        "y": np.arange(n, dtype=np.uint16),
        "t": np.arange(n, dtype=np.int64) * 10,
        "p": np.arange(n) % 2 == 0,
    }


def test_matching_columns_are_not_copied() -> None:
    c = columns()
    e = dmt22.Events(c["x"], c["y"], c["t"], c["p"])
    assert e.x is c["x"]
    assert e.y is c["y"]
    assert e.t is c["t"]
    assert e.p is c["p"]
    view = e[1:4]
    assert np.shares_memory(view.t, c["t"])
    assert len(view) == 3


def test_other_integer_dtypes_are_converted() -> None:
    e = dmt22.Events(
        np.array([1, 2], np.int32),
        np.array([3, 4], np.int64),
        np.array([5, 6], np.int32),
        np.array([0, 1], np.int32),
    )
    assert (e.x.dtype, e.y.dtype, e.t.dtype, e.p.dtype) == (np.uint16, np.uint16, np.int64, bool)
    assert e.p.tolist() == [False, True]
    assert dmt22.Events([1], [1], [0], [-1]).p.tolist() == [False]  # -1/+1 convention: OFF


def test_structured_and_mapping_inputs() -> None:
    e = random_stream(1000)
    s = e.to_structured()
    assert dmt22.Events.from_structured(s).equals(e)
    assert dmt22.Events.from_any(e.to_dict()).equals(e)
    tonic = np.zeros(3, dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "?")])
    assert len(dmt22.Events.from_any(tonic)) == 3
    with pytest.raises(ValueError, match="lacks field"):
        dmt22.Events.from_structured(np.zeros(3, dtype=[("x", "<i2")]))
    with pytest.raises(ValueError, match="lacks key"):
        dmt22.Events.from_mapping({"x": [1]})
    with pytest.raises(ValueError, match="structured"):
        dmt22.Events.from_any(np.zeros((4, 3)))
    with pytest.raises(TypeError, match="list"):
        dmt22.Events.from_any([1, 2, 3])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x": np.array([0, 1, 240, 3, 240], np.uint16)}, r"x\[2\] = 240 is outside the sensor"),
        ({"y": np.array([0, 180, 1, 3, 4], np.uint16)}, r"y\[1\] = 180 is outside the sensor"),
        ({"t": np.array([0, 10, 5, 30, 40], np.int64)}, r"t decreases at index 2"),
        ({"p": np.ones(4, bool)}, r"differ in length \(5, 5, 5, 4\)"),
        ({"x": np.array([0, 1, -2, 3, 4])}, r"x\[2\] = -2 is not a pixel coordinate"),
        ({"t": np.array([0.0, 1, 2, 3, 4])}, r"t must hold integer microseconds"),
        ({"x": np.zeros((5, 1), np.uint16)}, r"x must be one-dimensional"),
    ],
)
def test_bad_input_gets_a_clear_error(change: dict, message: str) -> None:
    c = {**columns(), **change}
    with pytest.raises(ValueError, match=message):
        dmt22.Events(c["x"], c["y"], c["t"], c["p"])


def test_filter_errors_name_the_option() -> None:
    e = random_stream(100)
    with pytest.raises(ValueError, match=r"subsample.*power of two.*got 3"):
        dmt22.filters.apply(e, subsample=3)
    with pytest.raises(ValueError, match=r"dt_ba_us.*>= 0.*got -1"):
        dmt22.filters.apply(e, dt_ba_us=-1)
    with pytest.raises(ValueError, match=r"hot_pixel_rule.*\"sideways\""):
        dmt22.filters.apply(e, hot_pixel_rule="sideways")
    with pytest.raises(ValueError, match=r"unknown filter option.*dt_ba"):
        dmt22.filters.apply(e, dt_ba=5)
    with pytest.raises(ValueError, match="threads must be >= 1"):
        dmt22.filters.apply(e, threads=0)
    with pytest.raises(ValueError, match="240 x 180"):
        dmt22.filters.FilterChain(346, 260).push(e)


def test_streams_must_not_go_back_in_time() -> None:
    e = random_stream(1000)
    chain = dmt22.filters.FilterChain()
    chain.push(e[500:])
    before = chain.stats.total
    with pytest.raises(ValueError, match="earlier than the last event"):
        chain.push(e[:500])
    assert chain.stats.total == before


def test_empty_streams_give_empty_results() -> None:
    e = dmt22.Events.empty()
    assert len(dmt22.filters.apply(e)) == 0
    assert dmt22.filters.keep_mask(e).shape == (0,)
    chain = dmt22.filters.FilterChain()
    chain.push(e)
    assert chain.stats.total.events_in == 0
    assert len(chain.stats.packets) == 0


def test_inputs_are_never_mutated() -> None:
    e = random_stream(300_000, seed=5)
    copies = [c.copy() for c in e.columns()]
    s = e.to_structured()
    s_copy = s.copy()
    d = {k: v.copy() for k, v in e.to_dict().items() if k in "xytp"}
    d_copy = {k: v.copy() for k, v in d.items()}
    for config in ({}, {"polarity": True}, {"subsample": 1}):
        dmt22.filters.apply(e, **config)
        dmt22.filters.apply(s, **config)
        dmt22.filters.apply(d, **config)
        dmt22.filters.keep_mask(e, **config)
    for a, b in zip(e.columns(), copies, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(s, s_copy)
    for k in d:
        np.testing.assert_array_equal(d[k], d_copy[k])


def test_read_only_and_non_contiguous_columns() -> None:
    e = random_stream(2000)
    x = e.x.copy()
    x.flags.writeable = False
    strided_t = np.repeat(e.t, 2)[::2]
    f = dmt22.Events(x, e.y, strided_t, e.p)
    assert f.t.flags.c_contiguous
    np.testing.assert_array_equal(dmt22.filters.keep_mask(f), dmt22.filters.keep_mask(e))


def test_apply_returns_the_kind_it_was_given() -> None:
    e = random_stream(5000)
    mask = dmt22.filters.keep_mask(e)
    origin = np.arange(len(e))
    d = {**e.to_dict(), "origin": origin}
    out = dmt22.filters.apply(d)
    assert isinstance(out, dict)
    np.testing.assert_array_equal(out["origin"], origin[mask])
    assert out["width"] == 240
    rich = np.zeros(
        len(e), dtype=[("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "?"), ("origin", "<i4")]
    )
    for k in "txyp":
        rich[k] = getattr(e, k)
    rich["origin"] = origin
    kept = dmt22.filters.apply(rich)
    assert kept.dtype == rich.dtype
    np.testing.assert_array_equal(kept["origin"], origin[mask])
    assert isinstance(dmt22.filters.apply(e), dmt22.Events)


def test_time_slice_and_masks() -> None:
    e = dmt22.Events([1, 2, 3, 4], [0, 0, 0, 0], [0, 10, 10, 20], [1, 0, 1, 0])
    assert e.time_slice(10, 20).t.tolist() == [10, 10]
    assert e.time_slice(None, 10).t.tolist() == [0]
    assert e.time_slice(15).t.tolist() == [20]
    assert e.time_slice(30, 5).t.tolist() == []
    assert e[np.array([True, False, True, False])].x.tolist() == [1, 3]
    with pytest.raises(ValueError, match="no step"):
        e[::2]
    with pytest.raises(ValueError, match="t decreases"):
        e[np.array([3, 0])]
    assert e.duration_us == 20
    assert "4 events" in repr(e)


def test_packed_structured_arrays_are_aligned_before_rust_borrows_them() -> None:
    packed = np.zeros(
        1, dtype=np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "?")], align=False)
    )
    e = dmt22.Events.from_structured(packed)
    assert e.t.flags.aligned
    assert e.t.flags.c_contiguous
    assert dmt22.filters.keep_mask(packed).tolist() == [False]


def test_filtering_makes_no_numpy_copy_of_the_input() -> None:
    """tracemalloc sees numpy's allocations only; that the Rust side copies nothing either is
    proven with a counting allocator in crates/dmt22-core/tests/zero_copy.rs."""
    import tracemalloc

    e = random_stream(2_000_000, seed=11)
    n = len(e.t)
    dmt22.filters.keep_mask(e)  # warm up
    tracemalloc.start()
    try:
        mask = dmt22.filters.keep_mask(e)
        _, peak_mask = tracemalloc.get_traced_memory()
        del mask
        tracemalloc.reset_peak()
        kept = dmt22.filters.apply(e)
        _, peak_apply = tracemalloc.get_traced_memory()
        k = len(kept.t)
        del kept
    finally:
        tracemalloc.stop()
    # The outputs are numpy's (allocated in the bindings): the mask (n bytes) and the kept
    # columns at full length before they are shrunk (13 bytes an event). The shrink is numpy's
    # resize, a realloc: some numpy versions report the first shrunk column (x, 2 bytes a kept
    # event) to tracemalloc before the old block's release. A copy of any one input column
    # would add >= 2 MB on top (the measured overhead beyond these is a few KB).
    assert peak_mask < n + 1_000_000, peak_mask
    assert peak_apply < 13 * n + 2 * k + 500_000, (peak_apply, k)
