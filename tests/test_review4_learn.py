"""Regressions of review 4 (the learning side): what it reads and writes is checked as read.

- ``evaluate``: a fold of no test recordings is a BadFileError naming its predictions.npz
  (was exit 70); NaN or infinite probabilities, ids repeated or not the fold's test list,
  step times that are not whole numbers or go backwards, and a run.json naming a fold twice
  are refused by name (were scored, silently wrong);
- ``export``: a checkpoint's model options out of the ranges training makes them in are a
  BadFileError naming the key (were torch's plain ValueError, exit 70, or a 64 GB allocation);
  a model the model reader would refuse (classes against the head's outputs, a step outside
  1 ms..60 s, NaN weights) is refused before anything is written, and the onnxruntime
  against torch comparison does not pass NaN as equal;
- ``train``: corpus.json's sensor is checked on its way in (``[0, -1]`` was an OverflowError,
  exit 70); a recording of no events is a BadFileError naming it before any model sees a
  sequence of length 0 (was torch's RuntimeError, exit 70).

The evaluate cases need no torch and run under an address-space limit (``RLIMIT_AS``,
2 GiB); torch cannot map under it, so the export and train cases run without it, on copies
of the session's trained run (``rn_roi_run``) and corpus (``tiny_corpus``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dmt22.errors import BadFileError, BadModelError, Dmt22Error
from helpers import one_error_line, require, run_cli

# ---------------------------------------------------------------- evaluate

_TESTS = {"subject1": ["s1_a", "s1_b"], "subject2": ["s2_a"]}


def _predictions(path: Path, ids: list[str], lengths: list[int], **override: Any) -> None:
    """Write a predictions.npz as training does: steps 30 ms apart per recording."""
    n = sum(lengths)
    rng = np.random.default_rng(len(ids))
    probs = rng.dirichlet(np.ones(5), n).astype(np.float32)
    members = {
        "ids": np.array(ids),
        "offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        "times": np.concatenate([np.arange(k, dtype=np.int64) * 30_000 for k in [0, *lengths]]),
        "labels": rng.integers(0, 5, n).astype(np.int8),
        "probabilities": probs,
        **override,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **members)


def _run(root: Path, folds: list[str] | None = None) -> Path:
    """A run folder of two folds, as training leaves it (run.json and predictions.npz)."""
    names = folds or list(_TESTS)
    info = {
        "config": {"method": "rn-roi", "protocol": "loso", "filters": False, "seed": 0},
        "folds": [{"name": n, "test": _TESTS[n]} for n in names],
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "run.json").write_text(json.dumps(info))
    for name, ids in _TESTS.items():
        _predictions(root / name / "predictions.npz", ids, [7] * len(ids))
    return root


def test_a_well_formed_run_is_evaluated(tmp_path: Path) -> None:
    from dmt22.learn.evaluate import load_run

    result = load_run(_run(tmp_path / "run"))
    assert [f.fold for f in result.folds] == ["subject1", "subject2"]
    assert 0 <= result.summary()["pooled"]["accuracy"] <= 1


def test_a_fold_of_no_test_recordings_is_one_line_not_exit_70(tmp_path: Path) -> None:
    run = _run(tmp_path / "run")
    path = run / "subject1" / "predictions.npz"
    _predictions(path, [], [])
    line = one_error_line(
        run_cli(["evaluate", str(run), "--no-plots", "-o", str(tmp_path / "out")], tmp_path),
        "evaluate",
    )
    assert str(path) in line
    assert "no test recordings" in line


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, -0.5, 1.5])
def test_probabilities_that_are_not_finite_in_0_to_1_are_refused(
    tmp_path: Path, value: float
) -> None:
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "run")
    path = run / "subject1" / "predictions.npz"
    probs = np.full((14, 5), 0.2, np.float32)
    probs[3, 1] = value
    _predictions(path, _TESTS["subject1"], [7, 7], probabilities=probs)
    with pytest.raises(BadFileError, match="probabilities must be finite") as e:
        load_run(run)  # before: scored, argmax of NaN is class 0
    assert e.value.path == str(path)


def test_a_run_json_naming_a_fold_twice_is_refused(tmp_path: Path) -> None:
    from dmt22.learn.evaluate import load_run, run_folds

    run = _run(tmp_path / "run", ["subject1", "subject1"])
    with pytest.raises(BadFileError, match=r"run\.json: folds names the fold subject1 more"):
        load_run(run)  # before: "over 2 folds", one counted twice and subject2 missing
    with pytest.raises(BadFileError, match="more than once"):
        run_folds(run)  # export and train --init read the fold list the same way


@pytest.mark.parametrize(
    ("ids", "override", "message"),
    [
        (["s1_a", "s1_a"], {}, "ids name a recording more than once: s1_a"),
        (["s1_a", "../../etc/passwd"], {}, "not the fold's 2 test recordings"),
        (["s1_a"], {}, "not the fold's 2 test recordings"),
        (None, {"times": np.arange(14, dtype=np.float64) * 30_000}, "times must be whole"),
        (
            None,
            {"times": np.r_[np.arange(7) * 30_000, np.arange(7)[::-1] * 30_000]},
            r"times must increase within each recording \(step 8",
        ),
        (
            None,
            {"probabilities": np.full((14, 3), 0.3, np.float32), "labels": np.zeros(14, np.int8)},
            "3 columns",
        ),
    ],
)
def test_predictions_are_checked_against_run_json(
    tmp_path: Path, ids: list[str] | None, override: dict[str, Any], message: str
) -> None:
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "run")
    path = run / "subject1" / "predictions.npz"
    ids = ids or _TESTS["subject1"]
    lengths = [14 // len(ids)] * len(ids)
    _predictions(path, ids, lengths, **override)
    with pytest.raises(BadFileError, match=message) as e:
        load_run(run)
    assert e.value.path == str(path)


def test_each_recording_starts_its_own_times(tmp_path: Path) -> None:
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "run")  # each recording's times start again at 0: not backwards
    assert len(load_run(run).folds[0].times) == 2


# ---------------------------------------------------------------- model options (no torch)


@pytest.mark.parametrize(
    ("options", "key"),
    [
        ({"hidden": 0}, "hidden"),
        ({"hidden": -3}, "hidden"),
        ({"hidden": 10**9}, "hidden"),
        ({"hidden": 8.0}, "hidden"),
        ({"hidden": True}, "hidden"),
        ({"inputs": 0}, "inputs"),
        ({"inputs": 5}, "inputs"),
        ({"cnn": "huge"}, "cnn"),
        ({"freeze_lstm": "yes"}, "freeze_lstm"),
        ({"alexnet_weights": "/etc/passwd"}, "alexnet_weights"),
    ],
)
def test_model_options_out_of_trainings_ranges_are_refused(
    options: dict[str, Any], key: str
) -> None:
    from dmt22.learn.config import TrainConfig, check_model_options

    good = TrainConfig(hidden=8).model_options()
    assert check_model_options(good, "ck.pt") == good
    with pytest.raises(BadFileError, match=rf"^ck\.pt: model_options\.{key} "):
        check_model_options({**good, **options}, "ck.pt")


def test_train_config_takes_the_hidden_sizes_the_command_line_takes() -> None:
    from dmt22.learn.config import MAX_HIDDEN, TrainConfig

    assert TrainConfig(hidden=MAX_HIDDEN).hidden == MAX_HIDDEN
    with pytest.raises(Dmt22Error, match="hidden must be at most 4096"):
        TrainConfig(hidden=10**9)


# ---------------------------------------------------------------- export


def _edited_run(rn_roi_run: Path, tmp_path: Path, edit: Any) -> Path:
    """A copy of the session's run whose first fold's best.pt went through `edit(ck)`."""
    torch = require("torch", "dmt22[train]")
    run = tmp_path / "run"
    shutil.copytree(rn_roi_run, run)
    path = run / "seed0" / "best.pt"
    ck = torch.load(path, weights_only=True)
    edit(ck)
    torch.save(ck, path)
    return run


def _json_field(field: str, key: str | None, value: Any) -> Any:
    def edit(ck: dict[str, Any]) -> None:
        if key is None:
            ck[field] = json.dumps(value)
        else:
            ck[field] = json.dumps({**json.loads(ck[field]), key: value})

    return edit


def _nan_weights(ck: dict[str, Any]) -> None:
    for k, v in ck["model"].items():
        ck["model"][k] = v.float().fill_(float("nan"))


@pytest.mark.torch
@pytest.mark.onnx
@pytest.mark.parametrize(
    ("edit", "error", "message"),
    [
        (_json_field("model_options", "hidden", 0), BadFileError, r"model_options\.hidden = 0"),
        (_json_field("model_options", "hidden", -3), BadFileError, r"model_options\.hidden"),
        (_json_field("model_options", "hidden", 10**9), BadFileError, r"1\.\.4096"),
        (_json_field("model_options", "inputs", 0), BadFileError, r"model_options\.inputs"),
        (
            _json_field("classes", None, ["PickUp", "Place", "Screw", "Hold"]),
            BadModelError,
            "the model gives 5 classes, the metadata names 4",
        ),
        (
            _json_field("pipeline", "step_us", 1),
            BadModelError,
            r"pipeline\.step_us = 1 is outside 1000\.\.60000000",
        ),
        (_nan_weights, BadModelError, "scores are not finite"),
    ],
    ids=["hidden0", "hidden-3", "hidden1e9", "inputs0", "classes4", "step1", "nan"],
)
def test_export_writes_only_models_the_reader_loads(
    rn_roi_run: Path, tmp_path: Path, edit: Any, error: type[Exception], message: str
) -> None:
    require("onnxruntime", "dmt22[onnx]")
    from dmt22.learn.export import export, fold_checkpoint

    run = _edited_run(rn_roi_run, tmp_path, edit)
    out = tmp_path / "m.onnx"
    with pytest.raises(error, match=message) as e:
        export(fold_checkpoint(run), out)  # before: exit 70, or a model classify refuses
    assert str(run / "seed0" / "best.pt") in str(e.value)
    assert not out.exists()
    assert list(tmp_path.glob("*.onnx*")) == []


@pytest.mark.torch
@pytest.mark.onnx
def test_export_of_a_bad_checkpoint_is_one_line(rn_roi_run: Path, tmp_path: Path) -> None:
    require("onnxruntime", "dmt22[onnx]")
    run = _edited_run(rn_roi_run, tmp_path, _json_field("model_options", "hidden", 0))
    proc = run_cli(["export", str(run), "-o", str(tmp_path / "m.onnx")], tmp_path, limit=None)
    assert "model_options.hidden = 0" in one_error_line(proc, "export")


@pytest.mark.torch
@pytest.mark.onnx
def test_parity_does_not_pass_nan_as_equal(rn_roi_run: Path) -> None:
    torch = require("torch", "dmt22[train]")
    from dmt22.learn.export import parity
    from dmt22.learn.train import load_model

    model, pipe, _ = load_model(rn_roi_run / "seed0" / "best.pt")
    data = (rn_roi_run / "model.onnx").read_bytes()
    assert parity(model, data, pipe) < 1e-4

    class Nan(torch.nn.Module):  # type: ignore[misc]
        def forward(self, x: Any) -> Any:
            return model(x) * float("nan")

    assert parity(Nan(), data, pipe) == float("inf")  # before: max(0.0, nan) == 0.0


# ---------------------------------------------------------------- train


def _corpus_copy(tiny_corpus: Path, tmp_path: Path) -> Path:
    root = tmp_path / "corpus"
    shutil.copytree(tiny_corpus, root)
    return root


@pytest.mark.parametrize("sensor", [[0, -1], [-1, 180], [240, 0], [1 << 40, 180], [8193, 2]])
def test_corpus_json_sensor_is_checked_on_its_way_in(
    tiny_corpus: Path, tmp_path: Path, sensor: list[int]
) -> None:
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.corpus import discover
    from dmt22.learn.experiment import Experiment

    root = _corpus_copy(tiny_corpus, tmp_path)
    manifest = root / "corpus.json"
    manifest.write_text(json.dumps({**json.loads(manifest.read_text()), "sensor": sensor}))
    for work in (lambda: discover(root), lambda: Experiment.open(root, TrainConfig())):
        with pytest.raises(BadFileError, match=r"corpus\.json: sensor .* outside 1\.\.8192") as e:
            work()  # before: an OverflowError from the core, exit 70
        assert e.value.path == str(manifest)


@pytest.mark.torch
def test_train_on_a_bad_corpus_sensor_is_one_line(tiny_corpus: Path, tmp_path: Path) -> None:
    require("torch", "dmt22[train]")
    root = _corpus_copy(tiny_corpus, tmp_path)
    manifest = root / "corpus.json"
    manifest.write_text(json.dumps({**json.loads(manifest.read_text()), "sensor": [0, -1]}))
    proc = run_cli(
        ["train", str(root), "--out", str(tmp_path / "run"), "--no-cache"], tmp_path, None
    )
    assert "corpus.json: sensor 0 x -1" in one_error_line(proc, "train")


def _emptied(root: Path) -> Path:
    """Cut the first recording of subject 1 to no events (the review's repro_07)."""
    path = sorted((root / "subject1" / "right").glob("*.npz"))[0]
    with np.load(path) as z:
        members = {k: (v[:0] if v.ndim == 1 and len(v) > 1000 else v) for k, v in z.items()}
    path.unlink()
    np.savez(path, **members)
    return path


def test_a_recording_of_no_events_is_refused_by_name(tiny_corpus: Path, tmp_path: Path) -> None:
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.corpus import FeatureStore, discover

    root = _corpus_copy(tiny_corpus, tmp_path)
    path = _emptied(root)
    rec = next(r for r in discover(root) if r.path == path)
    pipe = TrainConfig(filters=False).pipeline(240, 180)
    for cache in (None, tmp_path / "cache"):
        with pytest.raises(BadFileError, match="no steps of features") as e:
            FeatureStore(pipe, cache).load(rec)
        assert e.value.path == str(path)
    assert list((tmp_path / "cache").glob("*.steps")) == []  # nothing cached for it


@pytest.mark.torch
def test_train_with_a_recording_of_no_events_is_one_line(tiny_corpus: Path, tmp_path: Path) -> None:
    require("torch", "dmt22[train]")
    root = _corpus_copy(tiny_corpus, tmp_path)
    path = _emptied(root)
    args = ["train", str(root), "--out", str(tmp_path / "run"), "--no-cache", "--no-filters"]
    args += ["--epochs", "1", "--hidden", "8", "--window-steps", "16"]
    args += ["--windows-per-recording", "1", "--threads", "1"]
    line = one_error_line(run_cli(args, tmp_path, limit=None), "train")
    assert f"{path}: no steps of features" in line  # before: torch's RuntimeError, exit 70
