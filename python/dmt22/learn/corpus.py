"""A corpus of labelled recordings, its evaluation protocols and a feature cache.

Design notes: docs/design.md, Data.

The layout is DMT22's: ``<root>/subject<k>/<setup>/<object>_<take>.<ext>`` with
``<object>_<take>_labels.csv`` beside it, setup ``right`` or ``left``; any event format
:func:`dmt22.io.read` reads. A ``corpus.json`` (written by :mod:`dmt22.synth`) lists the
recordings; without one the layout is searched. Needs numpy only.

Protocols (recordings are split, never windows of one recording; docs/design.md, Classifiers,
training, evaluation):

- ``loso``: one fold per subject, tested on that subject, trained on the others; the left-sided
  setups are left out (the paper's Fig. 15).
- ``random``: `repeats` seeded splits of the right-sided recordings, 85 % train, 15 % test.
- ``s5-left`` / ``s5-right``: trained on every subject but the last (subject 5), tested on its
  left- / right-sided setup; `repeats` seeds (the paper's Fig. 16).
- ``all`` (not one of the paper's): one fold that trains on every recording, both setups,
  and tests on its validation recordings; for a model to ship or to fine-tune on a few
  recordings of a new bench. Below :data:`ALL_MIN_HELD_OUT` recordings nothing is held out:
  every recording trains and is also the validation and test set.

Each fold holds out 15 % of its training recordings (at least one) for early stopping.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from dmt22 import io
from dmt22._paths import inside, load_npy
from dmt22._schema import check_corpus_manifest, has_manifest
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.features.pipeline import Pipeline
from dmt22.labels import CLASSES, read_labels, step_labels

PROTOCOLS = ("loso", "random", "s5-left", "s5-right")
#: Protocols beside the paper's: ``all`` (see the module docs).
EXTRA_PROTOCOLS = ("all",)
#: Fewest recordings of which protocol ``all`` holds 15 % out for validation.
ALL_MIN_HELD_OUT = 7
_NAME = re.compile(r"^(?P<object>.+)_(?P<take>\d+)$")
_EXTS = (".aedat", ".aedat4", ".npz", ".npy", ".csv")


@dataclass(frozen=True)
class Recording:
    """One labelled recording of a corpus."""

    subject: int
    setup: str
    object: str
    take: int
    path: Path
    labels: Path

    @property
    def id(self) -> str:
        """``subject<k>/<setup>/<object>_<take>``, unique in a corpus."""
        return f"subject{self.subject}/{self.setup}/{self.object}_{self.take}"


@dataclass(frozen=True)
class Fold:
    """Recording ids of one train / validation / test split."""

    name: str
    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]
    seed: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "name": self.name,
            "train": list(self.train),
            "val": list(self.val),
            "test": list(self.test),
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Fold:
        """Read back :meth:`to_dict`."""
        return cls(d["name"], tuple(d["train"]), tuple(d["val"]), tuple(d["test"]), d["seed"])


def fold_seed(seed: int, k: int) -> int:
    """Return the seed of fold `k` of a run seeded `seed`, drawn from the pair.

    So no two (seed, fold) cells of a grid share one, as ``seed + k`` would (run 1 fold 0 and
    run 0 fold 1).
    """
    return int(np.random.SeedSequence([seed, k, 13]).generate_state(1)[0] >> 1)


def discover(root: str | os.PathLike[str]) -> list[Recording]:
    """List the recordings of a corpus, sorted by id; raise ValueError when there are none.

    Uses ``corpus.json`` when present (whatever it is: one that is not a regular file inside
    the corpus is a BadFileError, not a corpus without one; so is one whose ``classes`` are
    not :data:`CLASSES`, the classes trained, in their order), else searches
    ``subject<k>/<setup>/`` for event files with a ``_labels.csv`` beside them (a recording
    without its labels file is an error). A missing folder is FileNotFoundError; a file that
    is not a folder, BadFileError.
    """
    base = Path(root)
    if not base.is_dir():
        if not base.exists():
            raise FileNotFoundError(errno.ENOENT, "no such corpus folder", str(base))
        raise BadFileError(f"{base}: not a folder; give a corpus folder", path=str(base))
    found: list[Recording] = []
    if has_manifest(base):
        for r in check_corpus_manifest(base, CLASSES):
            found.append(
                Recording(r["subject"], r["setup"], r["object"], r["take"], r["path"], r["labels"])
            )
    else:
        for folder in sorted(base.glob("subject*/*")):
            m = re.fullmatch(r"subject(\d+)", folder.parent.name)
            if m is None or not folder.is_dir():
                continue
            for f in sorted(folder.iterdir()):
                name = _NAME.match(f.stem)
                if f.suffix.lower() not in _EXTS or name is None or f.stem.endswith("_origin"):
                    continue
                labels = f.with_name(f"{f.stem}_labels.csv")
                if not labels.is_file():
                    raise Dmt22Error(f"{f}: no labels file {labels.name} beside it")
                # as for corpus.json's entries: a file (or a subject folder) that is a symlink
                # out of the corpus is refused, not read
                for path in (f, labels):
                    inside(base, path.relative_to(base))
                found.append(
                    Recording(
                        int(m.group(1)),
                        folder.name,
                        name["object"],
                        int(name["take"]),
                        f,
                        labels,
                    )
                )
    if not found:
        raise Dmt22Error(
            f"{base}: no recordings found (expected corpus.json or "
            "subject<k>/<setup>/<object>_<take>.<ext> with _labels.csv beside each)"
        )
    ids = [r.id for r in found]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise Dmt22Error(f"{base}: recordings with the same id: {', '.join(dup)}")
    return sorted(found, key=lambda r: r.id)


def _split(
    ids: Sequence[str], fraction: float, rng: np.random.Generator
) -> tuple[list[str], list[str]]:
    """Shuffle `ids`; return (rest, held) with max(1, round(fraction * n)) held out."""
    order = list(rng.permutation(len(ids)))
    n_held = max(1, round(fraction * len(ids))) if len(ids) > 1 else 0
    held = sorted(ids[i] for i in order[:n_held])
    rest = sorted(ids[i] for i in order[n_held:])
    return rest, held


def folds(
    recordings: Sequence[Recording],
    protocol: str,
    *,
    seed: int = 0,
    repeats: int | None = None,
    val_fraction: float = 0.15,
) -> list[Fold]:
    """Make the folds of a protocol (see the module docs); seeded, deterministic.

    `repeats` (random, s5-*): splits or seeds, default 5 for random and 3 for s5-*; LOSO has
    one fold per subject. Raises ValueError when the corpus lacks what the protocol needs.
    """
    if protocol not in PROTOCOLS + EXTRA_PROTOCOLS:
        known = ", ".join(PROTOCOLS + EXTRA_PROTOCOLS)
        raise Dmt22Error(f"protocol must be one of {known}, got {protocol!r}")
    right = [r for r in recordings if r.setup != "left"]
    subjects = sorted({r.subject for r in recordings})
    out: list[Fold] = []

    def fold(name: str, train: list[str], test: list[str], k: int) -> Fold:
        rng = np.random.default_rng([seed, k, 7])
        rest, val = _split(sorted(train), val_fraction, rng)
        if not rest or not test:
            raise Dmt22Error(f"protocol {protocol}: fold {name} has no training or test data")
        return Fold(name, tuple(rest), tuple(val), tuple(sorted(test)), fold_seed(seed, k))

    if protocol == "all":
        ids = sorted(r.id for r in recordings)
        if not ids:
            raise Dmt22Error("protocol all: the corpus has no recordings")
        rest, val = ids, ids
        if len(ids) >= ALL_MIN_HELD_OUT:
            rest, val = _split(ids, val_fraction, np.random.default_rng([seed, 0, 7]))
        return [Fold("all", tuple(rest), tuple(val), tuple(val), fold_seed(seed, 0))]
    if protocol == "loso":
        if len(subjects) < 2:
            raise Dmt22Error(f"loso needs at least 2 subjects, the corpus has {len(subjects)}")
        for k in subjects:
            test = [r.id for r in right if r.subject == k]
            train = [r.id for r in right if r.subject != k]
            if test:
                out.append(fold(f"subject{k}", train, test, k))
    elif protocol == "random":
        ids = sorted(r.id for r in right)
        for k in range(repeats or 5):
            train, test = _split(ids, 0.15, np.random.default_rng([seed, k, 3]))
            out.append(fold(f"split{k}", train, test, k))
    else:
        last = subjects[-1]
        setup = protocol.split("-")[1]
        test = [r.id for r in recordings if r.subject == last and r.setup == setup]
        train = [r.id for r in right if r.subject != last]
        if not test:
            raise Dmt22Error(
                f"{protocol}: the corpus has no {setup}-sided recordings of subject{last}"
            )
        for k in range(repeats or 3):
            out.append(fold(f"seed{k}", train, test, k))
    return out


@dataclass
class Steps:
    """The steps of one recording: start times, features (not normalised) and class indices."""

    id: str
    times: npt.NDArray[np.int64]
    features: npt.NDArray[Any]
    labels: npt.NDArray[np.int8]

    def __len__(self) -> int:
        return len(self.times)

    def window(self, start: int, length: int) -> npt.NDArray[Any]:
        """Copy of the features of steps ``start .. start + length`` (fewer at the end)."""
        return np.array(self.features[start : start + length])


def _fingerprint(path: Path) -> list[Any]:
    st = path.stat()
    return [str(path.resolve()), st.st_size, st.st_mtime_ns]


def default_cache() -> Path:
    """``$XDG_CACHE_HOME/dmt22/features`` (default ``~/.cache/dmt22/features``)."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dmt22" / "features"


