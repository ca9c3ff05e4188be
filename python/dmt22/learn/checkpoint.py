"""Reading what training wrote: a run's fold checkpoint (``best.pt``), safely.

Imported by training, export and fine-tuning alike, so none of them imports another to read
a checkpoint; torch is imported only to read one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def fold_checkpoint(run: str | os.PathLike[str], fold: str | None = None) -> Path:
    """Return the ``best.pt`` of a run's fold (default: the first fold)."""
    root = Path(run)
    info_path = root / "run.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"{root}: not a run folder (no run.json)")
    names = [f["name"] for f in json.loads(info_path.read_text())["folds"]]
    name = fold or names[0]
    if name not in names:
        raise ValueError(f"{root}: no fold {name!r}; folds: {', '.join(names)}")
    path = root / name / "best.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: fold {name} has no trained model yet")
    return path


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True`` (no code is unpickled)."""
    import torch

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    out: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    return out
