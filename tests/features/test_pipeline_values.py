"""The pipeline's crop and normalisation on values where swapped axes or a wrong formula show.

The sensor and the crop are not square and the crop cuts one axis while it pads the other, so
height and width swapped anywhere (the shape, the core's crop, ``crop_frames``) put the event
somewhere else. The positions are worked out here from the documented centred crop / pad.
"""

from __future__ import annotations

import dmt22
import numpy as np
import pytest
from dmt22.features import crop_frames
from dmt22.features.pipeline import Pipeline
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

W, H = 20, 10  # the sensor
CW, CH = 12, 14  # the crop: width 20 -> 12 (cut 4 each side), height 10 -> 14 (pad 2 each side)


def _one_event(x: int, y: int) -> dmt22.Events:
    return dmt22.Events(np.array([x]), np.array([y]), np.array([0]), np.array([1]), W, H)


def test_the_crop_is_width_by_height() -> None:
    pipe = Pipeline("tbr", width=W, height=H, filters=None, tbr_crop=(CW, CH))
    assert pipe.feature_shape == (CH, CW)
    assert Pipeline("tbr", width=W, height=H, filters=None).feature_shape == (H, W)
    _, frames = pipe.steps(_one_event(5, 3))
    assert frames.shape == (1, CH, CW)
    # x 5 - 4 cut = column 1; y 3 + 2 padded = row 5; the one event in the oldest bin = bit 0
    (rows, cols) = np.nonzero(frames[0])
    assert (rows.tolist(), cols.tolist()) == ([5], [1])
    assert frames[0, 5, 1] == 1


def test_crop_frames_centres_per_axis() -> None:
    frames = np.zeros((1, H, W), np.uint8)
    frames[0, 3, 5] = 7
    frames[0, 9, 19] = 9  # bottom right corner: cut off (column 19 - 4 = 15 >= 12)
    out = crop_frames(frames, (CW, CH))
    assert out.shape == (1, CH, CW)
    assert out[0, 5, 1] == 7
    assert int(out.sum()) == 7
    # the other way round: pad the width, cut the height
    out = crop_frames(frames, (24, 6))
    assert out.shape == (1, 6, 24)
    assert out[0, 3 - 2, 5 + 2] == 7
    assert out[0, :, :2].sum() == 0


def test_normalise_is_x_minus_mean_over_std() -> None:
    roi = Pipeline("roi", filters=None).with_normalisation([1, 2, 3, 4], [2, 4, 5, 10])
    x = np.array([[3, 10, 3, -6]], np.float32)
    np.testing.assert_allclose(roi.normalise(x), [[1.0, 2.0, 0.0, -1.0]])
    tbr = Pipeline("tbr", filters=None).with_normalisation([100], [50])
    np.testing.assert_allclose(tbr.normalise(np.array([[0, 200, 100]], np.uint8)), [[-2, 2, 0]])
    # not learned: the identity
    np.testing.assert_array_equal(Pipeline("roi", filters=None).normalise(x), x)
    with pytest.raises(ValueError, match="std > 0"):
        Pipeline("roi", mean=(0.0,), std=(0.0,))


@given(
    frames=hnp.arrays(np.uint8, hnp.array_shapes(min_dims=1, max_dims=4, max_side=9)),
    mean=st.floats(0, 255, width=32),
    std=st.floats(0.0625, 300, width=32),
)
@settings(max_examples=200, deadline=None)
def test_tbr_normalise_in_the_core_is_numpys_float32(
    frames: np.ndarray, mean: float, std: float
) -> None:
    """TBR bytes are normalised in the core, bit-exact with numpy's float32 arithmetic."""
    pipe = Pipeline("tbr", width=W, height=H, filters=None).with_normalisation([mean], [std])
    got = pipe.normalise(frames)
    want = (frames.astype(np.float32) - np.float32(mean)) / np.float32(std)
    assert got.dtype == np.float32
    assert got.shape == frames.shape
    np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))
    # a non-contiguous view reads the same values
    np.testing.assert_array_equal(pipe.normalise(frames[::-1]), want[::-1])


def test_tbr_normalise_rejects_a_bad_normalisation() -> None:
    from dmt22 import _core

    with pytest.raises(ValueError, match="std finite and > 0"):
        _core.normalise_frames(np.zeros(3, np.uint8), 0.0, 0.0)


@given(frames=hnp.arrays(np.uint8, st.integers(0, 3000)))
@settings(max_examples=100, deadline=None)
def test_grey_histogram_in_the_core_is_numpys_bincount(frames: np.ndarray) -> None:
    from dmt22 import _core

    got = _core.grey_histogram(frames)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, np.bincount(frames, minlength=256))