class CachedSteps:
    """The steps of one recording in the feature cache, its features read by memory map.

    ``times`` and ``labels`` (small) are held; :attr:`features` maps the cached array afresh
    on every access and the map closes when the returned array is dropped, so reading windows
    never keeps a corpus's frames in memory. It stands in wherever a :class:`Steps` is read.
    Picklable (a folder and two small arrays), so it crosses to DataLoader worker processes.
    """

    def __init__(
        self,
        id: str,
        folder: Path,
        times: npt.NDArray[np.int64],
        labels: npt.NDArray[np.int8],
    ) -> None:
        self.id, self.folder, self.times, self.labels = id, folder, times, labels

    def __len__(self) -> int:
        return len(self.times)

    @property
    def features(self) -> npt.NDArray[Any]:
        """The features (steps, *feature_shape), memory-mapped read-only."""
        path = self.folder / "features.npy"
        # numpy cannot map an empty array
        out = load_npy(path, mmap=bool(len(self.times)), max_bytes=MAX_CACHE_BYTES)
        if len(out) != len(self.times):
            raise BadFileError(
                f"{path}: {len(out)} steps of features, the entry's times {len(self.times)}; "
                f"delete the cache entry {self.folder} to rebuild it",
                path=str(path),
            )
        return out

    def window(self, start: int, length: int) -> npt.NDArray[Any]:
        """Copy of the features of steps ``start .. start + length`` (fewer at the end)."""
        return np.array(self.features[start : start + length])

    def load(self) -> Steps:
        """Read everything into memory."""
        return Steps(self.id, self.times, np.array(self.features), self.labels)

    def __repr__(self) -> str:
        return f"CachedSteps({self.id!r}, {len(self)} steps, {self.folder})"


