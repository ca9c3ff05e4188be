"""Metrics of per-step predictions and the evaluation report of runs.

Design notes: docs/design.md, Classifiers, training, evaluation.

Needs numpy only (matplotlib for the figures): it reads the ``predictions.npz`` that training
writes per fold, so evaluating needs no torch.

Steps whose true label is -1 (no segment covers them) are not counted. Precision of a class that
is never predicted, and recall of a class that never occurs, are NaN (left out of the means).
"""

from __future__ import annotations

import itertools
import math
import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22._paths import inside_names, is_regular, open_input, plain_name
from dmt22._schema import read_json
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.io.npz import read_npz
from dmt22.labels import CLASSES
from dmt22.learn.config import METHODS
from dmt22.learn.corpus import EXTRA_PROTOCOLS, PROTOCOLS


@dataclass(frozen=True)
class Metrics:
    """Step-level metrics of predictions against labels.

    Accuracy (0-1), per-class precision / recall / F1, the confusion matrix (rows true, columns
    predicted) and the class support (steps).
    """

    accuracy: float
    precision: tuple[float, ...]
    recall: tuple[float, ...]
    f1: tuple[float, ...]
    confusion: tuple[tuple[int, ...], ...]
    support: tuple[int, ...]
    classes: tuple[str, ...] = CLASSES

    @property
    def macro_f1(self) -> float:
        """Mean F1 over the classes that occur or are predicted."""
        vals = [v for v in self.f1 if not math.isnan(v)]
        return float(np.mean(vals)) if vals else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN as null)."""

        def clean(v: tuple[float, ...]) -> list[float | None]:
            return [None if math.isnan(x) else x for x in v]

        return {
            "accuracy": self.accuracy,
            "macro_f1": self.macro_f1,
            "precision": clean(self.precision),
            "recall": clean(self.recall),
            "f1": clean(self.f1),
            "confusion": [list(r) for r in self.confusion],
            "support": list(self.support),
            "classes": list(self.classes),
        }


def metrics(
    y_true: npt.ArrayLike, y_pred: npt.ArrayLike, classes: Sequence[str] = CLASSES
) -> Metrics:
    """Metrics of predicted class indices against true ones (true -1 = not counted)."""
    t = np.asarray(y_true, np.int64)
    p = np.asarray(y_pred, np.int64)
    if t.shape != p.shape:
        raise Dmt22Error(f"y_true and y_pred differ in shape: {t.shape} vs {p.shape}")
    k = len(classes)
    keep = t >= 0
    t, p = t[keep], p[keep]
    if ((t >= k) | (p < 0) | (p >= k)).any():
        raise Dmt22Error(f"class indices must be in 0..{k - 1}")
    conf = np.bincount(t * k + p, minlength=k * k).reshape(k, k)
    tp = np.diag(conf).astype(np.float64)
    pred_n, true_n = conf.sum(axis=0), conf.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(pred_n > 0, tp / pred_n, np.nan)
        recall = np.where(true_n > 0, tp / true_n, np.nan)
        denom = precision + recall
        f1 = np.where(denom > 0, 2 * precision * recall / denom, 0.0)
    # F1 is undefined when a class neither occurs nor is predicted
    f1 = np.where((pred_n == 0) & (true_n == 0), np.nan, np.nan_to_num(f1, nan=0.0))
    return Metrics(
        accuracy=float(tp.sum() / max(len(t), 1)) if len(t) else float("nan"),
        precision=tuple(float(v) for v in precision),
        recall=tuple(float(v) for v in recall),
        f1=tuple(float(v) for v in f1),
        confusion=tuple(tuple(int(v) for v in row) for row in conf),
        support=tuple(int(v) for v in true_n),
        classes=tuple(classes),
    )


@dataclass(frozen=True)
class FoldPredictions:
    """A fold's test predictions: per recording id, step times, true labels, probabilities."""

    fold: str
    ids: tuple[str, ...]
    times: list[npt.NDArray[np.int64]]
    labels: list[npt.NDArray[np.int8]]
    probabilities: list[npt.NDArray[np.float32]]

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], fold: str, test: Sequence[str] | None = None
    ) -> FoldPredictions:
        """Read a ``predictions.npz``; raise BadFileError when it is not one dmt22 wrote.

        As training writes it: at least one test recording (exactly the ids `test`, the fold's
        test list in ``run.json``, when given), each id once; per recording, whole-number step
        times that increase; labels in -1..classes - 1; probabilities finite and in 0..1.
        """
        where = str(path)

        def bad(msg: str) -> BadFileError:
            return BadFileError(f"{where}: {msg}", path=where)

        with open_input(path) as f:
            d = read_npz(Path(path), file=f)
        need = ("offsets", "ids", "times", "labels", "probabilities")
        if missing := [k for k in need if k not in d]:
            raise bad(f"not a predictions file: no {', '.join(missing)}")
        off, ids, times, labels, probs = (d[k] for k in need)
        n = len(times) if times.ndim == 1 else -1
        if off.ndim != 1 or off.dtype.kind not in "iu" or len(off) != len(ids) + 1:
            raise bad(f"offsets must be {len(ids) + 1} integers (one more than the ids)")
        if len(off) and (off[0] != 0 or off[-1] != n or (np.diff(off) < 0).any()):
            raise bad(f"offsets must rise from 0 to the {n} steps")
        if len(ids) == 0 or n == 0:
            raise bad("no test recordings or steps (a fold is tested on at least one step)")
        if labels.shape != (n,) or probs.ndim != 2 or len(probs) != n:
            raise bad(
                f"times {times.shape}, labels {labels.shape} and probabilities {probs.shape} "
                "must have one row per step"
            )
        if labels.dtype.kind not in "iu" or probs.dtype.kind != "f" or ids.dtype.kind not in "UO":
            raise bad("labels must be integers, probabilities floats and ids strings")
        if labels.size and (labels.min() < -1 or labels.max() >= probs.shape[1]):
            raise bad(f"labels must be in -1..{probs.shape[1] - 1} (the classes)")
        _check_steps(bad, [str(i) for i in ids], off, times, probs, test)
        cut = [slice(int(a), int(b)) for a, b in itertools.pairwise(off)]
        return cls(
            fold,
            tuple(str(i) for i in ids),
            [times[s] for s in cut],
            [labels[s] for s in cut],
            [probs[s] for s in cut],
        )

    def metrics(self) -> Metrics:
        """Metrics over all test steps of the fold."""
        t = np.concatenate(self.labels) if self.labels else np.zeros(0, np.int8)
        p = np.concatenate([q.argmax(-1) for q in self.probabilities]) if self.labels else t
        return metrics(t, p)


