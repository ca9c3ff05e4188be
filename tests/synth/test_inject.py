"""Injected noise (DND21's protocol, Guo & Delbruck 2022): the properties its options promise.

The options are given asymmetric values (an ON share far from 1/2, a non-square sensor), so an
inverted share or swapped axes cannot pass.
"""

from __future__ import annotations

import math

import dmt22
import numpy as np
import pytest
from dmt22.synth import inject

W, H = 48, 20  # not square: x reaches past the height
T0 = 500_000  # the recording's first event (us)


def _recording() -> dmt22.Events:
    # a few events of the recording, 4 s apart at the ends (from 0.5 s): the noise covers them
    t = np.array([0, 1_000_000, 2_000_000, 3_999_999]) + T0
    return dmt22.Events(np.array([1, 40, 2, 47]), np.array([0, 19, 3, 5]), t, np.ones(4, int), W, H)


@pytest.mark.parametrize("on", [0.9, 0.2])
def test_the_leak_on_share_is_the_option(on: float) -> None:
    inj = inject.inject_noise(_recording(), leak_hz=5.0, shot_hz=0.0, leak_on_fraction=on, seed=3)
    leak = inj.origin == inject.LEAK
    n = int(leak.sum())
    # 5 Hz x 960 pixels x 4 s: about 19 200 leak events, every one a Bernoulli(on) polarity
    assert n > 10_000
    share = float(inj.events.p[leak].mean())
    assert abs(share - on) < 5 * math.sqrt(on * (1 - on) / n)
    assert not (inj.origin == inject.SHOT).any()


def test_shot_noise_is_per_pixel_and_of_either_polarity() -> None:
    inj = inject.inject_noise(_recording(), leak_hz=0.0, shot_hz=2.0, seed=4)
    shot = inj.origin == inject.SHOT
    n = int(shot.sum())
    expected = 2.0 * W * H * 4.0  # Hz per pixel x pixels x seconds
    assert abs(n - expected) < 5 * math.sqrt(expected)
    share = float(inj.events.p[shot].mean())
    assert abs(share - 0.5) < 5 * math.sqrt(0.25 / n)
    # uniform over the whole non-square sensor: x covers the width, y the height
    assert inj.events.x[shot].max() > H
    assert inj.events.y[shot].max() < H
    assert inj.events.x[shot].max() < W


def test_injection_keeps_the_recording_and_labels_it_signal() -> None:
    rec = _recording()
    inj = inject.inject_noise(rec, leak_hz=1.0, shot_hz=1.0, seed=1)
    own = inj.origin == inject.SIGNAL
    assert int(own.sum()) == len(rec)
    np.testing.assert_array_equal(inj.events.x[own], rec.x)
    np.testing.assert_array_equal(inj.events.y[own], rec.y)
    np.testing.assert_array_equal(inj.events.t[own], rec.t)
    # the noise lies inside the recording's span, all in time order
    assert inj.events.t.min() == T0
    assert inj.events.t.max() <= T0 + 3_999_999
    noise = inj.events.t[~own]
    # spread over the whole span: both halves hold about as much noise
    assert abs(int((noise < T0 + 2_000_000).sum()) - len(noise) / 2) < 5 * np.sqrt(len(noise))
    assert np.all(np.diff(inj.events.t) >= 0)
    assert set(np.unique(inj.origin)) == {inject.SIGNAL, inject.LEAK, inject.SHOT}
