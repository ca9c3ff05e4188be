"""The five primitives and label files: CSV rows ``label,start_us,end_us``.

A label is a class name (case-insensitive) or its index in :data:`CLASSES`; the header line is
optional. EDAT24's label files hold only ``start_us, end_us``: read them with `default_label`.
The writer refuses what the reader would refuse or read back otherwise, by the same rules
(:func:`class_names_problem` for the class names, one check of the times and overlaps); a
model's class names are checked by the same rule when it is loaded or exported.
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22._args import is_whole
from dmt22._atomic import atomic_output
from dmt22._paths import read_input
from dmt22.errors import BadFileError, Dmt22Error

_I64_MAX = (1 << 63) - 1

#: The primitives, in the order of their class index.
CLASSES: tuple[str, ...] = tuple(_core.CLASSES)
#: Largest label file read (bytes).
MAX_LABEL_BYTES = 256 << 20
#: A label that is a class index (ASCII digits, an optional minus).
_INDEX = re.compile(r"-?[0-9]+")
#: The header line :func:`write_labels` writes; its first field can name no class.
HEADER = "label,start_us,end_us"


@dataclass(frozen=True)
class Segment:
    """One labelled stretch of a recording, ``start_us <= t < end_us`` (microseconds)."""

    label: str
    start_us: int
    end_us: int


def _is_index(token: str) -> bool:
    """Tell whether `token` is a class index (ASCII digits, an optional minus)."""
    return _INDEX.fullmatch(token) is not None


def class_name_problem(name: object) -> str | None:
    """Return why `name` cannot be a class name of a label file, or None when it can.

    The reader splits lines (any line break of ``str.splitlines``) and fields (``,``),
    strips the fields, takes an integer as a class index, matches names ignoring case and
    takes a first line whose first field is no class for the header; a name that any of
    these would change (or that is not UTF-8 text) would read back as another row, another
    class, or not at all.
    """
    if not isinstance(name, str) or not name:
        return f"a class name must be a non-empty string, got {name!r:.60}"
    if "," in name or name.splitlines() != [name]:
        return f"class name {name!r:.60} holds a comma or a line break (a label file's separators)"
    if name.strip() != name:
        return f"class name {name!r:.60} starts or ends with white space (the reader strips it)"
    if _is_index(name):
        return f"class name {name!r:.60} is an integer (the reader takes it for a class index)"
    if name.lower() == HEADER.split(",")[0]:
        return f"class name {name!r:.60} is the header's first field"
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return f"class name {name!r:.60} is not UTF-8 text"
    return None


def class_names_problem(classes: Iterable[object]) -> str | None:
    """Return why `classes` cannot be the classes of a label file, or None when they can.

    Each must pass :func:`class_name_problem`, and no two may differ only in case (the
    reader matches names ignoring case).
    """
    seen: dict[str, object] = {}
    for c in classes:
        why = class_name_problem(c)
        if why is not None:
            return why
        key = str(c).lower()
        if key in seen:
            return f"class names {seen[key]!r} and {c!r} differ only in case"
        seen[key] = c
    return None


def _class_of(text: str, classes: tuple[str, ...], where: str) -> str:
    token = text.strip()
    if _is_index(token):
        k = int(token)
        if not 0 <= k < len(classes):
            raise BadFileError(f"{where}: class index {k} is not in 0..{len(classes) - 1}")
        return classes[k]
    for c in classes:
        if c.lower() == token.lower():
            return c
    raise BadFileError(f"{where}: unknown class {token!r}; known: {', '.join(classes)}")


def _times_problem(start: int, end: int) -> str | None:
    """Return why ``start_us, end_us`` cannot be a segment's times, or None when they can."""
    if not 0 <= start <= _I64_MAX or not 0 <= end <= _I64_MAX:
        return f"start_us and end_us must be in 0..2^63-1 us, got {start} and {end}"
    if end <= start:
        return f"end_us {end} is not after start_us {start}"
    return None


def _first_overlap(segments: Sequence[Segment]) -> int | None:
    """Return the index of the first of `segments` (sorted by start) overlapping the one before."""
    for i, (a, b) in enumerate(itertools.pairwise(segments), start=1):
        if b.start_us < a.end_us:
            return i
    return None


