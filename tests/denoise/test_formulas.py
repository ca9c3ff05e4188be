"""Denoising scores on values where the right formula and its likely wrong neighbours differ.

Every expected number is worked out here from the metric's definition, never read back from
the object under test: asymmetric counts (TP != FP, TN != FN), ROC points out of order, origin
codes on both sides of the range's end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from dmt22.denoise import metrics, scoring
from dmt22.denoise.metrics import Scores
from dmt22.events import ORIGINS


def test_rates_of_asymmetric_counts() -> None:
    # 8 signal kept, 2 noise kept, 5 noise removed, 4 signal removed: no two counts equal
    s = Scores(tp=8, fp=2, tn=5, fn=4)
    assert s.tpr == pytest.approx(8 / 12)  # kept / signal
    assert s.tnr == pytest.approx(5 / 7)  # removed / noise
    assert s.fpr == pytest.approx(2 / 7)
    assert s.precision == pytest.approx(8 / 10)  # signal among the kept
    # BR (jAER's NoiseTesterFilter): the harmonic mean 2 r p / (r + p) of TPR and precision
    r, p = 8 / 12, 8 / 10
    assert s.br == pytest.approx(2 * r * p / (r + p))
    assert s.br == pytest.approx(8 / 11)  # the same, as 2 TP / (2 TP + FP + FN)


def test_snr_in_db_has_the_sign_of_tp_over_fp() -> None:
    # DVSCLEAN's SNR = 10 log10(TP / FP): 10 signal events kept for 1 noise event is +10 dB
    assert Scores(tp=10, fp=1, tn=0, fn=0).snr_db == pytest.approx(10.0)
    assert Scores(tp=1, fp=100, tn=0, fn=0).snr_db == pytest.approx(-20.0)
    assert Scores(tp=3, fp=0, tn=1, fn=0).snr_db == math.inf
    assert Scores(tp=0, fp=3, tn=0, fn=1).snr_db == -math.inf
    assert math.isnan(Scores(tp=0, fp=0, tn=2, fn=2).snr_db)


def test_scores_count_from_the_mask_and_origin_codes() -> None:
    # origin codes: 0 signal, anything > 0 noise
    labels = np.array([0, 0, 0, 1, 2, 0, 5, 1, 0])
    keep = np.array([1, 1, 0, 1, 0, 0, 0, 1, 1], bool)
    s = metrics.scores(keep, labels)
    # signal at 0, 1, 2, 5, 8 (kept 0, 1, 8); noise at 3, 4, 6, 7 (kept 3, 7)
    assert (s.tp, s.fp, s.tn, s.fn) == (3, 2, 2, 2)
    # bool labels say True = signal
    s = metrics.scores(keep, labels == 0)
    assert (s.tp, s.fp, s.tn, s.fn) == (3, 2, 2, 2)
    with pytest.raises(ValueError, match=">= 0"):
        metrics.scores(keep, np.r_[labels[:-1], -1])


def test_auc_sorts_the_points_by_fpr() -> None:
    # the trapezoidal area of the ROC through (0, 0), the points in FPR order, (1, 1) (DND21):
    # (0,0) (0.2,0.9) (0.5,0.6) (1,1): 0.2 * 0.45 + 0.3 * 0.75 + 0.5 * 0.8 = 0.715. The points
    # are given neither in FPR nor in TPR order, and TPR falls where FPR rises, so an order by
    # TPR gives another area (0.685); the second set is in neither order as given.
    assert metrics.auc([0.5, 0.2], [0.6, 0.9]) == pytest.approx(0.715)
    assert metrics.auc([0.5, 0.9, 0.2], [0.6, 0.95, 0.9]) == pytest.approx(
        0.2 * 0.45 + 0.3 * 0.75 + 0.4 * 0.775 + 0.1 * 0.975
    )


def test_auc_takes_the_upper_point_last_among_equal_fpr() -> None:
    # two points at FPR 0.2: the curve climbs from (0.2, 0.1) to (0.2, 0.8) there, so the area
    # is 0.2 * 0.05 + 0 + 0.8 * 0.9 = 0.73 (in the other order it would be 0.2 * 0.4 + 0.8 * 0.55)
    assert metrics.auc([0.2, 0.2], [0.8, 0.1]) == pytest.approx(0.73)
    # no points: the chance diagonal
    assert metrics.auc([], []) == pytest.approx(0.5)


def _codes(*codes: int) -> np.ndarray:
    return np.array(codes, np.int64)


def test_origin_codes_past_the_last_origin_are_refused() -> None:
    import dmt22

    last = len(ORIGINS) - 1
    ev = dmt22.Events(np.arange(3), np.zeros(3, int), np.arange(3) * 10, np.ones(3, int), 8, 8)
    # the last code is an origin: scored, counted under its name
    got = scoring.score(ev, _codes(0, last, 1))
    assert got.counts[ORIGINS[last]][0] == 1
    # one past it is not: refused, never dropped from the counts
    with pytest.raises(ValueError, match="origin codes must be in"):
        scoring.score(ev, _codes(0, last + 1, 1))
    with pytest.raises(ValueError, match="origin codes must be in"):
        scoring.score(ev, _codes(0, -1, 1))
    keep = np.ones(3, bool)
    with pytest.raises(ValueError, match="origin codes must be in"):
        scoring.score_mask(keep, _codes(0, last + 1, 1))
    with pytest.raises(ValueError, match="origin has shape"):
        scoring.score_mask(keep, _codes(0, 1))


def test_per_origin_rates_by_hand() -> None:
    origin = _codes(0, 0, 0, 0, 1, 1, 1, 2, 2, 0)
    keep = np.array([1, 1, 1, 0, 1, 0, 0, 1, 1, 0], bool)
    got = scoring.score_mask(keep, origin.astype(np.uint8))
    # signal: 5 events, 3 kept -> 0.6 kept; leak: 3, 1 kept -> 2/3 removed; shot: 2, both kept
    assert got.counts["signal"] == (5, 3)
    assert got.counts["leak"] == (3, 1)
    assert got.counts["shot"] == (2, 2)
    assert got.per_origin["signal"] == pytest.approx(0.6)
    assert got.per_origin["leak"] == pytest.approx(2 / 3)
    assert got.per_origin["shot"] == pytest.approx(0.0)
    assert math.isnan(got.per_origin["hot"])
    # the totals over every noise kind: noise 5, kept 3
    assert (got.tp, got.fp, got.tn, got.fn) == (3, 3, 2, 2)
    assert sum(n for n, _ in got.counts.values()) == len(origin)
