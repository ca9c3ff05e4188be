"""Fine-tuning (--init), the motion frame and augmentation in training, protocol all."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from dmt22.errors import BadModelError
from helpers import require

torch = require("torch", "dmt22[train]")
onnx = require("onnx", "dmt22[onnx]")
require("onnxruntime", "dmt22[onnx]")

from dmt22.cli import main
from dmt22.learn.config import TrainConfig
from dmt22.learn.corpus import discover, folds
from dmt22.learn.data import Augment, StepWindows
from dmt22.learn.export import export, fold_checkpoint
from dmt22.learn.finetune import load_start
from dmt22.learn.train import Trainer, load_checkpoint
from dmt22.run.infer import Classifier

pytestmark = [pytest.mark.torch, pytest.mark.onnx]

SMALL = {"hidden": 8, "window_steps": 32, "batch_size": 4, "windows_per_recording": 2}


@pytest.fixture(scope="module")
def motion_model(tiny_corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A motion-frame RN-ROI run trained with augmentation, exported to run/model.onnx."""
    out = tmp_path_factory.mktemp("motion") / "run"
    cfg = TrainConfig(protocol="all", epochs=2, roi_frame="motion", shift_px=20, scale=1.3, **SMALL)  # type: ignore[arg-type]
    Trainer(tiny_corpus, out, cfg, progress=False).run()
    export(fold_checkpoint(out), out / "model.onnx")
    return out


def _start_logits(trainer: Trainer, x: np.ndarray) -> np.ndarray:
    model = trainer.initial_model(trainer.folds[0]).eval()
    with torch.no_grad():
        out: np.ndarray = model(torch.from_numpy(x)).numpy()
    return out


def test_init_from_onnx_starts_from_its_weights(tiny_corpus: Path, motion_model: Path) -> None:
    onnx_path = motion_model / "model.onnx"
    cfg = TrainConfig(protocol="all", hidden=8, init=str(onnx_path), epochs=1)
    trainer = Trainer(tiny_corpus, motion_model.parent / "ft", cfg, progress=False)
    assert trainer.config.roi_frame == "motion"  # taken from the model
    clf = Classifier(onnx_path)
    assert trainer.pipeline.cache_key() == clf.pipeline.cache_key()
    x = np.random.default_rng(1).standard_normal((2, 40, 6)).astype(np.float32)
    want = clf._sess.run(["logits"], {"features": x})[0]
    np.testing.assert_allclose(_start_logits(trainer, x), want, atol=1e-5)
    # the fold keeps the model's normalisation, not one learned on the new data
    assert trainer.fold_pipeline([]).mean == clf.pipeline.mean


def test_init_from_a_run_folder_starts_from_its_best_weights(
    tiny_corpus: Path, motion_model: Path, tmp_path: Path
) -> None:
    cfg = TrainConfig(protocol="all", hidden=8, init=str(motion_model), freeze_lstm=True)
    trainer = Trainer(tiny_corpus, tmp_path / "ft", cfg, progress=False)
    model = trainer.initial_model(trainer.folds[0])
    best = load_checkpoint(fold_checkpoint(motion_model))["model"]
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, best[k], rtol=0, atol=0)
    assert not any(p.requires_grad for p in model.head.lstm.parameters())
    assert all(p.requires_grad for p in model.head.fc.parameters())
    before = model.head.lstm.weight_ih_l0.detach().clone()
    trainer.config = replace(trainer.config, epochs=1)
    trainer.run()
    after = load_checkpoint(tmp_path / "ft" / "all" / "last.pt")["model"]
    torch.testing.assert_close(after["head.lstm.weight_ih_l0"], before, rtol=0, atol=0)
    assert not torch.equal(after["head.fc.weight"], best["head.fc.weight"])


