"""Checks on the files a user names, before dmt22 opens them (docs/design.md, Bad input).

A FIFO, socket or device would make ``open`` block or read without end, so anything that is
not a regular file (or a folder, which ``open`` refuses itself) is refused at once.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from dmt22.errors import BadFileError


def require_regular(path: str | os.PathLike[str]) -> Path:
    """Return `path` as a Path; raise BadFileError unless it is a regular file (or folder).

    A missing file is left to ``open`` (FileNotFoundError names it). Symlinks are followed.
    """
    p = Path(path)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        return p
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise BadFileError(
            f"{p}: not a regular file (a FIFO, socket or device); give a file", path=str(p)
        )
    return p
