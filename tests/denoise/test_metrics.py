"""dmt22.denoise.metrics against direct numpy versions of the formulas, and the noise injection."""

from __future__ import annotations

import math

import dmt22
import numpy as np
import pytest
import reference_baselines as ref
from dmt22.denoise import metrics
from dmt22.synth import inject
from helpers import edat24_path, random_stream
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=80, deadline=None)
@given(
    width=st.integers(1, 30),
    height=st.integers(1, 20),
    n=st.integers(0, 600),
    seed=st.integers(0, 2**32 - 1),
    packet=st.integers(2, 200),
)
def test_esr_and_mesr_match_the_formula(
    width: int, height: int, n: int, seed: int, packet: int
) -> None:
    rng = np.random.default_rng(seed)
    # a few hot pixels so counts vary a lot between pixels
    x = np.where(rng.random(n) < 0.3, 0, rng.integers(0, width, n))
    y = np.where(rng.random(n) < 0.3, 0, rng.integers(0, height, n))
    ev = dmt22.Events(x, y, np.arange(n), rng.random(n) < 0.5, width, height)
    want = ref.esr(x, y, width, height)
    got = metrics.esr(ev)
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    want_m = ref.mesr(x, y, width, height, packet)
    got_m = metrics.mesr(ev, packet)
    assert (math.isnan(got_m) and math.isnan(want_m)) or got_m == pytest.approx(want_m, rel=1e-9)
    assert len(metrics.esr_packets(ev, packet)) == n // packet


def test_mesr_on_edat24_and_sensor_override(edat24: tuple[str, dmt22.Events]) -> None:
    _, ev = edat24
    x, y = ev.x[:90_000], ev.y[:90_000]
    assert metrics.mesr(ev[:90_000]) == pytest.approx(ref.mesr(x, y, 240, 180), rel=1e-9)
    # pixels without events add (1 - M/N)^0 = 1 to the sum, so K cancels out of L_N
    big = metrics.esr(ev[:30_000], width=346, height=260)
    assert big == pytest.approx(ref.esr(x[:30_000], y[:30_000], 346, 260), rel=1e-9)
    assert big == pytest.approx(metrics.esr(ev[:30_000]), rel=1e-9)
    with pytest.raises(ValueError, match="packet_events"):
        metrics.mesr(ev, 1)


def test_scores_by_hand() -> None:
    mask = np.array([1, 1, 1, 0, 0, 1, 0], bool)
    origin = np.array([0, 0, 2, 0, 1, 1, 3])
    s = metrics.scores(mask, origin)
    assert (s.tp, s.fp, s.tn, s.fn) == (2, 2, 2, 1)
    assert s.tpr == pytest.approx(2 / 3)
    assert s.tnr == pytest.approx(0.5)
    assert s.precision == pytest.approx(0.5)
    assert s.br == pytest.approx(2 * (2 / 3) * 0.5 / (2 / 3 + 0.5))
    assert s.snr_db == pytest.approx(0.0)
    assert metrics.scores(mask, origin == 0) == s
    assert metrics.scores(np.array([True]), np.array([0])).snr_db == math.inf
    assert math.isnan(metrics.scores(np.array([False]), np.array([0])).snr_db)
    with pytest.raises(ValueError, match="shape"):
        metrics.scores(mask, origin[:3])


def test_auc_of_known_curves() -> None:
    assert metrics.auc([0.0], [1.0]) == pytest.approx(1.0)
    assert metrics.auc([0.5], [0.5]) == pytest.approx(0.5)
    assert metrics.auc([0.5, 0.1], [0.9, 0.5]) == pytest.approx(
        0.1 * 0.5 / 2 + 0.4 * (0.5 + 0.9) / 2 + 0.5 * (0.9 + 1) / 2
    )


@pytest.mark.parametrize("method", ["chain", "stcf", "baf", "dwf"])
def test_roc_sweeps_the_main_parameter(method: str) -> None:
    inj = inject.inject_noise(random_stream(20_000, seed=2), leak_hz=0.5, shot_hz=2.0, seed=1)
    r = metrics.roc(inj.events, inj.origin, method, values=[1, 5, 300, 30_000])
    assert r.parameter == metrics.MAIN_PARAMETER[method]
    assert len(r.scores) == 4
    mask = dmt22.filters.keep_mask(inj.events, method=method, **{r.parameter: 300})
    assert r.scores[2] == metrics.scores(mask, inj.origin)
    assert 0.0 <= r.auc <= 1.0


def test_injection_is_labelled_and_at_the_rates() -> None:
    ev = dmt22.io.read(edat24_path("pick"))
    inj = inject.inject_noise(ev, leak_hz=0.2, shot_hz=1.0, seed=5)
    span_s = (ev.t[-1] - ev.t[0] + 1) / 1e6
    counts = np.bincount(inj.origin, minlength=3)
    assert counts[0] == len(ev)
    # Poisson counts: within 5 sigma of the expected rate x pixels x seconds
    for code, hz in ((inject.LEAK, 0.2), (inject.SHOT, 1.0)):
        expected = hz * 240 * 180 * span_s
        assert abs(counts[code] - expected) < 5 * math.sqrt(expected) + 0.05 * expected
    assert np.all(np.diff(inj.events.t) >= 0)
    # the recording's own events survive unchanged and in order
    own = inj.origin == 0
    np.testing.assert_array_equal(inj.events.t[own], ev.t)
    np.testing.assert_array_equal(inj.events.x[own], ev.x)
    again = inject.inject_noise(ev, leak_hz=0.2, shot_hz=1.0, seed=5)
    np.testing.assert_array_equal(again.events.x, inj.events.x)
    with pytest.raises(ValueError, match="shot_hz"):
        inject.inject_noise(ev, shot_hz=-1)
