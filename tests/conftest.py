"""Fixtures shared by the test files (helpers live in helpers.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import dmt22
import numpy as np
import pytest
from helpers import SAMPLES, edat24_path, require


@pytest.fixture(scope="session", params=SAMPLES)
def edat24(request: pytest.FixtureRequest) -> tuple[str, dmt22.Events]:
    return request.param, dmt22.io.read(edat24_path(request.param))


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small synthetic corpus: 3 subjects (the last also left-sided), 1 take, 4 s each."""
    from dmt22 import synth

    return synth.write_corpus(
        tmp_path_factory.mktemp("corpus"), subjects=3, takes=1, duration_s=4.0, seed=0
    )


#: The one trained RN-ROI model of a test session (the learning and inference tests share it):
#: the tiny corpus, trained on subjects 1-2, tested on subject 3's right hand, fixed seed.
RN_ROI_CONFIG = {
    "method": "rn-roi",
    "protocol": "s5-right",
    "repeats": 1,
    "epochs": 15,
    "patience": 15,
    "hidden": 16,
    "window_steps": 64,
    "lr": 1e-2,
}


@pytest.fixture(scope="session")
def rn_roi_run(tiny_corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run folder of the session's RN-ROI model, with ``model.onnx`` exported from it."""
    require("torch", "dmt22[train]")
    require("onnxruntime", "dmt22[onnx]")
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.export import export, fold_checkpoint
    from dmt22.learn.train import Trainer

    folder = tmp_path_factory.mktemp("rn_roi")
    cfg = TrainConfig(**RN_ROI_CONFIG)  # type: ignore[arg-type]
    Trainer(tiny_corpus, folder / "run", cfg, cache=folder / "cache", progress=False).run()
    export(fold_checkpoint(folder / "run"), folder / "run" / "model.onnx")
    return folder / "run"


#: numpy's shared dtypes as a fresh process has them. A library that rewrites one (event_stream
#: 1.6.3's Encoder made bool '<b1') changes the bytes of every file saved later in the
#: process, so a test that leaves them changed fails here, not in some later test.
_DTYPES = {name: np.dtype(name).str for name in ("bool", "uint8", "int8")}


@pytest.fixture(autouse=True)
def _numpy_dtypes_unchanged() -> Iterator[None]:
    yield
    now = {name: np.dtype(name).str for name in _DTYPES}
    assert now == _DTYPES, f"this test changed numpy's shared dtypes: {now} (was {_DTYPES})"
