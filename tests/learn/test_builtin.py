"""The model in the wheel: it is the one its recipe describes, and every command takes it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from dmt22.errors import BadModelError
from dmt22.labels import CLASSES
from helpers import assert_no_machine_traces, edat24_path, require

require("onnxruntime", "dmt22[onnx]")

import dmt22
from dmt22.cli import main
from dmt22.learn.builtin import RECIPES
from dmt22.run.builtin import BUILTIN, resolve
from dmt22.run.infer import Classifier

pytestmark = [pytest.mark.onnx]


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_the_shipped_model_is_the_one_its_recipe_describes(name: str) -> None:
    recipe = RECIPES[name]
    clf = Classifier(f"builtin:{name}")
    training = clf.metadata["training"]
    assert training["recipe"] == name
    assert training["config"] == json.loads(json.dumps(dataclasses.asdict(recipe.config)))
    assert training["corpus"] == {"synth": recipe.synth}
    assert clf.method == recipe.config.method
    assert clf.classes == CLASSES
    want = recipe.config.pipeline(clf.pipeline.width, clf.pipeline.height)
    assert clf.pipeline.cache_key() == want.cache_key()
    assert len(clf.pipeline.mean) == clf.pipeline.feature_shape[0]
    assert resolve(f"builtin:{name}").stat().st_size < 1 << 20  # small: it ships in the wheel
    assert_no_machine_traces(resolve(f"builtin:{name}"))


def test_every_command_takes_the_builtin_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = edat24_path("pick")
    assert main(["classify", "builtin:rn-roi", str(rec), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "builtin:rn-roi"
    pred = Classifier("builtin:rn-roi").predict(dmt22.io.read(rec))
    assert len(pred) > 0
    # view and render resolve the model the same way (their option parsing is shared)
    from dmt22.cli import view

    parser = __import__("argparse").ArgumentParser()
    view.add_recording_options(parser)
    args = parser.parse_args([str(rec), "--model", "builtin:rn-roi"])
    _, _, _, _, model = view.prepare(args)
    assert model is not None


def test_unknown_builtin_names_are_a_bad_model_error() -> None:
    with pytest.raises(BadModelError, match="no built-in model"):
        Classifier("builtin:rn-nothing")
    with pytest.raises(BadModelError, match="builtin:rn-roi"):
        resolve("builtin:")
