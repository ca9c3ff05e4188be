"""Whole-number and switch arguments of the public API, checked before they reach the core.

The core's bindings take Rust integers (u16, u32, u64, usize, i64) and booleans; a value
they cannot hold would come back from pyo3 as a plain OverflowError or TypeError, which a
user cannot tell from a bug. :func:`whole` and :func:`switch` turn such a value into a
:class:`dmt22.errors.Dmt22Error` naming the argument, in one place.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dmt22.errors import Dmt22Error

#: The range of each integer type the bindings take.
RANGES = {
    "u16": (0, (1 << 16) - 1),
    "u32": (0, (1 << 32) - 1),
    "u64": (0, (1 << 64) - 1),
    "usize": (0, (1 << 64) - 1),
    "i64": (-(1 << 63), (1 << 63) - 1),
}


def is_whole(value: Any) -> bool:
    """Tell whether `value` is a whole number (an int or numpy integer, not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def whole(value: Any, name: str, kind: str, *, minimum: int | None = None) -> int:
    """Return `value` as an int if it is a whole number (not a bool) that `kind` holds.

    `minimum` narrows the range from below (e.g. 1 for a time step in us). Raises
    Dmt22Error naming `name` otherwise.
    """
    if not is_whole(value):
        raise Dmt22Error(f"{name} must be a whole number, got {value!r:.60}")
    lo, hi = RANGES[kind]
    lo = lo if minimum is None else max(lo, minimum)
    v = int(value)
    if not lo <= v <= hi:
        raise Dmt22Error(f"{name} must be in {lo}..{hi}, got {v}")
    return v


def optional(value: Any, name: str, kind: str, *, minimum: int | None = None) -> int | None:
    """:func:`whole` for an argument that may be None."""
    return None if value is None else whole(value, name, kind, minimum=minimum)


def switch(value: Any, name: str) -> bool:
    """Return `value` if it is a bool (numpy's too); raise Dmt22Error naming `name` otherwise."""
    if not isinstance(value, (bool, np.bool_)):
        raise Dmt22Error(f"{name} must be True or False, got {value!r:.60}")
    return bool(value)