def _is_header(fields: list[str], classes: tuple[str, ...]) -> bool:
    """Return True when a first row is a header, not data.

    A header's last field is no integer and its first field neither a known class (name or
    index) nor a number. A row that starts with a class or a number is data, however
    malformed: taken for a header it would be dropped without a word (``PickUp,0.5,10.7``).
    """
    if _is_index(fields[-1]):
        return False
    token = fields[0]
    if any(c.lower() == token.lower() for c in classes):
        return False
    try:
        float(token)
    except ValueError:
        return True
    return False


def read_labels(
    path: str | os.PathLike[str],
    *,
    classes: tuple[str, ...] = CLASSES,
    default_label: str | None = None,
) -> list[Segment]:
    """Read a label CSV; return its segments sorted by start.

    Raises ValueError naming the line for an unknown class, a bad number, a time outside
    ``0..2^63-1`` us (BadFileError), ``end_us <= start_us``, or overlapping segments.
    """
    p = Path(path)
    segments: list[tuple[Segment, int]] = []
    try:
        text = read_input(p, MAX_LABEL_BYTES).decode("utf-8")
    except UnicodeDecodeError as e:
        raise BadFileError(f"{p}: not UTF-8 text ({e})", path=str(p), offset=e.start) from None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        fields = [c.strip() for c in line.split(",")]
        where = f"{p}:{number}"
        if number == 1 and _is_header(fields, classes):
            continue
        if len(fields) == 2:
            if default_label is None:
                raise BadFileError(f"{where}: a row without a label; give default_label=")
            fields = [default_label, *fields]
        if len(fields) != 3:
            raise BadFileError(f"{where}: expected label,start_us,end_us; got {line!r}")
        label = _class_of(fields[0], classes, where)
        try:
            start, end = int(fields[1]), int(fields[2])
        except ValueError:
            raise BadFileError(f"{where}: start_us and end_us must be integers: {line!r}") from None
        why = _times_problem(start, end)
        if why is not None:
            raise BadFileError(f"{where}: {why}", path=str(p))
        segments.append((Segment(label, start, end), number))
    segments.sort(key=lambda s: s[0].start_us)
    i = _first_overlap([s for s, _ in segments])
    if i is not None:
        (a, la), (b, lb) = segments[i - 1], segments[i]
        raise BadFileError(
            f"{p}: the segment of line {lb} ({b.label} {b.start_us}..{b.end_us}) overlaps "
            f"line {la} ({a.label} {a.start_us}..{a.end_us})"
        )
    return [s for s, _ in segments]


def write_labels(
    path: str | os.PathLike[str],
    segments: Sequence[Segment],
    *,
    classes: tuple[str, ...] = CLASSES,
) -> None:
    """Write segments as ``label,start_us,end_us`` with a header, atomically, in start order.

    Each segment is checked by the rules :func:`read_labels` (with the same `classes`)
    applies: a label that is one of `classes` exactly (they pass
    :func:`class_names_problem`), whole-number times in ``0..2^63-1`` us with the end after
    the start, no two segments overlapping. Raises Dmt22Error naming the segment, and
    nothing is written.
    """
    why = class_names_problem(classes)
    if why is not None:
        raise Dmt22Error(f"{path}: not written: {why}")
    rows = sorted(enumerate(segments), key=lambda s: _start_of(path, *s))
    for i, s in rows:
        if not isinstance(s, Segment):
            raise Dmt22Error(f"{path}: not written: segment {i} is not a Segment: {s!r:.60}")
        if s.label not in classes:
            raise Dmt22Error(
                f"{path}: not written: segment {i}: label {s.label!r:.60} is not one of the "
                f"classes ({', '.join(classes)})"
            )
        if not is_whole(s.end_us):
            raise Dmt22Error(f"{path}: not written: segment {i}: end_us must be a whole number")
        why = _times_problem(int(s.start_us), int(s.end_us))
        if why is not None:
            raise Dmt22Error(f"{path}: not written: segment {i}: {why}")
    ordered = [s for _, s in rows]
    k = _first_overlap(ordered)
    if k is not None:
        a, b = rows[k - 1][0], rows[k][0]
        raise Dmt22Error(f"{path}: not written: segment {b} overlaps segment {a}")
    text = HEADER + "\n" + "".join(f"{s.label},{s.start_us},{s.end_us}\n" for s in ordered)
    with atomic_output(path) as f:
        f.write(text.encode("utf-8"))