def _relabel(src: Path, dst: Path, classes: list[str]) -> Path:
    proto = onnx.load(str(src))
    for entry in proto.metadata_props:
        if entry.key == "dmt22":
            info = json.loads(entry.value)
            info["classes"] = classes
            entry.value = json.dumps(info)
    onnx.save(proto, str(dst))
    return dst


@pytest.mark.parametrize(
    ("options", "key"),
    [
        ({"method": "lrcn-tbr"}, "method"),
        ({"roi_frame": "sensor"}, "pipeline.roi_frame"),
        ({"filters": False}, "pipeline"),
        ({"hidden": 16}, "hidden"),
    ],
)
def test_a_model_that_does_not_fit_the_run_is_refused(
    tiny_corpus: Path, motion_model: Path, tmp_path: Path, options: dict[str, object], key: str
) -> None:
    cfg = TrainConfig(**{**SMALL, "protocol": "all", "init": str(motion_model), **options})  # type: ignore[arg-type]
    with pytest.raises(BadModelError) as e:
        Trainer(tiny_corpus, tmp_path / "ft", cfg, progress=False)
    assert e.value.key == key


def test_other_classes_are_refused(tiny_corpus: Path, motion_model: Path, tmp_path: Path) -> None:
    other = _relabel(motion_model / "model.onnx", tmp_path / "m.onnx", list("ABCDE"))
    cfg = TrainConfig(protocol="all", hidden=8, init=str(other))
    with pytest.raises(BadModelError, match="classes") as e:
        Trainer(tiny_corpus, tmp_path / "ft", cfg, progress=False)
    assert e.value.key == "classes"


