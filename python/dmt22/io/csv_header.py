"""The header line of an event CSV file: its column names, and a size where the names give one.

dmt22 writes ``t,x@W,y@H,p`` (:func:`line`); faery writes ``t,x@W,y@H,on`` (the sensor width
and height after ``@``, the polarity as ``on``); a header may also be a plain ``t,x,y,p``
(read as DAVIS240C). All name the same four columns; names are case-insensitive.
"""

from __future__ import annotations

#: Other names of a column, as other tools write them.
ALIASES = {"on": "p"}


def names_of(line: str) -> list[str]:
    """Return the column names of header `line`: lower-cased, ``@N`` off, aliases resolved."""
    return [
        ALIASES.get(n, n)
        for n in (raw.strip().lower().partition("@")[0] for raw in line.split(","))
    ]


def parse(line: str) -> tuple[list[str], dict[str, int]]:
    """Return the column names of header `line` (:func:`names_of`) and the sizes named in it.

    The sizes map ``width`` / ``height`` to the ``N`` of ``x@N`` / ``y@N`` (pixels). A size
    that is not a whole number (``x@-1``, ``y@1e3``, ``x@``) is a ValueError naming it: read
    as no size, the file would silently get a default sensor.
    """
    sizes: dict[str, int] = {}
    for raw in line.split(","):
        name, at, size = raw.strip().lower().partition("@")
        if at and name in ("x", "y"):
            if not (size.isascii() and size.isdigit()):
                raise ValueError(
                    f"the header's {raw.strip()!r}: the size after @ must be a "
                    "whole number of pixels"
                )
            sizes["width" if name == "x" else "height"] = int(size)
    return names_of(line), sizes


def is_event_header(line: str) -> bool:
    """Return True when `line` names the columns t, x, y and p (in any order, among others)."""
    return {"t", "x", "y", "p"} <= set(names_of(line))


def line(sensor: tuple[int, int]) -> str:
    """Return the header line dmt22 writes for a `sensor` of (width, height) pixels.

    ``t,x@W,y@H,p`` and a newline: faery's way of giving the size, read back by :func:`parse`.
    """
    width, height = sensor
    return f"t,x@{width},y@{height},p\n"