def _check_steps(
    bad: Any,
    ids: list[str],
    offsets: npt.NDArray[Any],
    times: npt.NDArray[Any],
    probs: npt.NDArray[Any],
    test: Sequence[str] | None,
) -> None:
    """Apply the checks of :meth:`FoldPredictions.load` past the shapes (`bad(msg)`: the error)."""
    if probs.shape[1] != len(CLASSES):
        raise bad(
            f"probabilities have {probs.shape[1]} columns, not one per class ({len(CLASSES)})"
        )
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise bad(f"ids name a recording more than once: {', '.join(dup)[:200]}")
    if test is not None and sorted(ids) != sorted(test):
        raise bad(f"ids ({len(ids)}) are not the fold's {len(test)} test recordings in run.json")
    if times.dtype.kind not in "iu":
        raise bad(f"times must be whole numbers (us), got {times.dtype}")
    rising = np.diff(times.astype(np.int64)) > 0
    starts = offsets[1:-1].astype(np.int64)  # a recording's first step need not follow
    rising[starts[(starts > 0) & (starts < len(times))] - 1] = True
    if not rising.all():
        at = int(np.argmin(rising)) + 1
        raise bad(f"times must increase within each recording (step {at} does not)")
    if not np.isfinite(probs).all() or probs.min() < 0 or probs.max() > 1:
        n = int(np.count_nonzero(~np.isfinite(probs)))
        raise bad(f"probabilities must be finite numbers in 0..1 ({n} are NaN or infinite)")


