"""The named exceptions of dmt22 (docs/design.md, Bad input). Every one is also a ``ValueError``.

The Rust bindings raise them (``dmt22._core`` maps each core error in one function), and the
Python readers, model loader and corpus raise them too, so a caller can catch exactly the
kind of bad input it cares about, or ``Dmt22Error`` for all of it. :func:`utf8_name` is the
one check that a file name is text (UTF-8), made wherever a file is opened or written.


>>> try:                                                    # doctest: +SKIP
...     dmt22.io.read("hostile.aedat4")
... except dmt22.errors.LimitError as e:
...     print(e.what, e.size, e.limit)
"""

from __future__ import annotations

import copy
import os


class Dmt22Error(ValueError):
    """Base of every dmt22 error about bad input (a ValueError, so older callers keep working)."""


class BadFileError(Dmt22Error):
    """A file's content is not what its format says.

    Attributes
    ----------
    path : str or None
        The file.
    offset : int or None
        Byte offset of the problem (a line number for text files is in the message), when known.
    """

    def __init__(self, message: str, path: str | None = None, offset: int | None = None) -> None:
        super().__init__(message)
        self.path = path
        self.offset = offset


class BadEventsError(Dmt22Error):
    """Event columns break a rule (lengths, coordinates on the sensor, time order).

    Attributes
    ----------
    column : str or None
        ``"x"``, ``"y"``, ``"t"``, ``"p"``, or None for a rule over all columns (lengths).
    index : int or None
        Index of the first offending event, when there is one.
    """

    def __init__(self, message: str, column: str | None = None, index: int | None = None) -> None:
        super().__init__(message)
        self.column = column
        self.index = index


class BadModelError(Dmt22Error):
    """A model file or its metadata does not match the schema dmt22 reads.

    Attributes
    ----------
    key : str or None
        The metadata key at fault (dotted for nested keys, e.g. ``"pipeline.step_us"``).
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class LimitError(Dmt22Error):
    """A size from input is past one of dmt22's limits; the message says the way out.

    Attributes
    ----------
    what : str
        What was too large (it names the file when one is known).
    size : int
        The size asked for (pixels for a sensor side, bytes otherwise).
    limit : int or None
        The limit (None when the allocator refused: out of memory).
    """

    def __init__(
        self, message: str, what: str = "", size: int = 0, limit: int | None = None
    ) -> None:
        super().__init__(message)
        self.what = what
        self.size = size
        self.limit = limit


def utf8_name(path: str | bytes | os.PathLike[str] | os.PathLike[bytes]) -> str:
    """Return `path` as text; raise BadFileError unless its name is UTF-8.

    Linux allows any bytes in a file name, but dmt22 writes names into text (messages, JSON,
    reports, a viewer's recording name, the core's ``&str``): a name that is not UTF-8 (``str``
    with surrogate escapes, or bytes that do not decode) is refused where a file is opened or
    written (:mod:`dmt22._paths`, :mod:`dmt22._atomic`, ``dmt22.io.open``), before anything is
    read or written. The message shows the bad bytes escaped.
    """
    raw = os.fspath(path)
    try:
        if isinstance(raw, bytes):
            return raw.decode("utf-8")
        raw.encode("utf-8")
        return raw
    except UnicodeError:
        data = raw if isinstance(raw, bytes) else os.fsencode(raw)
        shown = data.decode("utf-8", "backslashreplace")
        raise BadFileError(
            f"{shown}: file names must be UTF-8 (this one is not); rename it", path=shown
        ) from None


def prefixed(error: Dmt22Error, prefix: str) -> Dmt22Error:
    """Return a copy of `error` (same class and attributes) whose message starts ``prefix: ``."""
    new = copy.copy(error)
    new.args = (f"{prefix}: {error}",)
    return new


__all__ = ["BadEventsError", "BadFileError", "BadModelError", "Dmt22Error", "LimitError"]
