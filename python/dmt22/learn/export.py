"""Export a trained fold to ONNX with its preprocessing in the metadata.

Design notes: docs/design.md, Export and inference.

Needs torch, onnx and onnxscript (``dmt22[train,onnx]``). The graph takes ``features``
(batch, steps, 4) for RN-ROI or (batch, steps, height, width) for LRCN-TBR, float32 and already
normalised, and returns ``logits`` (batch, steps, classes); batch and steps are dynamic.

The metadata (``metadata_props``) holds ``dmt22`` = a JSON object with the format version, the
classes, the method and the whole :class:`dmt22.features.Pipeline` (filters, feature kind and
options, step, sensor, normalisation), plus readable copies: ``classes``, ``step_us``,
``feature_kind``, ``sensor``, ``filters``, ``normalisation``. The JSON object's ``training``
holds the run's :class:`dmt22.learn.config.TrainConfig` (``config``) and whatever the caller
adds (`training` of :func:`export`). :mod:`dmt22.run.infer` reads it, and its checks run on
the model before it is written (:func:`readable`): export writes no model classify refuses.
Nothing else is kept: :func:`scrub` drops the exporter's doc strings and per-node metadata
(stack traces and paths).
"""

from __future__ import annotations

import contextlib
import io as _io
import json
import logging
import math
import os
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from dmt22 import __version__
from dmt22._atomic import atomic_output
from dmt22._schema import load_json
from dmt22.errors import BadFileError, BadModelError
from dmt22.features.pipeline import Pipeline
from dmt22.labels import class_names_problem
from dmt22.learn.checkpoint import fold_checkpoint as fold_checkpoint  # its home before

if TYPE_CHECKING:
    from dmt22.run.infer import Classifier

#: Version of the metadata layout; dmt22.run.infer refuses other versions.
MODEL_FORMAT = 1
INPUT, OUTPUT = "features", "logits"


def model_metadata(
    method: str, pipeline: Pipeline, classes: list[str], **extra: Any
) -> dict[str, str]:
    """Build the metadata entries of an exported model (strings, as ONNX stores them).

    The class names must pass :func:`dmt22.labels.class_names_problem` (a model loads only
    then: they go into label files); BadModelError naming ``classes`` otherwise.
    """
    _check_classes(classes)
    main = {
        "format": MODEL_FORMAT,
        "dmt22": __version__,
        "method": method,
        "classes": classes,
        "pipeline": pipeline.to_dict(),
        "input": INPUT,
        "output": OUTPUT,
        **extra,
    }
    return {
        "dmt22": json.dumps(main),
        "classes": ",".join(classes),
        "step_us": str(pipeline.step_us),
        "feature_kind": pipeline.kind,
        "sensor": f"{pipeline.width}x{pipeline.height}",
        "filters": json.dumps(pipeline.filters),
        "normalisation": json.dumps({"mean": list(pipeline.mean), "std": list(pipeline.std)}),
    }


def _check_classes(classes: list[str]) -> None:
    """Refuse class names no label file can hold (BadModelError naming ``classes``)."""
    why = class_names_problem(classes)
    if why is not None:
        raise BadModelError(f"cannot export: classes: {why}", key="classes")


