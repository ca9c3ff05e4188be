"""How each built-in model (``builtin:<name>``, :mod:`dmt22.run.builtin`) is made.

A :class:`Recipe` is the corpus (the keywords of :func:`dmt22.synth.write_corpus`) and the
training configuration; :func:`make` writes the corpus, trains on it and exports the model
with both in its metadata (``training``: ``config``, ``corpus``, ``recipe``), so the shipped
file says how it was made and a test checks that it matches its recipe.
``python benches/train_builtin.py`` runs it and writes the file into the package.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dmt22._paths import is_regular
from dmt22.learn.config import TrainConfig


@dataclass(frozen=True)
class Recipe:
    """The corpus a built-in model is trained on and how it is trained."""

    synth: dict[str, Any] = field(default_factory=dict)
    config: TrainConfig = field(default_factory=TrainConfig)


#: The built-in models' recipes, by name.
RECIPES = {
    "rn-roi": Recipe(
        synth={"benches": 4, "subjects": 1, "takes": 1, "seed": 0},
        config=TrainConfig(
            method="rn-roi",
            protocol="all",
            roi_frame="sensor",
            shift_px=40.0,
            scale=1.3,
            epochs=80,
            patience=15,
            windows_per_recording=8,
            seed=0,
        ),
    ),
}


def make(
    name: str,
    work: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    threads: int | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Make built-in model `name` in folder `work` (corpus, cache, run) and export it to `out`.

    A corpus or run already in `work` is reused (the run resumed). Returns the export's
    summary. Needs dmt22[train,onnx].
    """
    from dmt22.learn.export import export, fold_checkpoint
    from dmt22.learn.train import Trainer
    from dmt22.synth import write_corpus

    recipe = RECIPES[name]
    root = Path(work)
    corpus, run = root / "corpus", root / "run"
    if not (corpus / "corpus.json").is_file():
        write_corpus(corpus, **recipe.synth, threads=threads)
    Trainer(
        corpus,
        run,
        recipe.config,
        cache=root / "cache",
        threads=threads,
        progress=progress,
        resume=is_regular(run / "run.json"),
    ).run()
    made = {"recipe": name, "corpus": {"synth": recipe.synth}}
    return export(fold_checkpoint(run), out, training=made)
