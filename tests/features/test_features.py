"""TBR frames and ROI features against slow references, chunking, real data, mirror, labels."""

from __future__ import annotations

import itertools

import dmt22
import numpy as np
import pytest
from dmt22.errors import Dmt22Error
from dmt22.features.accumulators import mirror, mirror_roi, roi, tbr
from dmt22.labels import Segment, step_labels
from helpers import edat24_path
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_features import _edges, reference_roi, reference_tbr
from strategies import ROI_OPTIONS
from strategies import feature_streams as streams


@settings(max_examples=200, deadline=None)
@given(events=streams(), bits=st.integers(1, 8), dt=st.sampled_from([500, 3750]))
def test_tbr_equals_the_reference(events: dmt22.Events, bits: int, dt: int) -> None:
    times, frames = tbr(events, dt_bin_us=dt, bits=bits)
    ref_t, ref_f = reference_tbr(
        events.x, events.y, events.t, events.width, events.height, dt, bits
    )
    assert times.tolist() == ref_t
    np.testing.assert_array_equal(frames, ref_f)


@settings(max_examples=200, deadline=None)
@given(events=streams(), **ROI_OPTIONS)
def test_roi_equals_the_reference(
    events: dmt22.Events, min_events: int, edge: int, dt: int
) -> None:
    times, feats = roi(events, step_us=dt, edge=edge, min_events=min_events)
    ref_t, ref_f = reference_roi(
        events.x, events.y, events.t, events.width, events.height, dt, None, edge, min_events
    )
    assert times.tolist() == ref_t
    np.testing.assert_allclose(feats, ref_f, rtol=1e-6, atol=1e-4)


@settings(max_examples=100, deadline=None)
@given(events=streams(), cuts=st.lists(st.integers(0, 400), max_size=6))
def test_streaming_equals_batch(events: dmt22.Events, cuts: list[int]) -> None:
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    t_acc = dmt22.features.TbrAccumulator(events.width, events.height, dt_bin_us=500, bits=4)
    r_acc = dmt22.features.RoiAccumulator(events.width, events.height, step_us=2000, min_events=3)
    tt, ff, rt, rf = [], [], [], []
    for a, b in itertools.pairwise(bounds):
        t1, f1 = t_acc.push(events[a:b])
        t2, f2 = r_acc.push(events[a:b])
        tt.append(t1), ff.append(f1), rt.append(t2), rf.append(f2)
    for (t1, f1), (t2, f2) in [(t_acc.finish(), r_acc.finish())]:
        tt.append(t1), ff.append(f1), rt.append(t2), rf.append(f2)
    bt, bf = tbr(events, dt_bin_us=500, bits=4)
    rbt, rbf = roi(events, step_us=2000, min_events=3)
    np.testing.assert_array_equal(np.concatenate(tt), bt)
    np.testing.assert_array_equal(np.concatenate(ff), bf)
    np.testing.assert_array_equal(np.concatenate(rt), rbt)
    np.testing.assert_array_equal(np.concatenate(rf), rbf)