_T = TypeVar("_T")

#: A progress callback: ``progress(done, total, id)`` after each recording.
ProgressCallback = Callable[[int, int, str], None]


def _each(
    recordings: Sequence[Recording],
    get: Callable[[Recording], _T],
    progress: ProgressCallback | None,
) -> dict[str, _T]:
    """``get`` of every recording, by id, calling ``progress(done, total, id)`` after each."""
    out = {}
    for i, rec in enumerate(recordings):
        out[rec.id] = get(rec)
        if progress is not None:
            progress(i + 1, len(recordings), rec.id)
    return out


#: Largest cache file read (bytes).
MAX_CACHE_BYTES = 1 << 40


def _check_entry(
    folder: Path,
    times: npt.NDArray[Any],
    labels: npt.NDArray[Any],
    features: tuple[int, ...],
    step_shape: tuple[int, ...],
) -> None:
    """Refuse a cache entry that is not what :meth:`FeatureStore.entry` writes.

    Labels must be int8 class indices in -1 .. len(CLASSES) - 1 (one out of range would be
    trained on as a class that does not exist, or index past the loss's classes), times one
    increasing int64 per step, features of the pipeline's shape.
    """

    def bad(name: str, why: str) -> BadFileError:
        path = str(folder / name)
        return BadFileError(f"{path}: {why}; delete {folder} to make the entry again", path)

    n = len(times)
    if times.dtype != np.int64 or times.ndim != 1 or (n > 1 and bool(np.any(np.diff(times) <= 0))):
        raise bad("times.npy", "not one increasing int64 start time per step")
    if labels.dtype != np.int8 or labels.shape != (n,):
        raise bad("labels.npy", f"not {n} int8 labels (got {labels.dtype} {labels.shape})")
    if n and (int(labels.min()) < -1 or int(labels.max()) >= len(CLASSES)):
        raise bad("labels.npy", f"labels outside -1 .. {len(CLASSES) - 1}")
    if features != (n, *step_shape):
        raise bad("features.npy", f"features of shape {features}, not {(n, *step_shape)}")


