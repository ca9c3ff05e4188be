"""Arguments of the public API, checked before they are used or reach the core.

The core's bindings take Rust integers (u16, u32, u64, usize, i64) and booleans; a value
they cannot hold would come back from pyo3 as a plain OverflowError or TypeError, which a
user cannot tell from a bug. Python code given a NaN, a string or a ragged list would fail
the same way, later. The checks here turn such a value into a
:class:`dmt22.errors.Dmt22Error` naming the argument, in one place: :func:`whole` and
:func:`optional` (whole numbers in a core type's range), :func:`switch` (booleans),
:func:`real` (finite numbers in a range), :func:`choice` (one of some names),
:func:`distinct` (a list that names nothing twice),
:func:`array` (an array of finite numbers of a given shape), :func:`outputs` (caller arrays
the core writes into) and :func:`host` (a host name or address a socket can be given).
"""

from __future__ import annotations

import ipaddress
import itertools
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22.errors import Dmt22Error

#: The range of each integer type the bindings take.
RANGES = {
    "u16": (0, (1 << 16) - 1),
    "i32": (-(1 << 31), (1 << 31) - 1),
    "u32": (0, (1 << 32) - 1),
    "u64": (0, (1 << 64) - 1),
    "usize": (0, (1 << 64) - 1),
    "i64": (-(1 << 63), (1 << 63) - 1),
}