def _padded_batch(events: dmt22.Events, t0: int, end: int) -> tuple[np.ndarray, ...]:
    """Batch features from `t0`, with the empty steps before the first and after the last event
    up to `end` (the steps `advance` returns while no events come)."""
    tt, tf = tbr(events, dt_bin_us=500, bits=4, t0_us=t0)
    rt, rf = roi(events, step_us=2000, t0_us=t0, min_events=3)
    n_t, n_r = (end - t0) // 2000, (end - t0) // 2000
    centre = ((events.width - 1) / 2, (events.height - 1) / 2)
    full_tt = t0 + 2000 * np.arange(n_t)
    full_tf = np.zeros((n_t, events.height, events.width), np.uint8)
    full_rt = t0 + 2000 * np.arange(n_r)
    full_rf = np.zeros((n_r, 4), np.float32)
    held = centre
    by_time = dict(zip(rt.tolist(), rf, strict=True))
    for i, t in enumerate(full_rt.tolist()):
        if t in by_time:
            full_rf[i] = by_time[t]
            held = (by_time[t][0], by_time[t][1])
        else:
            full_rf[i, :2] = held
    idx = ((tt - t0) // 2000).astype(int)
    keep = idx < n_t
    full_tf[idx[keep]] = tf[keep]
    return full_tt, full_tf, full_rt, full_rf


@settings(max_examples=150, deadline=None)
@given(
    events=streams(),
    cuts=st.lists(st.integers(0, 400), max_size=6),
    advance_first=st.booleans(),
    extra=st.integers(0, 9000),
)
def test_advance_gives_the_empty_steps_and_equals_padded_batch(
    events: dmt22.Events, cuts: list[int], advance_first: bool, extra: int
) -> None:
    """Pushes with `advance` to each packet's last time in between, then `advance` to an end:
    the batch result from t0 with every empty step before, between and after the events."""
    if len(events) == 0:
        return
    t0 = int(events.t[0]) - (1234 if advance_first else 0)
    end_time = int(events.t[-1]) + 1 + extra
    end = t0 + (end_time - t0) // 2000 * 2000  # the steps ending by end_time
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    t_acc = dmt22.features.TbrAccumulator(
        events.width, events.height, dt_bin_us=500, bits=4, t0_us=t0
    )
    r_acc = dmt22.features.RoiAccumulator(
        events.width, events.height, step_us=2000, t0_us=t0, min_events=3
    )
    out: list[list[np.ndarray]] = [[], [], [], []]

    def take(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> None:
        for k, v in enumerate((*a, *b)):
            out[k].append(v)

    take(t_acc.advance(t0), r_acc.advance(t0))
    for a, b in itertools.pairwise(bounds):
        take(t_acc.push(events[a:b]), r_acc.push(events[a:b]))
        if b > a:
            last = int(events.t[b - 1])
            take(t_acc.advance(last), r_acc.advance(last))
    take(t_acc.advance(end_time), r_acc.advance(end_time))
    expected = _padded_batch(events, t0, end)
    for got, want in zip(out, expected, strict=True):
        np.testing.assert_array_equal(np.concatenate(got).reshape(want.shape), want)
    # nothing before the time reached is accepted any more
    with pytest.raises(ValueError, match=r"earlier|before|order"):
        r_acc.push(dmt22.Events([0], [0], [end_time - 1], [True], events.width, events.height))


def test_roi_follows_the_hand_on_real_data(edat24: tuple[str, dmt22.Events]) -> None:
    name, events = edat24
    kept = dmt22.filters.apply(events)
    times, feats = roi(kept)
    assert np.all(np.diff(times) == 30_000)
    valid = feats[:, 2] > 0
    if name == "idle":
        assert valid.mean() < 0.5
        return
    assert valid.mean() > 0.8
    checked = 0
    for k in np.flatnonzero(valid):
        cx, cy, side, _ = feats[k]
        lo, hi = np.searchsorted(kept.t, [times[k], times[k] + 30_000])
        if hi - lo < 300:
            continue  # sparse windows give wide ROIs by design (first to last edge)
        checked += 1
        x, y = kept.x[lo:hi].astype(float), kept.y[lo:hi].astype(float)
        inside = (abs(x - cx) <= side / 2) & (abs(y - cy) <= side / 2)
        # the ROI holds the bulk of the window's events and sits on their centroid
        assert inside.mean() > 0.4
        assert abs(x[inside].mean() - cx) < side / 4
        assert abs(y[inside].mean() - cy) < side / 4
    assert checked >= 5


def test_tbr_bits_on_real_data() -> None:
    events = dmt22.io.read(edat24_path("pick"))
    times, frames = tbr(events)
    # every event sets its bit: the popcount of all frames equals the distinct (pixel, bin) pairs
    bins = (events.t - events.t[0]) // 3750
    distinct = len(np.unique(bins * 43200 + events.y.astype(np.int64) * 240 + events.x))
    assert int(np.unpackbits(frames).sum()) == distinct
    assert frames.shape == (len(times), 180, 240)
    _, alex = tbr(events, crop="alexnet")
    assert alex.shape == (len(times), 227, 227)
    np.testing.assert_array_equal(alex[:, 23:203, :], frames[:, :, 6:233])
    assert alex[:, :23].max() == 0


def test_mirror_is_an_involution_and_commutes_with_roi() -> None:
    events = dmt22.io.read(edat24_path("place"))
    assert mirror(mirror(events)).equals(events)
    _, direct = roi(mirror(events))
    _, mirrored = roi(events)
    same = np.isclose(direct, mirror_roi(mirrored)).all(axis=1)
    assert same.mean() > 0.9
    np.testing.assert_array_equal(direct[:, 1:3][same], mirrored[:, 1:3][same])
    # each step that differs is one where the densest-window choice had a tie (the first of
    # equal windows is taken, and mirroring reverses their order)
    t0 = int(events.t[0])
    for k in np.flatnonzero(~same):
        lo, hi = np.searchsorted(events.t, [t0 + k * 30_000, t0 + (k + 1) * 30_000])
        assert _densest_window_ties(events.x[lo:hi], events.y[lo:hi], 240, 180), k


def _densest_window_ties(x: np.ndarray, y: np.ndarray, width: int, height: int) -> bool:
    """Whether the ROI rule (edge 2, min 50 events) chose among equal windows in one window."""
    if len(x) < 50:
        return False
    cols = np.bincount(x, minlength=width)
    rows = np.bincount(y, minlength=height)
    ex, ey = _edges(cols.tolist(), 2), _edges(rows.tolist(), 2)
    if ex is None or ey is None:
        return False
    (x0, x1), (y0, y1) = ex, ey
    wx, wy = x1 - x0 + 1, y1 - y0 + 1
    if wx == wy:
        return False
    counts, a, b, length = (cols, x0, x1, wy) if wx > wy else (rows, y0, y1, wx)
    totals = [int(counts[s : s + length].sum()) for s in range(a, b - length + 2)]
    return totals.count(max(totals)) > 1


def test_step_labels() -> None:
    segs = [Segment("Idle", 0, 45_000), Segment("PickUp", 45_000, 100_000)]
    times = np.array([0, 30_000, 60_000, 90_000, 120_000])
    labels = step_labels(times, 30_000, segs)
    # [30k, 60k): 15k Idle vs 15k PickUp, a tie: the segment that starts first (Idle)
    assert labels.tolist() == [4, 4, 0, 0, -1]
    with pytest.raises(Dmt22Error, match="unknown class 'Wave'"):
        step_labels(times, 30_000, [Segment("Wave", 0, 10)])


def test_cli_features(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from dmt22.cli import main

    out, fig = tmp_path / "roi.npz", tmp_path / "roi.png"
    src = str(edat24_path("place"))
    assert (
        main(["features", src, "--kind", "roi", "--filter", "-o", str(out), "--plot", str(fig)])
        == 0
    )
    with np.load(out) as data:
        times, feats = roi(dmt22.filters.apply(dmt22.io.read(src)))
        np.testing.assert_array_equal(data["times_us"], times)
        np.testing.assert_array_equal(data["features"], feats)
    assert fig.read_bytes()[:4] == b"\x89PNG"
    tout = tmp_path / "tbr.npz"
    assert main(["features", src, "--kind", "tbr", "--crop", "alexnet", "-o", str(tout)]) == 0
    with np.load(tout) as data:
        assert data["frames"].shape[1:] == (227, 227)
    assert "tbr" in capsys.readouterr().out


def test_accumulators_reject_bad_packets_and_stay_as_they_were() -> None:
    from helpers import random_stream

    events = random_stream(400_000, seed=8)
    head, tail = events[:1000], events[1000:]
    for make in (
        lambda: dmt22.features.TbrAccumulator(dt_bin_us=500, bits=4),
        lambda: dmt22.features.RoiAccumulator(step_us=2000, min_events=3),
    ):
        acc, clean = make(), make()
        acc.push(head)
        clean.push(head)
        bad_x = tail.x.copy()
        bad_x[300_000] = 240
        bad = {"x": bad_x, "y": tail.y, "t": tail.t, "p": tail.p}
        with pytest.raises(ValueError, match=r"x\[300000\] = 240"):
            acc._acc.push(dmt22.Events._trusted(bad_x, tail.y, tail.t, tail.p, 240, 180))
        with pytest.raises(ValueError, match="outside the sensor"):
            acc.push(bad)
        with pytest.raises(ValueError, match="earlier than the last event"):
            acc.push(head)
        a, b = acc.push(tail), clean.push(tail)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
