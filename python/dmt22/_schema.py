"""Schemas of the JSON dmt22 reads from files: model metadata and ``corpus.json``.

A model's ``dmt22`` metadata and a corpus's ``corpus.json`` are checked (docs/design.md, Bad input).
Each check takes already-parsed JSON (:func:`load_json` parses it with a bounded size and
nesting depth) and raises :class:`dmt22.errors.BadModelError` naming the key, or
:class:`dmt22.errors.BadFileError` naming the file, for anything else: wrong types, a class
list that is not distinct strings, a step that is not a positive int in range, a sensor past
``_core.MAX_SENSOR_SIDE``, normalisation that is not finite numbers of the right length.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from dmt22 import _core
from dmt22._paths import read_input
from dmt22.errors import BadFileError, BadModelError, Dmt22Error, LimitError

#: Deepest nesting of lists and objects accepted in metadata or a manifest.
MAX_DEPTH = 16
#: Largest JSON text read (bytes): model metadata and corpus manifests are far smaller.
MAX_JSON_BYTES = 16 << 20
#: Range of a model's step (us): 1 ms to 60 s (the paper uses 30 ms). A shorter step would
#: make a recording into more steps than memory holds.
MIN_STEP_US, MAX_STEP_US = 1_000, 60_000_000
#: Most classes a model may name.
MAX_CLASSES = 1_000
#: Most digits of an integer in JSON: far more than any seed or size (2^64 has 20).
MAX_INT_DIGITS = 100


def _depth(value: Any, limit: int) -> int:
    """Nesting depth of parsed JSON, stopping past `limit`."""
    if limit < 0:
        return 1
    if isinstance(value, dict):
        return 1 + max((_depth(v, limit - 1) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_depth(v, limit - 1) for v in value), default=0)
    return 0


class _LongNumber(Exception):
    """An integer in JSON of more than MAX_INT_DIGITS digits (load_json's parse_int hook)."""


def _parse_int(text: str) -> int:
    """Json's parse_int: refuse more than MAX_INT_DIGITS digits before int() reads them.

    Python's int() raises a plain ValueError past 4300 digits (and is slow well before it).
    """
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _LongNumber(
            f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})"
        )
    return int(text)