def _start_of(path: str | os.PathLike[str], index: int, segment: object) -> int:
    """Return the start (us) of `segment` (number `index`) for sorting; Dmt22Error if none."""
    start = getattr(segment, "start_us", None)
    if not is_whole(start):
        raise Dmt22Error(
            f"{path}: not written: segment {index}: start_us must be a whole number, "
            f"got {start!r:.60}"
        )
    return int(start)  # type: ignore[arg-type]


def step_labels(
    times_us: npt.ArrayLike,
    step_us: int,
    labels: Sequence[Segment],
    classes: Sequence[str] = CLASSES,
) -> npt.NDArray[np.int8]:
    """One class index per step ``[t, t + step_us)``: the class of the segment covering most of it.

    Parameters
    ----------
    times_us : int array (steps,)
        Start of each step, microseconds.
    step_us : int
        Step length, microseconds.
    labels : sequence of Segment
        The recording's labelled segments.
    classes : sequence of str
        Class names, in index order (default :data:`CLASSES`).

    Returns
    -------
    int8 array (steps,)
        Per step the index of the class covering most of it; a tie goes to the segment that
        starts first; a step no segment touches gets -1.

    Raises Dmt22Error naming the argument for times that are not a 1-D array of whole numbers
    within +-2^62 us, a step that is not a whole number in 1..2^62 us, or a segment of a class
    not in `classes` or with times that are not whole numbers within +-2^62 us.
    """
    times = _args.array(times_us, "times_us", ndim=1, integral=True, bound=_args.MAX_ABS_T)
    step_us = _args.whole(step_us, "step_us", "i64", minimum=1, maximum=_args.MAX_ABS_T)
    index = {c: i for i, c in enumerate(classes)}
    if len(index) > 127:
        raise Dmt22Error(f"classes: {len(index)} names, more than the 127 an int8 label holds")
    labels = [_checked_segment(seg, index, i) for i, seg in enumerate(labels)]
    best = np.full(len(times), -1, np.int8)
    cover = np.zeros(len(times), np.int64)
    for seg in sorted(labels, key=lambda s: s.start_us):
        overlap = np.minimum(times + step_us, seg.end_us) - np.maximum(times, seg.start_us)
        better = overlap > cover
        best[better] = index[seg.label]
        cover[better] = overlap[better]
    return best


def _checked_segment(seg: Any, index: dict[str, int], i: int) -> Segment:
    """Return labels[`i`] if it is a Segment of a class in `index` with times dmt22 takes."""
    if not isinstance(seg, Segment):
        raise Dmt22Error(f"labels[{i}] must be a Segment, got {type(seg).__name__}")
    if seg.label not in index:
        raise Dmt22Error(f"labels[{i}]: unknown class {seg.label!r:.60}; known: {', '.join(index)}")
    for name in ("start_us", "end_us"):
        _args.whole(
            getattr(seg, name),
            f"labels[{i}].{name}",
            "i64",
            minimum=1 - _args.MAX_ABS_T,
            maximum=_args.MAX_ABS_T - 1,
        )
    return seg


def segments_of(
    labels: npt.ArrayLike, times: npt.ArrayLike, step_us: int
) -> list[tuple[int, int, int]]:
    """Merge runs of equal labels into (label, start_us, end_us); -1 runs are kept.

    `labels` and `times` (us) are 1-D arrays of whole numbers of the same length (times within
    +-2^62 us), `step_us` a whole number in 1..2^62 us; else Dmt22Error naming the argument.
    """
    lab = _args.array(labels, "labels", ndim=1, integral=True)
    t = _args.array(times, "times", ndim=1, integral=True, bound=_args.MAX_ABS_T)
    step_us = _args.whole(step_us, "step_us", "i64", minimum=1, maximum=_args.MAX_ABS_T)
    if len(lab) != len(t):
        raise Dmt22Error(f"labels and times differ in length: {len(lab)} and {len(t)}")
    if len(lab) == 0:
        return []
    cuts = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(lab)]])
    return [
        (int(lab[a]), int(t[a]), int(t[b - 1]) + step_us) for a, b in zip(starts, ends, strict=True)
    ]