def is_whole(value: Any) -> bool:
    """Tell whether `value` is a whole number (an int or numpy integer, not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


#: Most threads an argument takes (onnxruntime's, a thread pool's).
MAX_THREADS = 1024
#: Largest timestamp magnitude (us) dmt22 takes: 2^62 us, so sums of two stay in int64.
MAX_ABS_T = 1 << 62


#: Longest host name (characters, as sent: IDNA-encoded, without a final dot) and label.
MAX_HOST, MAX_LABEL = 253, 63


def host_problem(value: Any) -> str | None:
    """Say what keeps `value` from being a host name or IP address; None when it is one.

    A name must be text without spaces or control characters that the ``idna`` codec encodes
    (what ``socket`` does before resolving it: a name that is not UTF-8, an empty label or one
    of more than 63 characters fails there as a plain UnicodeError), at most 253 characters.
    """
    if not isinstance(value, str) or not value:
        return "is not a host name"
    try:
        ipaddress.ip_address(value)
        return None
    except ValueError:
        pass
    if any(c.isspace() or not c.isprintable() for c in value):
        return "holds a character a host name cannot hold"
    labels = value[:-1].split(".") if value.endswith(".") else value.split(".")
    if any(not label for label in labels):
        return "has an empty label (two dots in a row, or a dot first)"
    try:
        encoded = value.encode("idna")
    except UnicodeError:
        if any(len(label) > MAX_LABEL for label in labels):
            return f"has a label of more than {MAX_LABEL} characters"
        return "is not a name the IDNA encoding takes"
    if len(encoded.rstrip(b".")) > MAX_HOST:
        return f"is longer than {MAX_HOST} characters"
    return None


def host(value: Any, name: str) -> str:
    """Return `value` if it is a host name or IP address (:func:`host_problem`).

    Raises Dmt22Error naming `name` (the option or argument) otherwise.
    """
    problem = host_problem(value)
    if problem is not None:
        raise Dmt22Error(f"{name}: host {value!r:.80} {problem}")
    return str(value)


def whole(
    value: Any, name: str, kind: str, *, minimum: int | None = None, maximum: int | None = None
) -> int:
    """Return `value` as an int if it is a whole number (not a bool) that `kind` holds.

    `minimum` and `maximum` narrow the range (e.g. 1 for a time step in us). Raises
    Dmt22Error naming `name` otherwise.
    """
    if not is_whole(value):
        raise Dmt22Error(f"{name} must be a whole number, got {value!r:.60}")
    lo, hi = RANGES[kind]
    lo = lo if minimum is None else max(lo, minimum)
    hi = hi if maximum is None else min(hi, maximum)
    v = int(value)
    if not lo <= v <= hi:
        raise Dmt22Error(f"{name} must be in {lo}..{hi}, got {v}")
    return v


def optional(
    value: Any, name: str, kind: str, *, minimum: int | None = None, maximum: int | None = None
) -> int | None:
    """:func:`whole` for an argument that may be None."""
    return None if value is None else whole(value, name, kind, minimum=minimum, maximum=maximum)


def switch(value: Any, name: str) -> bool:
    """Return `value` if it is a bool (numpy's too); raise Dmt22Error naming `name` otherwise."""
    if not isinstance(value, (bool, np.bool_)):
        raise Dmt22Error(f"{name} must be True or False, got {value!r:.60}")
    return bool(value)


def threads(value: Any, name: str = "threads") -> int:
    """Return a thread count: a whole number in 1..MAX_THREADS (Dmt22Error naming `name`)."""
    return whole(value, name, "u32", minimum=1, maximum=MAX_THREADS)


def real(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
) -> float:
    """Return `value` as a float if it is a finite real number (not a bool) in range.

    `minimum` and `maximum` bound it inclusively, `above` strictly from below (e.g. 0 for a
    speed or a standard deviation). Raises Dmt22Error naming `name` otherwise.
    """
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    v = float(value) if ok else math.nan
    if not math.isfinite(v):
        raise Dmt22Error(f"{name} must be a finite number, got {value!r:.60}")
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        lo = "-inf" if minimum is None else f"{minimum:g}"
        hi = "inf" if maximum is None else f"{maximum:g}"
        raise Dmt22Error(f"{name} must be in {lo}..{hi}, got {v:g}")
    if above is not None and not v > above:
        raise Dmt22Error(f"{name} must be > {above:g}, got {v:g}")
    return v


def distinct(values: Any, name: str) -> list[Any]:
    """Return `values` as a list; Dmt22Error when one is given twice (``1`` and ``1.0`` too).

    A list of methods, rates or subsamples that repeats one would score it twice and count
    the repeat as another result.
    """
    out = list(values)
    for i, v in enumerate(out):
        if v in out[:i]:
            raise Dmt22Error(f"{name}: {v!r} given twice; give each once")
    return out


def choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """Return `value` if it is one of the strings `choices`; Dmt22Error listing them otherwise."""
    if not isinstance(value, str) or value not in choices:
        raise Dmt22Error(f"{name} must be one of {', '.join(choices)}, got {value!r:.60}")
    return value


def array(
    value: Any,
    name: str,
    *,
    ndim: int,
    integral: bool = False,
    bound: float | None = None,
) -> npt.NDArray[Any]:
    """Return `value` as an array of `ndim` dimensions of finite real numbers.

    `integral`: whole numbers only, returned as int64; `bound`: every value's magnitude below it.
    A ragged list, strings, objects, bools, NaN or infinity, another number of dimensions or a
    value out of bounds raise Dmt22Error naming `name` (and the first bad index).
    """
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:  # ragged lists, objects numpy cannot hold
        raise Dmt22Error(f"{name} must be an array of numbers ({e})") from None
    if arr.ndim != ndim:
        raise Dmt22Error(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if arr.size == 0 and arr.dtype.kind not in "iu":
        arr = arr.astype(np.int64 if integral else np.float64)  # an empty list is float64
    if arr.dtype.kind not in "iuf":
        what = "whole numbers" if integral else "numbers"
        raise Dmt22Error(f"{name} must hold {what}, got dtype {arr.dtype}")
    if arr.dtype.kind == "f":
        # a float array of whole numbers is taken as one; int64 holds magnitudes below 2^63
        bad = ~np.isfinite(arr)
        if integral:
            with np.errstate(invalid="ignore"):
                bad |= (np.floor(arr) != arr) | (np.abs(arr) >= 2.0**63)
        if bad.any():
            i = tuple(int(k) for k in np.argwhere(bad)[0])
            what = "a whole number in int64" if integral else "a finite number"
            raise Dmt22Error(f"{name}{list(i)} = {arr[i]} is not {what}")
    if bound is not None and arr.size:
        out = (arr >= bound) | (arr <= -bound) if arr.dtype.kind != "u" else arr >= bound
        if out.any():
            i = tuple(int(k) for k in np.argwhere(out)[0])
            raise Dmt22Error(f"{name}{list(i)} = {arr[i]} is past +-{bound:.0f}")
    return arr.astype(np.int64, copy=False) if integral else arr


def outputs(
    value: Any,
    name: str,
    dtypes: tuple[Any, ...],
    length: int,
    inputs: dict[str, npt.NDArray[Any]],
) -> tuple[Any, ...]:
    """Return caller arrays the core writes into, checked: Dmt22Error naming the one at fault.

    `value` must be a tuple or list of ``len(dtypes)`` numpy arrays, each 1-D, of exactly its
    dtype, C-contiguous, aligned, writeable, at least `length` long, sharing memory with no
    other one nor with the arrays the same call reads (`inputs`, by name): the core borrows
    each one mutably, and pyo3 would panic on any of these.
    """
    if not isinstance(value, (tuple, list)) or len(value) != len(dtypes):
        got = len(value) if isinstance(value, (tuple, list)) else type(value).__name__
        raise Dmt22Error(f"{name} must be a tuple of {len(dtypes)} arrays, got {got}")
    for i, (a, dtype) in enumerate(zip(value, dtypes, strict=True)):
        at = f"{name}[{i}]"
        if not isinstance(a, np.ndarray):
            raise Dmt22Error(f"{at} must be a numpy array, got {type(a).__name__}")
        if a.dtype != np.dtype(dtype) or a.ndim != 1:
            raise Dmt22Error(
                f"{at} must be a 1-D array of {np.dtype(dtype)}, got {a.ndim}-D {a.dtype}"
            )
        if not (a.flags.c_contiguous and a.flags.aligned and a.flags.writeable):
            raise Dmt22Error(f"{at} must be contiguous, aligned and writeable (np.empty)")
        if len(a) < length:
            raise Dmt22Error(f"{at} holds {len(a)} slots, fewer than the {length} events")
    for i, j in itertools.combinations(range(len(value)), 2):
        if np.may_share_memory(value[i], value[j]):
            raise Dmt22Error(f"{name}[{i}] and {name}[{j}] share memory: give separate arrays")
    for i, a in enumerate(value):
        for key, src in inputs.items():
            if np.may_share_memory(a, src):
                raise Dmt22Error(
                    f"{name}[{i}] shares memory with the input's {key}: give new arrays"
                )
    return tuple(value)
