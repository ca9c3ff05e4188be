"""Normalisation and windows of the datasets, against expectations computed here from the inputs.

The statistics are the population mean and std (``ddof=0``) of the training split only; the
expected values are worked out by hand or from the corpus files read by the test itself, never
read back from the dataset.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dmt22 import io
from dmt22.features.pipeline import Pipeline
from dmt22.learn.corpus import Steps, discover
from helpers import require

torch = require("torch", "dmt22[train]")

from dmt22.learn.data import (
    CorpusWindows,
    StepWindows,
    feature_stats,
    grey_stats,
    tile,
)

pytestmark = pytest.mark.torch


def test_feature_stats_by_hand() -> None:
    x = np.array([[1, 10, 0, 2], [3, 10, 0, 4], [8, 10, 0, 9]], np.float32)
    mean, std = feature_stats(x)
    np.testing.assert_allclose(mean, [4, 10, 0, 5])
    # population std: sqrt(((1-4)^2 + (3-4)^2 + (8-4)^2) / 3) = sqrt(26 / 3); a constant
    # feature gets the floor 1e-3
    np.testing.assert_allclose(std, [math.sqrt(26 / 3), 1e-3, 1e-3, math.sqrt(26 / 3)])


def test_grey_stats_of_a_histogram_by_hand() -> None:
    hist = np.zeros(256, np.int64)
    hist[0], hist[255] = 3, 1  # three black pixels, one white
    mean, std = grey_stats(hist)
    # a two-level distribution, share p = 1/4 at 255: mean 255 p, std 255 sqrt(p (1 - p))
    np.testing.assert_allclose(mean, [63.75])
    np.testing.assert_allclose(std, [255 * math.sqrt(0.25 * 0.75)])
    hist[:] = 0
    hist[7] = 10
    np.testing.assert_allclose(grey_stats(hist), ([7.0], [1e-3]))


def test_tile_covers_every_step() -> None:
    def steps(n: int) -> tuple[Steps, bool]:
        return Steps("r", np.arange(n), np.zeros((n, 4), np.float32), np.zeros(n, np.int8)), False

    assert tile([steps(10)], 4) == [(0, 0), (0, 4), (0, 8)]
    assert tile([steps(8)], 4) == [(0, 0), (0, 4)]  # exactly two windows, no empty third
    assert tile([steps(3)], 4) == [(0, 0)]
    assert tile([steps(9), steps(5)], 4, stride=3) == [
        (0, 0), (0, 3), (0, 6), (1, 0), (1, 3)
    ]  # fmt: skip


def test_step_windows_normalise_pad_and_mirror() -> None:
    f = np.array([[10, 20, 1, 4], [12, 24, 2, 8], [14, 28, 3, 12]], np.float32)
    labels = np.array([0, 2, 1], np.int8)
    steps = Steps("r", np.arange(3) * 30_000, f, labels)
    pipe = Pipeline("roi", width=40, height=30, filters=None).with_normalisation(
        [12, 24, 2, 8], [2, 4, 1, 4]
    )
    ds = StepWindows([(steps, False), (steps, True)], [(0, 1), (1, 0)], 4, pipe)
    x, y = ds[0]
    # steps 1 and 2, then two steps of padding (x 0, label -1)
    np.testing.assert_allclose(x.numpy(), [[0, 0, 0, 0], [1, 1, 1, 1], [0, 0, 0, 0], [0, 0, 0, 0]])
    assert y.tolist() == [2, 1, -1, -1]
    # mirrored: centre x -> width - 1 - x (39 - 10 = 29) before the normalisation
    x, y = ds[1]
    np.testing.assert_allclose(x.numpy()[:3, 0], [(29 - 12) / 2, (27 - 12) / 2, (25 - 12) / 2])
    np.testing.assert_allclose(x.numpy()[:3, 1:], (f[:, 1:] - [24, 2, 8]) / [4, 1, 4])
    # TBR: one grey mean and std for every pixel
    frames = np.array([[[0, 100], [50, 200]]], np.uint8)
    tbr = Pipeline("tbr", width=2, height=2, filters=None).with_normalisation([50], [25])
    one = Steps("f", np.zeros(1, np.int64), frames, np.zeros(1, np.int8))
    x, _ = StepWindows([(one, True)], [(0, 0)], 1, tbr)[0]
    np.testing.assert_allclose(x.numpy()[0], [[2, -2], [6, 0]])  # mirrored left-right


def _in_memory(corpus: Path, ids: tuple[str, ...], pipe: Pipeline) -> np.ndarray:
    recs = {r.id: r for r in discover(corpus)}
    return np.concatenate([pipe.steps(io.read(recs[i].path))[1] for i in ids])


def test_every_split_is_normalised_with_the_training_split(
    tiny_corpus: Path, tmp_path: Path
) -> None:
    kw = {"protocol": "s5-right", "repeats": 1, "window_steps": 32}
    ds = CorpusWindows(tiny_corpus, "test", cache=tmp_path / "cache", **kw)  # type: ignore[arg-type]
    assert ds.config.mirror  # the default: the training split with its mirrored copies
    raw = Pipeline("roi", width=ds.pipeline.width, height=ds.pipeline.height)
    plain = _in_memory(tiny_corpus, ds.fold.train, raw).astype(np.float64)
    mirrored = plain.copy()
    mirrored[:, 0] = raw.width - 1 - mirrored[:, 0]  # centre x of the mirrored events
    train = np.concatenate([plain, mirrored])
    mean, std = train.mean(axis=0), np.maximum(train.std(axis=0), 1e-3)
    test = _in_memory(tiny_corpus, ds.fold.test, raw).astype(np.float64)
    # the test split's own statistics differ, so a dataset normalised with them would show
    assert not np.allclose(test.mean(axis=0), mean, rtol=1e-3)
    np.testing.assert_allclose(ds.pipeline.mean, mean, rtol=1e-5)
    np.testing.assert_allclose(ds.pipeline.std, std, rtol=1e-5)
    x, _ = ds[0]
    n = min(len(x), len(test))
    first = _in_memory(tiny_corpus, ds.fold.test[:1], raw)[:n]
    np.testing.assert_allclose(x.numpy()[:n], (first - mean) / std, rtol=1e-4, atol=1e-4)
