"""The torch classifiers: training, resuming, AlexNet weights, ONNX export and its parity.

Needs dmt22[train,onnx]; CI sets DMT22_REQUIRE_ALL=1 so a missing torch fails instead of skipping.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dmt22.cli import main
from dmt22.features.pipeline import Pipeline
from helpers import assert_no_machine_traces, require

torch = require("torch", "dmt22[train]")
onnxruntime = require("onnxruntime", "dmt22[onnx]")

from dmt22.learn import models
from dmt22.learn.config import TrainConfig
from dmt22.learn.export import export, fold_checkpoint
from dmt22.learn.train import Trainer, load_checkpoint, load_model

pytestmark = [pytest.mark.torch, pytest.mark.onnx]

TINY = {"hidden": 8, "window_steps": 32, "batch_size": 4, "windows_per_recording": 2}


def _train(corpus: Path, out: Path, cache: Path, **kw: object) -> Trainer:
    cfg = TrainConfig(**{**TINY, **kw})  # type: ignore[arg-type]
    t = Trainer(corpus, out, cfg, cache=cache, progress=False, resume=(out / "run.json").exists())
    t.run()
    return t


def test_training_reduces_the_loss(tiny_corpus: Path, tmp_path: Path) -> None:
    _train(
        tiny_corpus,
        tmp_path / "run",
        tmp_path / "cache",
        protocol="s5-right",
        repeats=1,
        epochs=6,
        patience=6,
        lr=1e-2,
    )
    history = json.loads((tmp_path / "run" / "seed0" / "history.json").read_text())
    assert len(history) == 6
    assert history[-1]["train_loss"] < 0.8 * history[0]["train_loss"]
    with np.load(tmp_path / "run" / "seed0" / "predictions.npz") as d:
        assert list(d["ids"]) == [
            f"subject3/right/{o}_1" for o in ("hard_disk_drive", "screwdriver", "wii_remote")
        ]
        probs = d["probabilities"]
        assert probs.shape == (d["offsets"][-1], 5)
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)


def test_resume_gives_the_uninterrupted_state(tiny_corpus: Path, tmp_path: Path) -> None:
    common = {"protocol": "s5-left", "repeats": 1, "patience": 10}
    _train(tiny_corpus, tmp_path / "straight", tmp_path / "cache", epochs=3, **common)
    _train(tiny_corpus, tmp_path / "resumed", tmp_path / "cache", epochs=1, **common)
    first = load_checkpoint(tmp_path / "resumed" / "seed0" / "last.pt")
    assert first["epoch"] == 1
    _train(tiny_corpus, tmp_path / "resumed", tmp_path / "cache", epochs=3, **common)
    a = load_checkpoint(tmp_path / "straight" / "seed0" / "last.pt")
    b = load_checkpoint(tmp_path / "resumed" / "seed0" / "last.pt")
    assert a["epoch"] == b["epoch"] == 3
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    assert json.loads(a["history"]) == json.loads(b["history"])
    # a resumed run must be the same run: another method is refused
    with pytest.raises(ValueError, match="different"):
        Trainer(
            tiny_corpus,
            tmp_path / "resumed",
            TrainConfig(**TINY, method="lrcn-tbr", protocol="s5-left", repeats=1),
            resume=True,
            cache=tmp_path / "cache",
            progress=False,
        )
    with pytest.raises(FileExistsError, match="--resume"):
        Trainer(
            tiny_corpus,
            tmp_path / "resumed",
            TrainConfig(**TINY, **common),  # type: ignore[arg-type]
            cache=tmp_path / "cache",
            progress=False,
        )


def _check_metadata(path: Path, checkpoint: Path) -> None:
    sess = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    main_meta = json.loads(meta["dmt22"])
    _, pipe, _ck = load_model(checkpoint)
    assert Pipeline.from_dict(main_meta["pipeline"]) == pipe
    assert main_meta["classes"] == ["PickUp", "Place", "Screw", "Hold", "Idle"]
    assert meta["classes"] == "PickUp,Place,Screw,Hold,Idle"
    assert meta["step_us"] == "30000"
    assert meta["sensor"] == "240x180"
    assert meta["feature_kind"] == pipe.kind
    assert json.loads(meta["normalisation"]) == {"mean": list(pipe.mean), "std": list(pipe.std)}
    assert pipe.mean
    assert all(s > 0 for s in pipe.std)
    shape = sess.get_inputs()[0].shape
    assert shape[:2] == ["batch", "steps"]
    assert shape[2:] == list(pipe.feature_shape)


@pytest.mark.parametrize("method", ["rn-roi", "lrcn-tbr"])
def test_export_matches_torch_and_describes_itself(
    tiny_corpus: Path, tmp_path: Path, method: str
) -> None:
    run = tmp_path / method
    _train(
        tiny_corpus,
        run,
        tmp_path / "cache",
        method=method,
        protocol="s5-right",
        repeats=1,
        epochs=1,
    )
    ck = fold_checkpoint(run)
    summary = export(ck, tmp_path / "model.onnx")
    assert summary["max_abs_diff"] < 1e-4
    _check_metadata(tmp_path / "model.onnx", ck)
    assert_no_machine_traces(tmp_path / "model.onnx")
    # the recording's real features through both, whole length
    model, pipe, _ = load_model(ck)
    from dmt22 import io
    from dmt22.learn.corpus import discover

    events = io.read(discover(tiny_corpus)[0].path)
    x = pipe.normalise(pipe.steps(events)[1])[None]
    with torch.no_grad():
        want = model(torch.from_numpy(x)).numpy()
    sess = onnxruntime.InferenceSession(str(tmp_path / "model.onnx"))
    got = sess.run(["logits"], {"features": x})[0]
    assert np.abs(got - want).max() < 1e-4


def test_a_motion_frame_model_classifies_whole_and_live(tiny_corpus: Path, tmp_path: Path) -> None:
    # its 6 values a step hold no position: the decisions carry no ROI; a stream that looks
    # ahead over the whole recording (every window the whole of it) labels as predict does
    from dmt22 import io
    from dmt22.learn.corpus import discover
    from dmt22.run.infer import Classifier

    run = tmp_path / "motion"
    _train(tiny_corpus, run, tmp_path / "cache", protocol="s5-right", epochs=1, roi_frame="motion")
    export(fold_checkpoint(run), tmp_path / "model.onnx")
    clf = Classifier(tmp_path / "model.onnx")
    assert clf.pipeline.roi_frame == "motion"
    events = io.read(discover(tiny_corpus)[0].path)
    whole = clf.predict(events)
    assert len(whole) > 0
    assert whole.rois is None
    stream = clf.stream(len(whole) + 1, len(whole))
    cuts = np.searchsorted(events.t, np.arange(events.t[0], events.t[-1], 30_000)[1:])
    parts = [
        stream.push(events[a:b]) for a, b in zip([0, *cuts], [*cuts, len(events)], strict=True)
    ]
    live = [*parts, stream.finish()]
    assert all(p.rois is None for p in live)
    np.testing.assert_array_equal(np.concatenate([p.labels for p in live]), whole.labels)


def test_alexnet_has_torchvisions_names_and_loads_a_weight_file(tmp_path: Path) -> None:
    net = models.AlexNetFeatures()
    # torchvision's alexnet().state_dict() keys of the feature part
    expected = [f"features.{i}.{p}" for i in (0, 3, 6, 8, 10) for p in ("weight", "bias")]
    assert list(net.state_dict()) == expected
    state = {k: torch.randn_like(v) for k, v in net.state_dict().items()}
    state["classifier.1.weight"] = torch.zeros(4096, 9216)  # dropped
    torch.save(state, tmp_path / "alexnet.pth")
    model = models.LrcnTbr("alexnet", alexnet_weights=tmp_path / "alexnet.pth", freeze_cnn=True)
    assert torch.equal(model.cnn.state_dict()["features.0.weight"], state["features.0.weight"])
    assert not any(p.requires_grad for p in model.cnn.parameters())
    assert model(torch.zeros(1, 2, 227, 227)).shape == (1, 2, 5)
    with pytest.raises(FileNotFoundError, match=r"(?s)never downloads.*alexnet-weights"):
        models.LrcnTbr("alexnet", alexnet_weights=tmp_path / "missing.pth")
    torch.save({"features.0.weight": torch.zeros(3)}, tmp_path / "bad.pth")
    with pytest.raises(ValueError, match="not torchvision's AlexNet"):
        models.AlexNetFeatures().load_imagenet(tmp_path / "bad.pth")


def test_cli_train_evaluate_export(tiny_corpus: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "run"
    args = [
        "train",
        str(tiny_corpus),
        "--out",
        str(run),
        "--epochs",
        "1",
        "--hidden",
        "8",
        "--window-steps",
        "32",
        "--cache",
        str(tmp_path / "cache"),
        "--protocol",
        "loso",
    ]
    assert main(args) == 0
    assert "fold subject3: 1 epochs" in capsys.readouterr().out
    assert main(args) == 1  # exists without --resume
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    assert "already done" in capsys.readouterr().out
    assert main(["evaluate", str(run)]) == 0
    out = capsys.readouterr().out
    assert "rn-roi loso filtered: accuracy" in out
    assert "over 3 folds" in out
    report = (run / "report" / "report.md").read_text()
    assert "| rn-roi loso filtered | 3 |" in report
    for fig in ("comparison", "class_f1", "confusion", "timeline"):
        assert (run / "report" / f"{fig}.png").stat().st_size > 1000
    summary = json.loads((run / "report" / "metrics.json").read_text())[0]
    assert len(summary["per_fold"]) == 3
    assert 0 <= summary["accuracy_mean"] <= 1
    assert main(["export", str(run), "-o", str(tmp_path / "m.onnx"), "--fold", "subject2"]) == 0
    assert "max |diff|" in capsys.readouterr().out
    assert main(["export", str(run), "-o", str(tmp_path / "m.onnx"), "--fold", "nobody"]) == 1
    assert "no fold" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path)]) == 1
    assert (
        main(
            [
                "train",
                str(tiny_corpus),
                "--out",
                str(tmp_path / "a"),
                "--method",
                "lrcn-tbr",
                "--cnn",
                "alexnet",
            ]
        )
        == 1
    )
    assert "--alexnet-weights" in capsys.readouterr().err