def test_cli_init_error_is_a_message(
    tiny_corpus: Path, motion_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["train", str(tiny_corpus), "-o", str(tmp_path / "r"), "--protocol", "all"]
    code = main([*args, "--init", str(motion_model / "model.onnx"), "--roi-frame", "sensor"])
    assert code != 0
    assert "motion-frame features" in capsys.readouterr().err
    with pytest.raises(BadModelError, match="no built-in model"):
        load_start("builtin:nothing")


def test_augment_is_seeded_per_window_and_off_by_default(tiny_corpus: Path) -> None:
    from dmt22.features.pipeline import Pipeline

    pipe = Pipeline("roi")
    rng = np.random.default_rng(0)

    class Fake:
        def __init__(self) -> None:
            self.features = rng.uniform(20, 200, (50, 4)).astype(np.float32)
            self.labels = np.zeros(50, np.int8)

        def __len__(self) -> int:
            return 50

        def window(self, start: int, length: int) -> np.ndarray:
            return self.features[start : start + length]

    src = [(Fake(), False)]
    wins = [(0, 0), (0, 5)]
    plain = StepWindows(src, wins, 20, pipe)  # type: ignore[arg-type]
    off = StepWindows(src, wins, 20, pipe, Augment())  # type: ignore[arg-type]
    a = StepWindows(src, wins, 20, pipe, Augment(30.0, 1.5, seed=3))  # type: ignore[arg-type]
    b = StepWindows(src, wins, 20, pipe, Augment(30.0, 1.5, seed=3))  # type: ignore[arg-type]
    torch.testing.assert_close(plain[0][0], off[0][0])
    torch.testing.assert_close(a[1][0], b[1][0])
    x0, x = plain[0][0].numpy(), a[0][0].numpy()
    assert not np.allclose(x0, x)
    # one scale and one shift per window: side scales, % active is kept
    s = x[:, 2] / x0[:, 2]
    np.testing.assert_allclose(s, s[0], rtol=1e-5)
    assert 1 / 1.5 <= s[0] <= 1.5
    np.testing.assert_array_equal(x[:, 3], x0[:, 3])
    shift = x[:, 0] - (119.5 + s[0] * (x0[:, 0] - 119.5))
    np.testing.assert_allclose(shift, shift[0], atol=1e-3)
    assert abs(shift[0]) <= 30


def test_protocol_all_trains_on_every_recording(tiny_corpus: Path) -> None:
    recs = discover(tiny_corpus)
    (fold,) = folds(recs, "all")
    assert fold.name == "all"
    ids = sorted(r.id for r in recs)
    if len(ids) >= 7:
        assert sorted(fold.train + fold.val) == ids
        assert fold.test == fold.val
    (one,) = folds(recs[:2], "all")
    assert one.train == one.val == one.test == tuple(sorted(r.id for r in recs[:2]))


class _Ramp:
    """A fake cache entry: step k's features are (k, 2k, 10, 30), its label k % 5."""

    def __init__(self, n: int = 200) -> None:
        k = np.arange(n, dtype=np.float32)
        self.features = np.stack([k, 2 * k, np.full(n, 10.0), np.full(n, 30.0)], 1)
        self.labels = (np.arange(n) % 5).astype(np.int8)

    def __len__(self) -> int:
        return len(self.features)

    def window(self, start: int, length: int) -> np.ndarray:
        return self.features[start : start + length]


def test_pace_replays_a_window_faster_or_slower() -> None:
    from dmt22.features.pipeline import Pipeline

    pipe = Pipeline("roi")
    src = [(_Ramp(), False)]
    aug = Augment(pace=1.5, seed=1)
    data = StepWindows(src, [(0, 10), (0, 20), (0, 30), (0, 185)], 20, pipe, aug)  # type: ignore[arg-type]
    paces = [aug.pace_of(i) for i in range(4)]
    assert all(1 / 1.5 <= p <= 1.5 for p in paces)
    assert len(set(paces)) == 4
    for i, (start, p) in enumerate(zip((10, 20, 30, 185), paces, strict=True)):
        x, y = (t.numpy() for t in data[i])
        at = start + np.arange(20) * p  # the recording's step each window step shows
        inside = at <= 199
        np.testing.assert_allclose(x[inside, 0], at[inside], rtol=1e-5)  # interpolated
        np.testing.assert_allclose(x[inside, 1], 2 * at[inside], rtol=1e-5)
        np.testing.assert_array_equal(y[inside], np.rint(at[inside]).astype(int) % 5)
        assert (y[~inside] == -1).all()
        assert (x[~inside] == 0).all()
    assert not inside.all()  # the last window ran past the end
    # off: the window as recorded, and an Augment without pace draws its other values as before
    assert Augment(30.0, 1.5, seed=3).pace_of(0) == 1.0


def test_rotation_turns_centres_and_activity_scales_the_share_active() -> None:
    from dmt22.features.pipeline import Pipeline

    pipe = Pipeline("roi")
    src = [(_Ramp(), False)]
    plain = StepWindows(src, [(0, 50)], 20, pipe)  # type: ignore[arg-type]
    turned = StepWindows(src, [(0, 50)], 20, pipe, Augment(rotation=0.3, activity=2.0, seed=4))  # type: ignore[arg-type]
    x0, x = plain[0][0].numpy(), turned[0][0].numpy()
    c = np.array([119.5, 89.5])
    r0, r = np.linalg.norm(x0[:, :2] - c, axis=1), np.linalg.norm(x[:, :2] - c, axis=1)
    np.testing.assert_allclose(r, r0, rtol=1e-4)  # turned about the centre: same distance
    a0 = np.arctan2(x0[:, 1] - c[1], x0[:, 0] - c[0])
    a = np.arctan2(x[:, 1] - c[1], x[:, 0] - c[0])
    turn = np.angle(np.exp(1j * (a - a0)))
    np.testing.assert_allclose(turn, turn[0], atol=1e-4)
    assert 1e-3 < abs(turn[0]) <= 0.3
    np.testing.assert_array_equal(x[:, 2], x0[:, 2])  # side kept
    g = x[:, 3] / x0[:, 3]
    np.testing.assert_allclose(g, g[0], rtol=1e-5)
    assert 0.5 <= g[0] <= 2.0
    assert g[0] != 1.0
