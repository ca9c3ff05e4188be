"""The models shipped in the wheel, and the one place a model argument is resolved.

``builtin:<name>`` names a model in ``dmt22/run/models/`` (package data): ``builtin:rn-roi``,
RN-ROI trained on the varied synthetic corpus by ``benches/train_builtin.py`` (its training
configuration is in the model's metadata, entry ``training``). Anything else is a path.
Every command and class that takes a model goes through :func:`resolve`.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from dmt22.errors import BadModelError

#: Prefix of a built-in model's name.
PREFIX = "builtin:"
#: The built-in models: name -> file in ``dmt22/run/models/``.
BUILTIN = {"rn-roi": "rn-roi.onnx"}


def is_builtin(model: str | os.PathLike[str]) -> bool:
    """Whether `model` names a built-in model (``builtin:<name>``)."""
    return isinstance(model, str) and model.startswith(PREFIX)


def resolve(model: str | os.PathLike[str]) -> Path:
    """Return the file of `model`: a built-in model's packaged file, else `model` as a path.

    Raises :class:`dmt22.errors.BadModelError` for an unknown ``builtin:`` name, or one whose
    file is missing from this installation.
    """
    if not is_builtin(model):
        return Path(model)
    name = str(model)[len(PREFIX) :]
    if name not in BUILTIN:
        known = ", ".join(PREFIX + k for k in BUILTIN)
        raise BadModelError(f"no built-in model {model!r}; there is {known}", key=None)
    path = Path(str(resources.files("dmt22.run") / "models" / BUILTIN[name]))
    if not path.is_file():
        raise BadModelError(
            f"{model}: {path} is missing from this installation (reinstall dmt22)", key=None
        )
    return path