def _nan_stat(stat: Any, values: npt.NDArray[np.float64]) -> float | None:
    """`stat` (nanmean, nanstd) of the values that are not NaN; None when all are NaN."""
    return None if np.isnan(values).all() else float(stat(values))


@dataclass
class RunResult:
    """A trained run's metrics: per fold, and mean / std over folds."""

    path: Path
    method: str
    protocol: str
    filters: bool
    folds: list[FoldPredictions]
    per_fold: list[Metrics] = field(default_factory=list)
    seed: int | None = None

    @property
    def name(self) -> str:
        """``rn-roi loso filtered``."""
        return f"{self.method} {self.protocol} {'filtered' if self.filters else 'unfiltered'}"

    def summary(self) -> dict[str, Any]:
        """Mean and std over folds of accuracy, macro F1 and per-class F1; the pooled metrics."""
        acc = np.array([m.accuracy for m in self.per_fold])
        mf1 = np.array([m.macro_f1 for m in self.per_fold])
        f1 = np.array([m.f1 for m in self.per_fold], np.float64)
        pooled = self.pooled()
        return {
            "run": str(self.path),
            "method": self.method,
            "protocol": self.protocol,
            "filters": self.filters,
            "seed": self.seed,
            "folds": [f.fold for f in self.folds],
            "accuracy_mean": float(acc.mean()),
            "accuracy_std": float(acc.std()),
            "macro_f1_mean": float(np.nanmean(mf1)),
            "macro_f1_std": float(np.nanstd(mf1)),
            "f1_mean": [_nan_stat(np.nanmean, col) for col in f1.T],
            "f1_std": [_nan_stat(np.nanstd, col) for col in f1.T],
            "per_fold": [m.to_dict() for m in self.per_fold],
            "pooled": pooled.to_dict(),
        }

    def pooled(self) -> Metrics:
        """Metrics over the test steps of all folds together."""
        t = np.concatenate([np.concatenate(f.labels) for f in self.folds])
        p = np.concatenate(
            [np.concatenate([q.argmax(-1) for q in f.probabilities]) for f in self.folds]
        )
        return metrics(t, p)


def run_labels(results: Sequence[RunResult]) -> list[str]:
    """Each run's name, with ``seed k`` added where several runs share the name (a grid's seeds)."""
    counts = Counter(r.name for r in results)
    return [
        f"{r.name} seed {r.seed}" if counts[r.name] > 1 and r.seed is not None else r.name
        for r in results
    ]


#: Most folds a ``run.json`` may list (the paper's protocols have at most 16).
MAX_FOLDS = 1000
#: Longest fold name in ``run.json`` (characters).
MAX_NAME = 255
#: Largest seed in ``run.json`` (in size): what any of the generators takes.
MAX_SEED = 1 << 64


def read_run_info(root: Path) -> dict[str, Any]:
    """Read the ``run.json`` of the run folder `root`: a JSON object, else BadFileError.

    Text that is not JSON, or holds an integer of too many digits, is a BadFileError naming
    the file (:func:`dmt22._schema.read_json`, as for every JSON file dmt22 reads), and so is
    a ``run.json`` that is a symlink leading out of `root`.
    """
    where = str(root / "run.json")
    info = read_json("run.json", root=root)
    if not isinstance(info, dict):
        raise BadFileError(f"{where}: expected a JSON object", path=where)
    return info


def _name(value: Any) -> bool:
    """Whether `value` is a non-empty string of at most MAX_NAME characters and no NUL."""
    return isinstance(value, str) and 0 < len(value) <= MAX_NAME and "\0" not in value


