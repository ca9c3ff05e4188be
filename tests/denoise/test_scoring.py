"""Scoring filters against ground truth, on hand-made streams with known answers."""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from dmt22.denoise import metrics, scoring


def known_stream() -> tuple[dmt22.Events, np.ndarray]:
    # cell (0, 0): a first event (removed: first event), then support within 1.5 ms (kept);
    # cell (10, 10): one isolated event (removed); a hot pixel repeating itself (removed)
    x = [0, 1, 40, 20, 20, 20]
    y = [0, 1, 40, 20, 20, 20]
    t = [0, 100, 200, 300, 1000, 1700]
    p = [1, 1, 0, 1, 1, 1]
    origin = [0, 0, 1, 3, 3, 3]
    return dmt22.Events(x, y, t, p), np.array(origin, np.uint8)


def test_score_on_known_answers() -> None:
    e, origin = known_stream()
    s = scoring.score(e, origin)
    # kept: event 1 (signal); hot pixel repeats removed; event 0 first -> removed
    assert s.counts["signal"] == (2, 1)
    assert s.tpr == pytest.approx(0.5)
    assert s.counts["leak"] == (1, 0)
    assert s.counts["hot"] == (3, 0)
    assert s.tnr == pytest.approx(1.0)
    assert s.per_origin["hot"] == pytest.approx(1.0)
    assert np.isnan(s.per_origin["shot"])
    no_filters = scoring.score(
        e, origin, first_event=False, background_activity=False, hot_pixel=False, refractory=False
    )
    assert (no_filters.tpr, no_filters.tnr) == (1.0, 0.0)


def test_roc_points_and_auc() -> None:
    e, origin = known_stream()
    curve = metrics.roc(e, origin, "chain", values=[1, 150, 1_000_000])
    assert curve.values == [1, 150, 1_000_000]
    assert curve.tpr.tolist() == [0.0, 0.5, 0.5]
    # no noise event survives any of the three: every point at FPR 0
    assert curve.fpr.tolist() == [0.0, 0.0, 0.0]
    # the curve (0, 0), (0, 0), (0, 0.5), (0, 0.5), (1, 1): only the last trapezoid has width
    assert curve.auc == (1.0 - 0.0) * (0.5 + 1.0) / 2
    # a perfect mask: TPR 1 and TNR 1
    from dmt22.denoise.scoring import score_mask

    perfect = score_mask(origin == 0, origin)
    assert (perfect.tpr, perfect.tnr) == (1.0, 1.0)
    with pytest.raises(ValueError, match="origin has shape"):
        scoring.score(e, origin[:3])
    with pytest.raises(ValueError, match="origin codes"):
        scoring.score(e, origin + 10)


def test_cli_score_and_roc(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dmt22 import synth

    rec = synth.make_recording(
        synth.Subject.make(1, np.random.default_rng(0)),
        "right",
        "screwdriver",
        1,
        seed=5,
        duration_s=3,
    )
    path = tmp_path / "r.npz"
    dmt22.io.write(path, rec.events, extra={"origin": rec.origin})
    fig = tmp_path / "roc.png"
    assert main(["filter", str(path), "--score", "--roc", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "signal kept (TPR)" in text
    assert "flicker" in text
    assert fig.read_bytes()[:4] == b"\x89PNG"
    plain = tmp_path / "plain.npz"
    dmt22.io.write(plain, rec.events)
    assert main(["filter", str(plain), "--score"]) == 1
    assert "origin column" in capsys.readouterr().err
