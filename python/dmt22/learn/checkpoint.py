"""Reading what training wrote: a run's fold checkpoint (``best.pt``), safely.

Imported by training, export and fine-tuning alike, so none of them imports another to read
a checkpoint; torch is imported only to read one. A run folder's files are read only inside
it (:func:`dmt22._paths.inside_names`): a fold name from ``run.json`` or ``--fold`` is a
plain name (no ``/``, no ``..``), and ``run.json`` or a ``best.pt`` that is a symlink leading
out of the run is refused (BadFileError naming it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from dmt22._paths import inside_names, is_regular
from dmt22.errors import BadFileError, Dmt22Error


def fold_checkpoint(run: str | os.PathLike[str], fold: str | None = None) -> Path:
    """Return the ``best.pt`` of a run's fold (default: the first fold), inside the run folder.

    Raises BadFileError when the fold's name is not a plain name or its ``best.pt`` (or the
    run's ``run.json``) leads outside the run folder.
    """
    from dmt22.learn.evaluate import run_folds

    root = Path(run)
    if not is_regular(root / "run.json"):
        raise FileNotFoundError(f"{root}: not a run folder (no run.json)")
    names = run_folds(root)
    name = fold or names[0]
    if name not in names:
        raise Dmt22Error(f"{root}: no fold {name!r}; folds: {', '.join(names)}")
    path = inside_names(root, name, "best.pt")
    if not is_regular(path):
        raise FileNotFoundError(f"{path}: fold {name} has no trained model yet")
    return path


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint (``weights_only=True``: no code is unpickled) through the one way in."""
    from dmt22.learn.models import torch_load

    if not is_regular(path):
        raise FileNotFoundError(f"{path}: no such checkpoint")
    out = torch_load(path)
    if not isinstance(out, dict):
        raise BadFileError(f"{path}: not a dmt22 checkpoint", path=str(path))
    return out