def _read_entry(
    folder: Path, step_shape: tuple[int, ...]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int8]]:
    """Read a cache entry's times and labels through the one way in, checked by `_check_entry`."""
    times = load_npy(folder / "times.npy", max_bytes=MAX_CACHE_BYTES)
    labels = load_npy(folder / "labels.npy", max_bytes=MAX_CACHE_BYTES)
    features = load_npy(folder / "features.npy", mmap=bool(len(times)), max_bytes=MAX_CACHE_BYTES)
    _check_entry(folder, times, labels, features.shape, step_shape)
    return times, labels


class FeatureStore:
    """Features of recordings under a pipeline, made once and cached on disk.

    The cache key is the recording's and labels file's path, size and modification time plus the
    pipeline's feature options (:meth:`Pipeline.cache_key`); `cache` None disables the cache.
    An entry is a folder ``<key>.steps/`` of uncompressed ``times.npy``, ``features.npy`` and
    ``labels.npy``, written atomically (a temporary folder, then a rename), so windows can be
    memory-mapped (:meth:`entry`). A recording of no steps (no events) is a BadFileError
    naming it: training, validation and testing each need at least one step.
    """

    def __init__(self, pipeline: Pipeline, cache: str | os.PathLike[str] | None = None) -> None:
        self.pipeline = pipeline
        self.cache = Path(cache) if cache is not None else None

    def _key(self, rec: Recording) -> str:
        raw = json.dumps(
            [_fingerprint(rec.path), _fingerprint(rec.labels), self.pipeline.cache_key(), CLASSES]
        )
        return hashlib.sha256(raw.encode()).hexdigest()[:32]

    def _make(self, rec: Recording) -> Steps:
        events = io.read(rec.path)
        times, feats = self.pipeline.steps(events)
        self._learnable(rec, len(times))
        labels = step_labels(times, self.pipeline.step_us, read_labels(rec.labels))
        return Steps(rec.id, times, feats, labels)

    def _learnable(self, rec: Recording, steps: int) -> None:
        """Refuse a recording of no steps: nothing to train, validate or test on.

        A BadFileError naming the recording, before any model sees a sequence of length 0
        (the corpus is the user's to fix: leave the recording out).
        """
        if steps == 0:
            kept = ", or none that the filters keep" if self.pipeline.filters else ""
            raise BadFileError(
                f"{rec.path}: no steps of features (the recording holds no events{kept}); "
                "a corpus's recordings need at least one step to learn from: leave it out",
                path=str(rec.path),
            )

    def entry(self, rec: Recording) -> CachedSteps:
        """Return the cache entry of `rec`, making it first when missing (needs a cache)."""
        if self.cache is None:
            raise Dmt22Error("FeatureStore.entry needs a cache folder (cache=None keeps none)")
        folder = self.cache / f"{self._key(rec)}.steps"
        if not (folder / "labels.npy").is_file():
            steps = self._make(rec)
            self.cache.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=self.cache))
            try:
                np.save(tmp / "times.npy", steps.times)
                np.save(tmp / "features.npy", np.ascontiguousarray(steps.features))
                np.save(tmp / "labels.npy", steps.labels)  # written last: marks it complete
                try:
                    os.replace(tmp, folder)
                except OSError:
                    if not (folder / "labels.npy").is_file():
                        raise
                    # another process made the same entry first; theirs is equal
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        times, labels = _read_entry(folder, self.pipeline.feature_shape)
        self._learnable(rec, len(times))  # an entry made before recordings of no steps were refused
        return CachedSteps(rec.id, folder, times, labels)

    def load(self, rec: Recording) -> Steps:
        """Return the steps of `rec` in memory (from the cache when there)."""
        if self.cache is None:
            return self._make(rec)
        return self.entry(rec).load()

    def entries(
        self, recordings: Sequence[Recording], progress: ProgressCallback | None = None
    ) -> dict[str, CachedSteps]:
        """Return the cache entry of every recording, by id (features stay on disk)."""
        return _each(recordings, self.entry, progress)

    def load_all(
        self, recordings: Sequence[Recording], progress: ProgressCallback | None = None
    ) -> dict[str, Steps]:
        """Return the steps of every recording, by id."""
        return _each(recordings, self.load, progress)