def load_json(text: str | bytes, where: str, *, error: type[Dmt22Error]) -> Any:
    """Parse JSON of at most MAX_JSON_BYTES, MAX_DEPTH levels and integers of MAX_INT_DIGITS.

    Every JSON file dmt22 reads comes through here (corpus.json, run.json, model metadata,
    checkpoint fields, caches); `where` names it in errors, of class `error`.
    """

    def fail(msg: str) -> Dmt22Error:
        if error is BadModelError:
            return BadModelError(f"{where}: {msg}", key=None)
        if error is BadFileError:
            return BadFileError(f"{where}: {msg}", path=where)
        return error(f"{where}: {msg}")

    if len(text) > MAX_JSON_BYTES:
        raise fail(f"{len(text)} bytes of JSON is more than the {MAX_JSON_BYTES} read")
    try:
        value = json.loads(text, parse_int=_parse_int)
    except RecursionError:
        raise fail(f"JSON nested deeper than {MAX_DEPTH} levels") from None
    except _LongNumber as e:
        raise fail(str(e)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise fail(f"not JSON ({e})") from None
    if _depth(value, MAX_DEPTH) > MAX_DEPTH:
        raise fail(f"JSON nested deeper than {MAX_DEPTH} levels")
    return value


def read_json(
    path: str | Path,
    *,
    error: type[BadModelError | BadFileError] = BadFileError,
    root: str | Path | None = None,
) -> Any:
    """Read and parse the JSON file `path` (a regular file, inside `root` when given).

    At most MAX_JSON_BYTES (LimitError past it) and MAX_DEPTH levels; see :func:`load_json`.
    """
    text = read_input(path, MAX_JSON_BYTES, root=root)
    # errors name the file as the user knows it: under its root when `path` is relative to it
    where = path if root is None else Path(root, path)
    return load_json(text, str(where), error=error)


def _int(value: Any, key: str, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadModelError(f"{where}: {key} must be an integer, got {value!r:.60}", key=key)
    if not lo <= value <= hi:
        raise BadModelError(f"{where}: {key} = {value} is outside {lo}..{hi}", key=key)
    return value


def _floats(value: Any, key: str, where: str) -> list[float]:
    if not isinstance(value, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        raise BadModelError(f"{where}: {key} must be a list of numbers, got {value!r:.60}", key=key)
    if not all(math.isfinite(v) for v in value):
        raise BadModelError(f"{where}: {key} holds a value that is not finite: {value}", key=key)
    return [float(v) for v in value]


def check_classes(value: Any, where: str) -> list[str]:
    """Check a model's classes: a non-empty list of distinct, non-empty strings."""
    if not isinstance(value, list) or not all(isinstance(c, str) and c for c in value):
        raise BadModelError(
            f"{where}: classes must be a list of non-empty strings, got {value!r:.60}",
            key="classes",
        )
    if not 1 <= len(value) <= MAX_CLASSES:
        raise BadModelError(f"{where}: {len(value)} classes (1..{MAX_CLASSES})", key="classes")
    if len(set(value)) != len(value):
        dup = sorted({c for c in value if value.count(c) > 1})
        raise BadModelError(f"{where}: classes repeat {dup}", key="classes")
    return value


def check_pipeline(value: Any, where: str) -> dict[str, Any]:
    """Check a stored pipeline's types and ranges; keys are named ``pipeline.KEY`` in errors.

    :meth:`dmt22.features.pipeline.Pipeline.from_dict` then checks the meaning.
    """
    if not isinstance(value, dict):
        raise BadModelError(
            f"{where}: pipeline must be an object, got {type(value).__name__}", key="pipeline"
        )
    k = "pipeline."
    kind = value.get("kind")
    if kind not in ("roi", "tbr"):
        raise BadModelError(
            f"{where}: {k}kind must be 'roi' or 'tbr', got {kind!r:.40}", key=k + "kind"
        )
    side = int(_core.MAX_SENSOR_SIDE)
    width = _int(value.get("width", 240), k + "width", where, 1, 1 << 62)
    height = _int(value.get("height", 180), k + "height", where, 1, 1 << 62)
    try:
        _core.check_sensor(width, height, f"{where}: {k}width, {k}height")
    except LimitError as e:
        raise BadModelError(str(e), key=k + "width") from None
    step = _int(value.get("step_us", 30_000), k + "step_us", where, MIN_STEP_US, MAX_STEP_US)
    for name, lo, hi in (("roi_edge", 1, side), ("roi_min_events", 0, 1 << 31), ("tbr_bits", 1, 8)):
        if name in value:
            _int(value[name], k + name, where, lo, hi)
    if value.get("version") is not None:
        _int(value["version"], k + "version", where, 0, 1 << 31)
    crop = value.get("tbr_crop")
    if crop is not None:
        if not isinstance(crop, list) or len(crop) != 2:
            raise BadModelError(f"{where}: {k}tbr_crop must be [width, height]", key=k + "tbr_crop")
        _int(crop[0], k + "tbr_crop", where, 1, side)
        _int(crop[1], k + "tbr_crop", where, 1, side)
    mean = _floats(value.get("mean", []), k + "mean", where)
    std = _floats(value.get("std", []), k + "std", where)
    frame = value.get("roi_frame", "sensor")
    if frame not in ("sensor", "motion"):
        raise BadModelError(
            f"{where}: {k}roi_frame must be 'sensor' or 'motion', got {frame!r:.40}",
            key=k + "roi_frame",
        )
    want = (6 if frame == "motion" else 4) if kind == "roi" else 1
    if len(mean) != len(std) or len(mean) not in (0, want):
        raise BadModelError(
            f"{where}: {k}mean and {k}std need {want} values each for {kind} (or none), got "
            f"{len(mean)} and {len(std)}",
            key=k + "mean",
        )
    if any(s <= 0 for s in std):
        raise BadModelError(f"{where}: {k}std must be > 0, got {std}", key=k + "std")
    filters = value.get("filters")
    if filters is not None and not isinstance(filters, dict):
        raise BadModelError(f"{where}: {k}filters must be an object or null", key=k + "filters")
    del step
    return value


def check_model_metadata(info: Any, where: str, format_version: int) -> dict[str, Any]:
    """Check a model's parsed ``dmt22`` metadata entry.

    It must be an object with `format`, `classes` and `pipeline` of the right types and ranges.
    """
    if not isinstance(info, dict):
        raise BadModelError(
            f"{where}: the 'dmt22' metadata must be a JSON object, got {type(info).__name__}",
            key="dmt22",
        )
    if info.get("format") != format_version:
        raise BadModelError(
            f"{where}: model metadata format {info.get('format')!r:.40}, this dmt22 reads "
            f"{format_version}",
            key="format",
        )
    for key in ("classes", "pipeline"):
        if key not in info:
            raise BadModelError(f"{where}: the 'dmt22' metadata has no {key!r}", key=key)
    check_classes(info["classes"], where)
    check_pipeline(info["pipeline"], where)
    if "method" in info and not isinstance(info["method"], str):
        raise BadModelError(f"{where}: method must be a string", key="method")
    return info


def inside(root: Path, relative: Any, where: str, key: str) -> Path:
    """Resolve `relative` (a manifest's path) inside `root`, or raise BadFileError.

    It must be a relative path with no ``..`` whose real location (symlinks followed) stays
    in `root`.
    """
    if not isinstance(relative, str) or not relative:
        raise BadFileError(
            f"{where}: {key} must be a non-empty string, got {relative!r:.60}", path=where
        )
    p = Path(relative)
    if p.is_absolute() or ".." in p.parts or "\\" in relative or "\x00" in relative:
        raise BadFileError(
            f"{where}: {key} {relative!r:.80} is not a relative path inside the corpus "
            "(no absolute paths, no '..')",
            path=where,
        )
    real_root = root.resolve()
    full = (root / p).resolve()
    if not full.is_relative_to(real_root):
        raise BadFileError(
            f"{where}: {key} {relative!r:.80} leads outside the corpus (a symlink to {full})",
            path=where,
        )
    return root / p


#: A corpus's manifest, in its root folder.
MANIFEST = "corpus.json"


def has_manifest(root: Path) -> bool:
    """Tell whether `root` holds an entry named ``corpus.json``, whatever it is.

    A FIFO, a folder or a symlink of that name is a manifest too, so that
    :func:`check_corpus_manifest` refuses it (BadFileError) instead of the caller falling back
    to a corpus without one.
    """
    return os.path.lexists(root / MANIFEST)


def check_sensor_size(value: Any, where: str, key: str = "sensor") -> tuple[int, int]:
    """Check a manifest's sensor: ``[width, height]``, whole numbers in 1.._core.MAX_SENSOR_SIDE.

    BadFileError naming the file `where` and its `key` otherwise (the core's sensor check,
    given a negative or huge side, would fail with a plain OverflowError).
    """
    side = int(_core.MAX_SENSOR_SIDE)
    ok = isinstance(value, list) and len(value) == 2
    if not ok or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise BadFileError(
            f"{where}: {key} must be [width, height] integers, got {value!r:.60}", path=where
        )
    if not all(1 <= v <= side for v in value):
        raise BadFileError(
            f"{where}: {key} {value[0]} x {value[1]} is outside 1..{side} pixels a side",
            path=where,
        )
    width, height = _core.check_sensor(int(value[0]), int(value[1]), f"{where}: {key}")
    return int(width), int(height)


def corpus_sensor(root: Path) -> tuple[int, int] | None:
    """Return ``root/corpus.json``'s sensor (width, height), checked; None when it has none."""
    info = read_json(MANIFEST, error=BadFileError, root=root)
    sensor = info.get("sensor") if isinstance(info, dict) else None
    return None if sensor is None else check_sensor_size(sensor, str(root / MANIFEST))


def _same_classes(value: Any, classes: tuple[str, ...], where: str) -> None:
    """Raise BadFileError unless a manifest's ``classes`` `value` is the list `classes`."""
    if value == list(classes):
        return
    if not isinstance(value, list):
        got = f"not a list ({value!r:.60})"
    else:
        extra = [c for c in value if c not in classes]
        lacking = [c for c in classes if c not in value]
        got = (
            f"{len(value)} classes"
            + (f", unknown {extra!r:.80}" if extra else "")
            + (f", without {', '.join(lacking)}" if lacking else "")
            + ("" if extra or lacking or len(value) != len(classes) else ", in another order")
        )
    raise BadFileError(
        f"{where}: classes must be {', '.join(classes)} (the classes dmt22 trains, in that "
        f"order), got {got}",
        path=where,
    )


def check_corpus_manifest(
    root: Path, classes: tuple[str, ...] | None = None
) -> list[dict[str, Any]]:
    """Read and check ``root/corpus.json``; raise BadFileError naming the entry at fault.

    It is an object whose ``recordings`` is a list of objects with ``subject`` and ``take``
    (ints >= 0), ``setup`` and ``object`` (strings), and ``path``, ``labels`` (and optionally
    ``origin``) inside `root` (see :func:`inside`); its ``sensor``, when given, passes
    :func:`check_sensor_size`. Returns the entries with those paths
    resolved under `root`. The manifest itself goes the same one way in as its entries: a
    regular file, not a symlink that leads out of `root` (BadFileError).

    `classes`: the classes its labels are read as (training's); a ``classes`` list in the
    manifest must then be exactly those, in that order (a label file may name a class by its
    index), else BadFileError saying which differ. A manifest without ``classes`` is read.
    """
    manifest = root / MANIFEST
    where = str(manifest)
    info = read_json(MANIFEST, error=BadFileError, root=root)
    if not isinstance(info, dict) or not isinstance(info.get("recordings"), list):
        raise BadFileError(f"{where}: expected an object with a 'recordings' list", path=where)
    if info.get("sensor") is not None:
        check_sensor_size(info["sensor"], where)
    if classes is not None and "classes" in info:
        _same_classes(info["classes"], classes, where)
    out = []
    for i, r in enumerate(info["recordings"]):
        at = f"recordings[{i}]"
        if not isinstance(r, dict):
            raise BadFileError(f"{where}: {at} must be an object", path=where)
        for key in ("subject", "take"):
            v = r.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 1 << 31:
                raise BadFileError(
                    f"{where}: {at}.{key} must be an int >= 0, got {v!r:.40}", path=where
                )
        for key in ("setup", "object"):
            if not isinstance(r.get(key), str):
                raise BadFileError(f"{where}: {at}.{key} must be a string", path=where)
        entry = dict(r)
        for key in ("path", "labels", "origin"):
            if key in r or key != "origin":
                entry[key] = inside(root, r.get(key), where, f"{at}.{key}")
        out.append(entry)
    return out