def _fold_names(info: dict[str, Any], where: str) -> list[str]:
    folds = info.get("folds")
    if not isinstance(folds, list) or len(folds) > MAX_FOLDS:
        folds = []
    names = [f.get("name") if isinstance(f, dict) else None for f in folds]
    if not names or not all(_name(n) for n in names):
        raise BadFileError(
            f"{where}: expected an object whose 'folds' list (1 to {MAX_FOLDS}) names each fold "
            f"(a string of 1 to {MAX_NAME} characters)",
            path=where,
        )
    if len(set(names)) != len(names):
        dup = sorted({str(n) for n in names if names.count(n) > 1})
        raise BadFileError(
            f"{where}: folds names the fold {', '.join(dup)[:200]} more than once (each fold is "
            "counted once)",
            path=where,
        )
    return [plain_name(str(n), where) for n in names]  # a fold is a folder of the run: no '/', '..'


def _fold_tests(info: dict[str, Any]) -> list[list[str] | None]:
    """Each fold's ``test`` list in ``run.json`` when it is a list of strings, else None."""
    out: list[list[str] | None] = []
    for f in info["folds"]:
        test = f.get("test")
        ok = isinstance(test, list) and all(isinstance(i, str) for i in test)
        out.append([str(i) for i in test] if ok else None)
    return out


def run_folds(root: Path) -> list[str]:
    """Return the fold names of the run folder `root` (from its ``run.json``), checked."""
    return _fold_names(read_run_info(root), str(root / "run.json"))


def load_run(path: str | os.PathLike[str]) -> RunResult:
    """Read a trained run; raises ValueError naming the folds not finished.

    Every value read from ``run.json`` is checked (BadFileError naming the file and the key):
    the folds' names (each once), ``config.method`` and ``config.protocol`` (names training
    knows: they are written into the report as they are),
    ``config.seed`` (an integer within 2^64, or absent) and ``config.filters`` (true or
    false, or absent); each fold's ``predictions.npz`` must hold its ``test`` recordings
    (:meth:`FoldPredictions.load`).
    """
    root = Path(path)
    info_path = root / "run.json"
    if not is_regular(info_path):
        raise FileNotFoundError(
            f"{root}: not a run folder (no run.json); train one with dmt22 train"
        )
    where = str(info_path)
    info = read_run_info(root)

    def bad(msg: str) -> BadFileError:
        return BadFileError(f"{where}: {msg}", path=where)

    names = _fold_names(info, where)
    cfg = info.get("config")
    if not isinstance(cfg, dict):
        raise bad("expected an object with a 'config' object")
    for key, known in (("method", tuple(METHODS)), ("protocol", PROTOCOLS + EXTRA_PROTOCOLS)):
        if cfg.get(key) not in known:  # a known name only: it is written into report.md
            raise bad(f"config.{key} must be one of {', '.join(known)}, got {cfg.get(key)!r:.40}")
    seed = cfg.get("seed")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int) or not -MAX_SEED < seed < MAX_SEED
    ):
        raise bad(f"config.seed must be an integer within 2^64, got {seed!r:.40}")
    filters = cfg.get("filters", False)
    if not isinstance(filters, bool):
        raise bad(f"config.filters must be true or false, got {filters!r:.40}")
    missing = [n for n in names if not is_regular(inside_names(root, n, "predictions.npz"))]
    if missing:
        raise Dmt22Error(
            f"{root}: fold(s) {', '.join(missing)} not finished; continue with dmt22 train --resume"
        )
    preds = [
        FoldPredictions.load(inside_names(root, n, "predictions.npz"), n, test)
        for n, test in zip(names, _fold_tests(info), strict=True)
    ]
    result = RunResult(root, cfg["method"], cfg["protocol"], filters, preds, seed=seed)
    result.per_fold = [f.metrics() for f in preds]
    return result
