"""dmt22.features.tonic inside tonic.transforms.Compose, checked against the direct calls.

Needs tonic (the dev extra); CI sets DMT22_REQUIRE_ALL=1 so a missing tonic fails.
"""

from __future__ import annotations

import pickle

import dmt22
import numpy as np
import pytest
from dmt22 import features, filters
from dmt22.features.tonic import Filter, ToRoi, ToTbr
from helpers import edat24_path, require

tonic = require("tonic", "dmt22[dev]")

TONIC_DTYPE = np.dtype([("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])


@pytest.fixture(scope="module")
def events() -> tuple[dmt22.Events, np.ndarray]:
    """An EDAT24 recording and the same events as tonic's structured array."""
    ev = dmt22.io.read(edat24_path("screw"))
    arr = np.zeros(len(ev), TONIC_DTYPE)
    arr["x"], arr["y"], arr["t"], arr["p"] = ev.x, ev.y, ev.t, ev.p
    return ev, arr


def test_filter_in_compose(events: tuple[dmt22.Events, np.ndarray]) -> None:
    ev, arr = events
    kept = tonic.transforms.Compose([Filter(subsample=2)])(arr)
    assert kept.dtype == TONIC_DTYPE
    mask = filters.keep_mask(ev, subsample=2)
    np.testing.assert_array_equal(kept, arr[mask])
    assert 0 < len(kept) < len(arr)


def test_tbr_and_roi_in_compose(events: tuple[dmt22.Events, np.ndarray]) -> None:
    ev, arr = events
    direct = filters.apply(ev)
    frames = tonic.transforms.Compose([Filter(), ToTbr()])(arr)
    _, want = features.tbr(direct)
    assert frames.dtype == np.uint8
    np.testing.assert_array_equal(frames, want)
    rois = tonic.transforms.Compose([Filter(), ToRoi()])(arr)
    _, want_roi = features.roi(direct)
    np.testing.assert_array_equal(rois, want_roi)
    cropped = ToTbr(crop="alexnet", bits=4, dt_bin_us=7500)(arr)
    np.testing.assert_array_equal(cropped, features.tbr(ev, 7500, 4, crop="alexnet")[1])


def test_mixed_with_tonic_transforms(events: tuple[dmt22.Events, np.ndarray]) -> None:
    ev, arr = events
    t_max = int(arr["t"][0]) + 600_000
    chain = tonic.transforms.Compose(
        [tonic.transforms.CropTime(max=t_max), Filter(), ToTbr(bits=8, dt_bin_us=3750)]
    )
    _, want = features.tbr(filters.apply(ev.time_slice(None, t_max + 1)))
    np.testing.assert_array_equal(chain(arr), want)


def test_picklable_and_validated(events: tuple[dmt22.Events, np.ndarray]) -> None:
    _, arr = events
    for t in (Filter(dt_ba_us=2000), ToRoi(min_events=20), ToTbr(bits=4, dt_bin_us=7500)):
        back = pickle.loads(pickle.dumps(t))
        assert back == t
        np.testing.assert_array_equal(back(arr), t(arr))
    assert Filter(dt_ba_us=2000).config["dt_ba_us"] == 2000
    with pytest.raises((TypeError, ValueError), match="bogus"):
        Filter(bogus=1)
    with pytest.raises(ValueError, match="sensor_size"):
        ToTbr(sensor_size=(240,))
    with pytest.raises(ValueError, match="bits"):
        ToTbr(bits=9)
    with pytest.raises(TypeError, match="structured array"):
        ToRoi()(np.zeros((4, 10)))
    with pytest.raises(ValueError, match="x"):
        # an event outside the sensor is named, not a crash
        ToTbr(sensor_size=(64, 64, 2))(arr)
