"""Fine-tuning: a training run that starts from a trained model's weights and pipeline.

Design notes: docs/design.md, Classifiers, training, evaluation.

``dmt22 train CORPUS --init MODEL`` (:attr:`dmt22.learn.config.TrainConfig.init`). MODEL is
an exported ONNX file, ``builtin:rn-roi`` (:mod:`dmt22.run.builtin`), a run folder (its first
fold's ``best.pt``) or a ``best.pt``. The run keeps the model's pipeline, normalisation
included, so the weights see the inputs they were trained on; :func:`check_start` raises
:class:`dmt22.errors.BadModelError` when the model cannot start this run: other classes,
another method, sensor, hidden size, feature frame or filters than the run's.

From ONNX, RN-ROI's weights are read back from the graph dmt22 export writes (evaluated by
onnx's reference evaluator, as the exporter computes some of them from constants): the LSTM
node's W, R and B (ONNX orders an LSTM's gates i, o, f, c; torch i, f, g, o) and the output
layer's MatMul and Add. An exported LRCN-TBR model starts a run from its run folder only.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from dmt22._schema import load_json
from dmt22.errors import BadFileError, BadModelError
from dmt22.features.pipeline import Pipeline
from dmt22.labels import CLASSES
from dmt22.learn.checkpoint import fold_checkpoint, load_checkpoint
from dmt22.learn.config import TrainConfig, check_model_options
from dmt22.run.builtin import is_builtin, resolve

#: ONNX gate order (i, o, f, c) -> torch's (i, f, g = c, o).
_ONNX_TO_TORCH_GATES = (0, 2, 3, 1)


@dataclass(frozen=True)
class Start:
    """A trained model a run starts from: method, model options, pipeline, classes, weights."""

    source: str
    method: str
    model_options: dict[str, Any]
    pipeline: Pipeline
    classes: list[str]
    state: dict[str, torch.Tensor]


def load_start(model: str | os.PathLike[str]) -> Start:
    """Read the model a run starts from (see the module docs)."""
    name = str(model)
    path = resolve(model)
    if not is_builtin(model) and path.is_dir():
        path = fold_checkpoint(path)
    if path.suffix == ".pt":
        ck = load_checkpoint(path)
        field = {
            k: load_json(ck[k], f"{path}: {k}", error=BadFileError)
            for k in ("model_options", "pipeline", "classes")
        }
        return Start(
            name,
            ck["method"],
            check_model_options(field["model_options"], str(path)),
            Pipeline.from_dict(field["pipeline"]),
            field["classes"],
            ck["model"],
        )
    return _from_onnx(name, path)


def _from_onnx(name: str, path: Path) -> Start:
    import onnx
    from onnx.reference import ReferenceEvaluator

    from dmt22.run.infer import Classifier

    clf = Classifier(path)  # checks the metadata and the graph's inputs and outputs
    if clf.method != "rn-roi":
        raise BadModelError(
            f"{name}: fine-tuning from an exported {clf.method} model is not supported; start "
            "from its run folder (dmt22 train --init RUN)",
            key="method",
        )
    proto = onnx.load(str(path))
    nodes = list(proto.graph.node)
    lstm = [n for n in nodes if n.op_type == "LSTM"]
    matmul = [n for n in nodes if n.op_type == "MatMul"]
    add = [n for n in nodes if n.op_type == "Add" and matmul and matmul[-1].output[0] in n.input]
    if len(lstm) != 1 or len(lstm[0].input) < 4 or len(matmul) != 1 or len(add) != 1:
        raise BadModelError(
            f"{name}: not the graph dmt22 export writes for RN-ROI (one LSTM, one output "
            "layer); start from its run folder instead",
            key="graph",
        )
    fc_w = matmul[0].input[1]
    fc_b = next(i for i in add[0].input if i != matmul[0].output[0])
    # the weights may be computed from constants (the exporter reorders the gates in the
    # graph): evaluate them; they do not depend on the input
    wanted = [*lstm[0].input[1:4], fc_w, fc_b]
    feeds = {"features": np.zeros((1, 2, *clf.pipeline.feature_shape), np.float32)}
    try:
        raw: Any = ReferenceEvaluator(proto).run(wanted, feeds)
        values = [np.asarray(v) for v in raw]
    except Exception as e:  # the reference evaluator raises many types
        raise BadModelError(f"{name}: cannot read its weights ({e})", key="graph") from None
    w, r, b, fc_weight, fc_bias = values
    if w.ndim != 3 or w.shape[0] != 2 or r.ndim != 3 or fc_weight.ndim != 2:
        raise BadModelError(f"{name}: its LSTM is not one bidirectional layer", key="graph")
    hidden = r.shape[2]

    def gates(a: npt.NDArray[Any]) -> torch.Tensor:
        parts = np.split(a, 4, axis=0)
        return torch.from_numpy(np.concatenate([parts[k] for k in _ONNX_TO_TORCH_GATES]).copy())

    state: dict[str, torch.Tensor] = {}
    for d, suffix in ((0, ""), (1, "_reverse")):
        state[f"head.lstm.weight_ih_l0{suffix}"] = gates(w[d])
        state[f"head.lstm.weight_hh_l0{suffix}"] = gates(r[d])
        state[f"head.lstm.bias_ih_l0{suffix}"] = gates(b[d][: 4 * hidden])
        state[f"head.lstm.bias_hh_l0{suffix}"] = gates(b[d][4 * hidden :])
    state["head.fc.weight"] = torch.from_numpy(np.ascontiguousarray(fc_weight.T))
    state["head.fc.bias"] = torch.from_numpy(np.array(fc_bias))
    options = {"hidden": int(hidden), "inputs": int(w.shape[2])}
    return Start(name, "rn-roi", options, clf.pipeline, list(clf.classes), state)


def check_start(start: Start, config: TrainConfig, width: int, height: int) -> TrainConfig:
    """Check that `start` can begin a run of `config` on a `width` x `height` corpus.

    Returns the config with the model's feature frame filled in when the config left it open
    (``roi_frame=None``); raises :class:`dmt22.errors.BadModelError` naming what differs.
    """
    where = f"--init {start.source}"
    if start.classes != list(CLASSES):
        raise BadModelError(
            f"{where}: the model's classes {start.classes} are not dmt22's {list(CLASSES)}",
            key="classes",
        )
    if start.method != config.method:
        raise BadModelError(
            f"{where}: a {start.method} model cannot start a {config.method} run (pass "
            f"--method {start.method})",
            key="method",
        )
    pipe = start.pipeline
    if (pipe.width, pipe.height) != (width, height):
        raise BadModelError(
            f"{where}: the model is for a {pipe.width} x {pipe.height} sensor, the corpus is "
            f"{width} x {height}",
            key="pipeline.width",
        )
    if config.roi_frame is not None and config.roi_frame != pipe.roi_frame:
        raise BadModelError(
            f"{where}: the model reads {pipe.roi_frame}-frame features, the run asks for "
            f"--roi-frame {config.roi_frame}",
            key="pipeline.roi_frame",
        )
    config = dataclasses.replace(config, roi_frame=pipe.roi_frame)
    mine = json.loads(config.pipeline(width, height).cache_key())
    theirs = json.loads(pipe.cache_key())
    differ = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
    if differ:
        raise BadModelError(
            f"{where}: the model's pipeline differs from the run's in {', '.join(differ)} "
            f"(the model's: {', '.join(f'{k}={theirs.get(k)!r:.60}' for k in differ)})",
            key="pipeline",
        )
    hidden = start.model_options.get("hidden", 64)
    if hidden != config.hidden:
        raise BadModelError(
            f"{where}: the model has {hidden} LSTM units, the run {config.hidden} (pass "
            f"--hidden {hidden})",
            key="hidden",
        )
    return config