def export(
    checkpoint: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    check: bool = True,
    training: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Export a ``best.pt`` to ONNX at `out` (atomically); returns a summary.

    `training`: more JSON-ready facts of how the model was made (say, the corpus's command),
    stored beside the config under the metadata's ``training``.

    Before anything is written the model passes the model reader's own checks
    (:func:`readable`: metadata, shapes, classes against the head's outputs), else
    BadModelError naming the checkpoint. With `check`, onnxruntime runs it on random inputs of
    two shapes and the summary's ``max_abs_diff`` is the largest logit difference to torch
    (BadModelError if over 1e-4 or if either gives a NaN or infinite logit).
    """
    try:
        import onnx  # noqa: F401 (the exporter writes through it)
        import torch
    except ImportError as e:
        raise ImportError(
            f"export needs torch and onnx: pip install 'dmt22[train,onnx]' ({e})"
        ) from None

    from dmt22.learn.train import load_model

    model, pipe, ck = load_model(checkpoint)
    where = str(checkpoint)
    classes = load_json(ck["classes"], f"{where}: classes", error=BadFileError)
    _check_classes(classes)  # before the slow export
    # sizes 0 and 1 would be specialised by torch.export: trace with 2 x 3
    example = torch.zeros((2, 3, *pipe.feature_shape), dtype=torch.float32)
    batch, steps = torch.export.Dim("batch"), torch.export.Dim("steps")
    quiet = logging.getLogger("torch.onnx")
    level = quiet.level
    with warnings.catch_warnings(), contextlib.redirect_stdout(_io.StringIO()):
        warnings.simplefilter("ignore")
        quiet.setLevel(logging.ERROR)
        program = torch.onnx.export(
            model,
            (example,),
            input_names=[INPUT],
            output_names=[OUTPUT],
            dynamic_shapes=({0: batch, 1: steps},),
            dynamo=True,
            verbose=False,
        )
        quiet.setLevel(level)
    if program is None:
        raise RuntimeError("torch.onnx.export returned no program")
    proto = program.model_proto
    config = (
        {"config": load_json(ck["config"], f"{where}: config", error=BadFileError)}
        if "config" in ck
        else {}
    )
    made = {**config, **(training or {})}
    meta = model_metadata(
        ck["method"], pipe, classes, fold=ck["fold"], epoch=int(ck["epoch"]), training=made
    )
    scrub(proto)
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    proto.doc_string = f"dmt22 {ck['method']} ({', '.join(classes)}); see metadata 'dmt22'"
    data = proto.SerializeToString()
    summary: dict[str, Any] = {"path": str(out), "bytes": len(data), "method": ck["method"]}
    # the reader's rules before anything is written: what classify would refuse is not exported
    clf = readable(data, f"{where} (exported)")
    if check:
        summary["max_abs_diff"] = parity(model, data, pipe, classifier=clf)
        if not summary["max_abs_diff"] <= 1e-4:
            raise BadModelError(
                f"cannot export {where}: onnxruntime and torch differ by "
                f"{summary['max_abs_diff']:.3g} in the logits",
                key=OUTPUT,
            )
    with atomic_output(out) as f:
        f.write(data)
    return summary


def scrub(proto: Any) -> None:
    """Drop what the exporter leaves behind for debugging from an ONNX ModelProto, in place.

    Every doc string and ``metadata_props`` entry of the model, its graphs (subgraphs too),
    nodes, values and functions: they hold stack traces with the paths of the machine that
    exported it. :func:`export` then adds dmt22's own metadata back.
    """

    def values(graph: Any) -> Any:
        yield from graph.input
        yield from graph.output
        yield from graph.value_info
        yield from graph.initializer

    def nodes(items: Any) -> None:
        for node in items:
            node.doc_string = ""
            del node.metadata_props[:]
            for attr in node.attribute:
                attr.doc_string = ""
                if attr.HasField("g"):
                    graph(attr.g)
                for sub in attr.graphs:
                    graph(sub)

    def graph(g: Any) -> None:
        g.doc_string = ""
        del g.metadata_props[:]
        for v in values(g):
            v.doc_string = ""
            del v.metadata_props[:]
        nodes(g.node)

    proto.doc_string = ""
    del proto.metadata_props[:]
    graph(proto.graph)
    for fn in proto.functions:
        fn.doc_string = ""
        del fn.metadata_props[:]
        for v in fn.value_info:
            v.doc_string = ""
            del v.metadata_props[:]
        nodes(fn.node)


def readable(data: bytes, name: str) -> Classifier:
    """Load the ONNX bytes `data` as :class:`dmt22.run.infer.Classifier` loads a model file.

    The model reader's own checks (metadata, input and output shapes, classes against the
    head's outputs): a model :func:`export` writes is one that loads. BadModelError naming
    `name` (the checkpoint, "exported") otherwise.
    """
    from dmt22.run.infer import Classifier

    return Classifier.from_bytes(data, name)


def parity(
    model: Any,
    onnx_bytes: bytes,
    pipe: Pipeline,
    *,
    seed: int = 0,
    classifier: Classifier | None = None,
) -> float:
    """Largest absolute logit difference between torch and onnxruntime on random inputs.

    onnxruntime runs through `classifier` (default: one loaded from `onnx_bytes`), whose
    score check refuses NaN or infinite logits (BadModelError); torch's non-finite logits
    make the difference infinite, so neither passes as equal.
    """
    import torch

    clf = classifier if classifier is not None else readable(onnx_bytes, "the exported model")
    rng = np.random.default_rng(seed)
    worst = 0.0
    for shape in ((1, 37), (3, 5)):
        x = rng.standard_normal((*shape, *pipe.feature_shape)).astype(np.float32)
        with torch.no_grad():
            want = model(torch.from_numpy(x)).numpy()
        got = clf._run(x)  # the reader's one way back for scores: finite or BadModelError
        diff = np.abs(got - want)
        if not np.isfinite(diff).all():
            return math.inf
        worst = max(worst, float(diff.max()))
    return worst
