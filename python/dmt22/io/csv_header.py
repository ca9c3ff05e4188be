"""The header line of an event CSV file: its column names, and a size where the names give one.

dmt22 writes ``t,x,y,p``; faery writes ``t,x@W,y@H,on`` (the sensor width and height after
``@``, the polarity as ``on``). Both name the same four columns; names are case-insensitive.
"""

from __future__ import annotations

#: Other names of a column, as other tools write them.
ALIASES = {"on": "p"}


def parse(line: str) -> tuple[list[str], dict[str, int]]:
    """Return the column names of header `line` and the sizes named in it.

    Names are lower-cased, ``@N`` suffixes taken off and aliases (``on``) resolved; the
    sizes map ``width`` / ``height`` to the ``N`` of ``x@N`` / ``y@N`` (pixels).
    """
    names: list[str] = []
    sizes: dict[str, int] = {}
    for raw in line.split(","):
        name, _, size = raw.strip().lower().partition("@")
        name = ALIASES.get(name, name)
        names.append(name)
        if size.isdigit() and name in ("x", "y"):
            sizes["width" if name == "x" else "height"] = int(size)
    return names, sizes


def is_event_header(line: str) -> bool:
    """Return True when `line` names the columns t, x, y and p (in any order, among others)."""
    return {"t", "x", "y", "p"} <= set(parse(line)[0])
