"""The motion frame of ROI features, its mirror and the scale / shift augmentation."""

from __future__ import annotations

import itertools

import dmt22
import numpy as np
import pytest
from dmt22.features import frames
from dmt22.features.pipeline import Pipeline
from helpers import edat24_path
from hypothesis import given, settings
from hypothesis import strategies as st


def _reference_motion(roi: np.ndarray, step_us: int) -> np.ndarray:
    """The motion frame written out step by step from its definition."""
    a = 1 - np.exp(-step_us / frames.MOTION_TAU_US)
    out = np.zeros((len(roi), 6))
    mean = roi[0, :2].astype(np.float64)
    last = roi[0, :2].astype(np.float64)
    for i, (x, y, side, active) in enumerate(roi.astype(np.float64)):
        mean = mean + a * (np.array([x, y]) - mean)
        out[i] = [x - last[0], y - last[1], x - mean[0], y - mean[1], side, active]
        last = np.array([x, y])
    return out


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 60), st.lists(st.integers(0, 59), max_size=5), st.integers(0, 2**32 - 1))
def test_motion_frame_of_split_steps_is_that_of_all(n: int, cuts: list[int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    roi = rng.uniform(0, 240, (n, 4)).astype(np.float32)
    want = _reference_motion(roi, 30_000)
    np.testing.assert_allclose(frames.to_motion(roi, 30_000), want, rtol=1e-5, atol=1e-3)
    stream = frames.MotionFrame(30_000)
    edges = [0, *sorted(c for c in cuts if c < n), n]
    parts = [stream.push(roi[a:b]) for a, b in itertools.pairwise(edges)]
    np.testing.assert_array_equal(np.concatenate(parts), frames.to_motion(roi, 30_000))


def test_motion_pipeline_streams_as_it_batches_and_moves_with_the_bench() -> None:
    events = dmt22.io.read(edat24_path("pick"))
    pipe = Pipeline("roi", events.width, events.height, roi_frame="motion")
    times, feats = pipe.steps(events)
    assert feats.shape == (len(times), 6)
    sensor = Pipeline("roi", events.width, events.height)
    np.testing.assert_array_equal(feats, frames.to_motion(sensor.steps(events)[1], 30_000))
    stream = pipe.stream()
    chunks = [stream.push(events[i : i + 40_000]) for i in range(0, len(events), 40_000)]
    chunks.append(stream.finish())
    np.testing.assert_array_equal(np.concatenate([c[1] for c in chunks]), feats)
    # the bench 12 pixels to the right: the sensor frame moves, the motion frame does not
    # (where the ROI sees all of it: not next to the edges)
    x = events.x.astype(np.int32) + 12
    keep = x < events.width
    moved = dmt22.Events(
        x[keep].astype(np.uint16), events.y[keep], events.t[keep], events.p[keep], 240, 180
    )
    _, mf = Pipeline("roi", 240, 180, filters=None, roi_frame="motion").steps(moved)
    _, mf0 = Pipeline("roi", 240, 180, filters=None, roi_frame="motion").steps(events)
    _, sf = Pipeline("roi", 240, 180, filters=None).steps(moved)
    _, sf0 = Pipeline("roi", 240, 180, filters=None).steps(events)
    inside = (sf0[:, 0] > 40) & (sf0[:, 0] < 180) & (sf0[:, 2] > 0)
    assert inside.sum() > 20
    assert np.median(np.abs(sf[inside, 0] - sf0[inside, 0] - 12)) <= 1
    assert np.median(np.abs(mf[inside, 0] - mf0[inside, 0])) <= 1


def test_mirror_of_steps_is_the_steps_of_the_mirror() -> None:
    events = dmt22.io.read(edat24_path("screw"))
    pipe = Pipeline("roi", events.width, events.height, filters=None)
    _, direct = pipe.steps(dmt22.features.mirror(events))
    _, feats = pipe.steps(events)
    same = np.isclose(direct, pipe.mirror(feats), atol=1e-3).all(axis=1)
    assert same.mean() > 0.9  # ties of the densest window differ (features.mirror_roi)
    # the motion frame of mirrored sensor steps is the mirror of their motion frame
    motion = Pipeline("roi", events.width, events.height, filters=None, roi_frame="motion")
    np.testing.assert_allclose(
        motion.mirror(frames.to_motion(feats, 30_000)),
        frames.to_motion(pipe.mirror(feats), 30_000),
        atol=1e-3,
    )
    np.testing.assert_array_equal(pipe.mirror(pipe.mirror(feats)), feats)


def test_scale_shift_moves_and_scales_the_geometry() -> None:
    f = np.array([[119.5, 89.5, 10.0, 50.0], [129.5, 89.5, 20.0, 40.0]], np.float32)
    out = frames.scale_shift(f.copy(), "sensor", 240, 180, 2.0, (3.0, -4.0))
    np.testing.assert_allclose(out, [[122.5, 85.5, 20, 50], [142.5, 85.5, 40, 40]])
    m = np.array([[1.0, -2.0, 3.0, 4.0, 10.0, 50.0]], np.float32)
    out = frames.scale_shift(m.copy(), "motion", 240, 180, 0.5, (30.0, 30.0))
    np.testing.assert_allclose(out, [[0.5, -1.0, 1.5, 2.0, 5.0, 50.0]])


def test_a_motion_pipeline_round_trips_and_old_ones_read_as_sensor() -> None:
    pipe = Pipeline("roi", roi_frame="motion").with_normalisation([0.0] * 6, [1.0] * 6)
    assert Pipeline.from_dict(pipe.to_dict()) == pipe
    old = Pipeline("roi").to_dict()
    del old["roi_frame"]
    assert Pipeline.from_dict(old).roi_frame == "sensor"
    with pytest.raises(ValueError, match="roi_frame"):
        Pipeline("tbr", roi_frame="motion")
    with pytest.raises(ValueError, match="roi_frame"):
        Pipeline("roi", roi_frame="bench")


def test_model_metadata_with_an_unknown_frame_or_wrong_width_is_refused() -> None:
    from dmt22 import _schema
    from dmt22.errors import BadModelError

    good = Pipeline("roi", roi_frame="motion").with_normalisation([0.0] * 6, [1.0] * 6)
    assert _schema.check_pipeline(good.to_dict(), "m") is not None
    with pytest.raises(BadModelError) as e:
        _schema.check_pipeline({**good.to_dict(), "roi_frame": "bench"}, "m")
    assert e.value.key == "pipeline.roi_frame"
    with pytest.raises(BadModelError) as e:  # 6 motion features need 6 normalisation values
        _schema.check_pipeline({**good.to_dict(), "mean": [0.0] * 4, "std": [1.0] * 4}, "m")
    assert e.value.key == "pipeline.mean"
