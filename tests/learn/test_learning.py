"""The classifiers learn: on the tiny CI corpus (fixed seed) RN-ROI and LRCN-TBR with the small
CNN beat the majority-class share of the test steps by a clear margin and predict several
classes, and ``Classifier.predict`` gives torch's softmax of the same model.

A model that always predicts one class, or one fed swapped feature columns, fails here.
Needs dmt22[train,onnx]; CI sets DMT22_REQUIRE_ALL=1 so a missing torch fails.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import require

torch = require("torch", "dmt22[train]")
require("onnxruntime", "dmt22[onnx]")

from dmt22 import io
from dmt22.labels import read_labels, step_labels
from dmt22.learn.config import TrainConfig
from dmt22.learn.corpus import discover
from dmt22.learn.train import Trainer, load_model
from dmt22.run.infer import Classifier

pytestmark = [pytest.mark.torch, pytest.mark.onnx]

#: a clear margin over always answering the most frequent class of the test steps
MARGIN = 0.2


def _score(labels: np.ndarray, predicted: np.ndarray) -> tuple[float, float, int]:
    """(accuracy, majority-class share, classes predicted) over the labelled steps."""
    m = labels >= 0
    y, pr = labels[m], predicted[m]
    assert len(y) > 100, "too few labelled test steps to judge"
    return float((pr == y).mean()), float(np.bincount(y).max() / len(y)), len(set(pr.tolist()))


def _check_learned(run: Path, what: str) -> float:
    with np.load(run / "seed0" / "predictions.npz") as d:
        labels, probs = d["labels"], d["probabilities"]
    acc, majority, classes = _score(labels, probs.argmax(axis=1))
    assert acc > majority + MARGIN, f"{what}: accuracy {acc:.3f}, majority share {majority:.3f}"
    assert classes >= 3, f"{what} predicts only {classes} classes"
    return acc


def test_rn_roi_learns(rn_roi_run: Path, tiny_corpus: Path) -> None:
    acc = _check_learned(rn_roi_run, "RN-ROI")
    # the exported ONNX model, through the Classifier on the raw test recordings, learned too
    clf = Classifier(rn_roi_run / "model.onnx")
    test = [r for r in discover(tiny_corpus) if r.id.startswith("subject3/right/")]
    assert len(test) == 3
    labels, predicted = [], []
    for rec in test:
        events = io.read(rec.path)
        pred = clf.predict(events)
        labels.append(step_labels(pred.times, pred.step_us, read_labels(rec.labels)))
        predicted.append(pred.labels)
    onnx_acc, majority, classes = _score(np.concatenate(labels), np.concatenate(predicted))
    assert onnx_acc == pytest.approx(acc, abs=0.02)
    assert onnx_acc > majority + MARGIN
    assert classes >= 3


def test_lrcn_tbr_with_the_small_cnn_learns(tiny_corpus: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(
        method="lrcn-tbr",
        cnn="small",
        protocol="s5-right",
        repeats=1,
        epochs=8,
        patience=8,
        hidden=16,
        window_steps=32,
        batch_size=8,
        lr=3e-3,
    )
    Trainer(tiny_corpus, tmp_path / "run", cfg, cache=tmp_path / "cache", progress=False).run()
    _check_learned(tmp_path / "run", "LRCN-TBR (small CNN)")


def test_classifier_probabilities_equal_torch_softmax(rn_roi_run: Path, tiny_corpus: Path) -> None:
    model, pipe, _ = load_model(rn_roi_run / "seed0" / "best.pt")
    clf = Classifier(rn_roi_run / "model.onnx")
    for rec in discover(tiny_corpus)[:2]:
        events = io.read(rec.path)
        times, features = pipe.steps(events)
        with torch.no_grad():
            logits = model(torch.from_numpy(pipe.normalise(features))[None])[0]
            want = torch.softmax(logits, dim=-1).numpy()
        pred = clf.predict(events)
        np.testing.assert_array_equal(pred.times, times)
        assert pred.probabilities.shape == want.shape
        assert np.abs(pred.probabilities - want).max() < 1e-5
        np.testing.assert_array_equal(pred.labels, want.argmax(axis=1))
