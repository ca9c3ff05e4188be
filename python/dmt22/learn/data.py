"""torch Datasets of fixed-length step windows over a corpus fold, read from the feature cache.

:class:`StepWindows` gives windows ``(x, y)``: x float32 (steps, *feature_shape), normalised
(ROI features or TBR frames), y int64 (steps,) class indices, -1 where a step has no label or
lies past the end of its recording (padding, x = 0 there). Windows are copied out of the
cache's ``features.npy`` by a memory map opened per window and closed after it, so the corpus's
features never sit in memory, and a dataset pickles to ``DataLoader(num_workers > 0)`` workers
as folder names and small arrays.

:class:`CorpusWindows` is the Dataset of one split of a protocol fold, made exactly as
:class:`dmt22.learn.train.Trainer` makes its data (the same folds, features, cache, mirrored copies
and normalisation); the trainer itself reads its windows through :class:`StepWindows`.

>>> from torch.utils.data import DataLoader                                   # doctest: +SKIP
>>> ds = CorpusWindows("corpus", "train", method="lrcn-tbr", fold="subject1")  # doctest: +SKIP
>>> for x, y in DataLoader(ds, batch_size=8, num_workers=2, shuffle=True):     # doctest: +SKIP
...     ...
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch.utils.data import Dataset

from dmt22 import _core
from dmt22.errors import Dmt22Error
from dmt22.features.frames import scale_shift
from dmt22.features.pipeline import Pipeline
from dmt22.learn.config import TrainConfig
from dmt22.learn.corpus import CachedSteps, Fold, ProgressCallback, Steps, default_cache
from dmt22.learn.experiment import Experiment

__all__ = [
    "SPLITS",
    "Augment",
    "CorpusWindows",
    "PackedWindows",
    "Source",
    "StepWindows",
    "fold_sources",
    "normalisation",
    "tile",
    "unpack_batch",
]

#: The splits of a fold.
SPLITS = ("train", "val", "test")

#: A recording of a dataset and whether it is read mirrored left-right.
Source = tuple[CachedSteps | Steps, bool]

_CHUNK = 1024  # frames per read when learning the TBR normalisation


def _features(src: Source, start: int, length: int, pipe: Pipeline) -> npt.NDArray[Any]:
    steps, mirrored = src
    f = steps.window(start, length)
    if mirrored:
        f = pipe.mirror(f) if pipe.kind == "roi" else f[..., ::-1]
    return f


class StepWindows(Dataset[tuple[torch.Tensor, torch.Tensor]]):
    """Windows ``(source, start)`` of `length` steps over `sources`; see the module docs.

    Parameters
    ----------
    sources : sequence of (CachedSteps or Steps, mirrored)
        The recordings: cache entries (:meth:`dmt22.learn.corpus.FeatureStore.entry`, read by
        memory map) or steps in memory.
    windows : sequence of (int, int)
        (index into `sources`, first step) of each item, in order.
    length : int
        Steps per window (30 ms each by default).
    pipeline : Pipeline
        Its normalisation is applied (none when not learned) and its kind and sensor decide
        how features are mirrored.
    augment : Augment, optional
        Position and scale augmentation of ROI features, drawn per window (training only).
    """

    def __init__(
        self,
        sources: Sequence[Source],
        windows: Sequence[tuple[int, int]],
        length: int,
        pipeline: Pipeline,
        augment: Augment | None = None,
    ) -> None:
        if length < 1:
            raise Dmt22Error(f"window length must be >= 1 step, got {length}")
        for i, start in windows:
            if not 0 <= i < len(sources) or start < 0:
                raise Dmt22Error(f"window ({i}, {start}) is outside the {len(sources)} sources")
        self.sources = list(sources)
        self.windows = [(int(i), int(s)) for i, s in windows]
        self.length = length
        self.pipeline = pipeline
        self.augment = augment if augment is not None and augment.active else None
        self._mean = np.asarray(pipeline.mean, np.float32)
        self._std = np.asarray(pipeline.std, np.float32)

    def __len__(self) -> int:
        return len(self.windows)

    def raw(self, index: int) -> tuple[npt.NDArray[Any], npt.NDArray[np.int64], int]:
        """Item `index` as stored, not normalised: (x, y, steps in the recording).

        x has the cache's dtype (uint8 TBR frames, float32 ROI features), zero past the
        recording's end; y is as in ``self[index]``.
        """
        i, start = self.windows[index]
        pipe, length = self.pipeline, self.length
        steps = self.sources[i][0]
        f = _features(self.sources[i], start, length, pipe)
        x = np.zeros((length, *pipe.feature_shape), f.dtype)
        y = np.full(length, -1, np.int64)
        n = len(f)
        x[:n] = f
        y[:n] = steps.labels[start : start + length]
        return x, y, n

    def paced(
        self, index: int, pace: float
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64], int]:
        """Item `index` replayed `pace` times faster (float32, not normalised): (x, y, n).

        Step k of the window is the recording at step ``start + k * pace``, features linearly
        interpolated between the steps either side, the label of the nearest step; the
        motion frame's per-step change (vx, vy) grows by `pace`. Past the recording's end as
        :meth:`raw` pads.
        """
        i, start = self.windows[index]
        pipe, length = self.pipeline, self.length
        steps = self.sources[i][0]
        span = int(np.ceil((length - 1) * pace)) + 2
        f = _features(self.sources[i], start, span, pipe).astype(np.float32)
        at = np.arange(length) * pace
        n = int(np.searchsorted(at, len(f) - 1, side="right")) if len(f) else 0
        x = np.zeros((length, *pipe.feature_shape), np.float32)
        y = np.full(length, -1, np.int64)
        if n:
            lo = np.minimum(at[:n].astype(np.int64), len(f) - 1)
            hi = np.minimum(lo + 1, len(f) - 1)
            w = (at[:n] - lo)[:, None].astype(np.float32)
            x[:n] = f[lo] * (1 - w) + f[hi] * w
            if pipe.roi_frame == "motion":
                x[:n, 0:2] *= pace
            near = np.minimum(np.rint(at[:n]).astype(np.int64), len(f) - 1)
            y[:n] = steps.labels[start : start + len(f)][near]
        return x, y, n

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        pipe = self.pipeline
        aug = self.augment if pipe.kind == "roi" else None
        pace = aug.pace_of(index) if aug is not None else 1.0
        if pace != 1.0:
            x, y, n = self.paced(index, pace)
        else:
            raw, y, n = self.raw(index)
            x = raw.astype(np.float32, copy=False)  # a fresh array either way: changed in place
        if aug is not None:
            aug.apply(x[:n], pipe, index)
        if pipe.mean:
            if pipe.kind == "roi":
                x[:n] -= self._mean
                x[:n] /= self._std
            else:
                x[:n] -= self._mean[0]
                x[:n] /= self._std[0]
        return torch.from_numpy(x), torch.from_numpy(y)


class PackedWindows(Dataset[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]):
    """The windows of a :class:`StepWindows` as stored: ``(x, y, n)``, normalised per batch.

    x is the cache's bytes (uint8 TBR frames: a pixel's bins as the bits of one byte, bin 0
    the least significant; docs/design.md, Features), y as in :class:`StepWindows` and n the
    steps of x inside the recording. A DataLoader batch of them becomes the network's input
    with :func:`unpack_batch`, so the loader moves a quarter of float32's bytes and only the
    batch the model sees is ever float32. Equal to :class:`StepWindows`'s items, bit for bit.
    """

    def __init__(self, windows: StepWindows) -> None:
        self.windows = windows

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x, y, n = self.windows.raw(index)
        return torch.from_numpy(x), torch.from_numpy(y), torch.tensor(n)


def unpack_batch(x: torch.Tensor, n: torch.Tensor, pipeline: Pipeline) -> torch.Tensor:
    """Return a batch of :class:`PackedWindows` as the network takes it: float32, normalised.

    Converted in the core (:meth:`Pipeline.normalise`); steps past a recording's end are 0,
    as :class:`StepWindows` pads them.
    """
    out = torch.from_numpy(pipeline.normalise(x.numpy()))
    for b, steps in enumerate(n.tolist()):
        out[b, steps:] = 0
    return out


@dataclass(frozen=True)
class Augment:
    """Augmentation of ROI features, one draw per window (docs/design.md, Features).

    A window's features are scaled by a factor drawn log-uniformly in [1 / `scale`, `scale`]
    and shifted by up to `shift_px` pixels in x and y (uniform), as
    :func:`dmt22.features.frames.scale_shift` does: as if the camera stood nearer or further
    and elsewhere. Sensor frame: the centres are also turned by up to `rotation` radians about
    the sensor's centre (a camera turned on its axis). The window is replayed faster or slower
    by a factor drawn log-uniformly in [1 / `pace`, `pace`] (a quicker or slower worker;
    :meth:`StepWindows.paced`), and its % active scaled by one in [1 / `activity`, `activity`]
    (a sensor that fires more or less), clipped to 100. The draw of window `index` derives
    from (`seed`, `index`) only; with `rotation`, `pace` and `activity` off a window is drawn
    exactly as before they existed.
    """

    shift_px: float = 0.0
    scale: float = 1.0
    seed: int = 0
    rotation: float = 0.0
    pace: float = 1.0
    activity: float = 1.0

    @property
    def active(self) -> bool:
        """Whether it changes anything."""
        return (
            self.shift_px > 0
            or self.scale > 1
            or self.rotation > 0
            or self.pace > 1
            or self.activity > 1
        )

    def pace_of(self, index: int) -> float:
        """Return the factor window `index` is replayed faster by (1: as recorded)."""
        if self.pace <= 1:
            return 1.0
        log_p = np.log(self.pace)
        return float(np.exp(np.random.default_rng([self.seed, index, 6]).uniform(-log_p, log_p)))

    def apply(self, x: npt.NDArray[np.float32], pipe: Pipeline, index: int) -> None:
        """Augment the un-normalised ROI steps `x` of window `index` in place (not its pace)."""
        rng = np.random.default_rng([self.seed, index, 5])
        log_s = np.log(self.scale)
        s = float(np.exp(rng.uniform(-log_s, log_s)))
        dx, dy = (float(v) for v in rng.uniform(-self.shift_px, self.shift_px, 2))
        scale_shift(x, pipe.roi_frame, pipe.width, pipe.height, s, (dx, dy))
        if self.rotation > 0 and pipe.roi_frame == "sensor":
            a = float(rng.uniform(-self.rotation, self.rotation))
            cx, cy = (pipe.width - 1) / 2, (pipe.height - 1) / 2
            ox, oy = x[:, 0] - cx, x[:, 1] - cy
            x[:, 0], x[:, 1] = (
                cx + np.cos(a) * ox - np.sin(a) * oy,
                cy + np.sin(a) * ox + np.cos(a) * oy,
            )
        if self.activity > 1:
            log_a = np.log(self.activity)
            g = float(np.exp(rng.uniform(-log_a, log_a)))
            active = pipe.feature_shape[0] - 1  # % active is the last value of both frames
            np.minimum(x[:, active] * g, 100.0, out=x[:, active])


def tile(
    sources: Sequence[Source], length: int, stride: int | None = None
) -> list[tuple[int, int]]:
    """Return windows covering every recording from its first step, `stride` apart.

    `stride` defaults to `length`. A recording shorter than `length` gives one (padded)
    window; the last window of a longer one may run past its end (padded).
    """
    step = stride or length
    if step < 1:
        raise Dmt22Error(f"stride must be >= 1, got {stride}")
    out = []
    for i, (steps, _) in enumerate(sources):
        n = len(steps)
        last = max(n - length, 0)
        starts = list(range(0, last + 1, step))
        if starts[-1] + length < n:
            starts.append(starts[-1] + step)
        out += [(i, s) for s in starts]
    return out


def normalisation(sources: Sequence[Source], pipeline: Pipeline) -> tuple[Any, Any]:
    """Learn (mean, std) of the features of `sources`, reading them from the cache.

    ROI: per feature over all steps (mirrored sources mirrored). TBR: one grey level over all
    frames, exactly, from their histogram (counted in the core), read a thousand frames at a
    time; mirrored sources have the same histogram and are skipped. Equal to the mean and std
    of the same features held in memory.
    """
    if pipeline.kind == "roi":
        parts = [_features(src, 0, len(src[0]), pipeline) for src in sources]
        return feature_stats(np.concatenate(parts))
    hist = np.zeros(256, np.int64)
    for steps, mirrored in sources:
        if mirrored:
            continue
        for start in range(0, len(steps), _CHUNK):
            frames = steps.features[start : start + _CHUNK]  # a view of the memory map
            hist += _core.grey_histogram(np.ascontiguousarray(frames, np.uint8).reshape(-1))
    return grey_stats(hist)


def feature_stats(x: npt.NDArray[Any]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(mean, std) per feature (column) of `x`, the std at least 1e-3."""
    x = x.astype(np.float64)
    return x.mean(axis=0), np.maximum(x.std(axis=0), 1e-3)


def grey_stats(
    hist: npt.NDArray[np.int64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(mean, std) of one grey level, from its histogram over 0..255; the std at least 1e-3."""
    levels = np.arange(256, dtype=np.float64)
    total = hist.sum()
    mean = float((hist * levels).sum() / total)
    var = float((hist * (levels - mean) ** 2).sum() / total)
    return np.array([mean]), np.array([max(var**0.5, 1e-3)])


def fold_sources(
    fold: Fold, split: str, steps: Mapping[str, CachedSteps | Steps], mirror: bool
) -> list[Source]:
    """Return the sources of a split of `fold`: its recordings, then their mirrors if `mirror`."""
    if split not in SPLITS:
        raise Dmt22Error(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    ids = {"train": fold.train, "val": fold.val, "test": fold.test}[split]
    plain = [(steps[i], False) for i in ids]
    return plain + [(steps[i], True) for i in ids] if mirror else plain


class CorpusWindows(StepWindows):
    """Windows of one split of a protocol fold, as :class:`~dmt22.learn.train.Trainer` makes them.

    Parameters
    ----------
    corpus : path
        The corpus folder (:func:`dmt22.learn.corpus.discover`).
    split : "train", "val" or "test"
    fold : int or str
        The fold, by index or name (``subject1``, ``split0``, ``seed0``) under the protocol.
    config : TrainConfig, optional
        Method, protocol, filters, seed, repeats, window_steps and mirror, as training uses
        them; keyword `options` override its fields (``method="lrcn-tbr"``...).
    stride : int, optional
        Steps between window starts (default: the window length, no overlap).
    mirror : bool, optional
        Add left-right mirrored copies of the split's recordings; default: the config's
        ``mirror`` for the train split, False for val and test.
    cache : path, optional
        The feature cache (default :func:`dmt22.learn.corpus.default_cache`), shared with training.
    progress : callable, optional
        ``progress(done, total, recording_id)`` while features are made.

    Notes
    -----
    The normalisation is learned on the fold's training split (with its mirrors when the
    config says so), the same for every split; :attr:`pipeline` holds it. Each item is the
    (x, y) of :class:`StepWindows`; windows tile each recording from its first step.
    """

    def __init__(
        self,
        corpus: str | os.PathLike[str],
        split: str = "train",
        *,
        fold: int | str = 0,
        config: TrainConfig | None = None,
        stride: int | None = None,
        mirror: bool | None = None,
        cache: str | os.PathLike[str] | None = None,
        progress: ProgressCallback | None = None,
        **options: Any,
    ) -> None:
        if split not in SPLITS:
            raise Dmt22Error(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        cfg = replace(config or TrainConfig(), **options)
        exp = Experiment.open(corpus, cfg, cache if cache is not None else default_cache())
        chosen, pipe = exp.fold(fold), exp.pipeline
        wanted = sorted({*chosen.train, *(getattr(chosen, split))})
        steps = exp.store.entries([exp.recordings[i] for i in wanted], progress)
        mean, std = normalisation(fold_sources(chosen, "train", steps, cfg.mirror), pipe)
        pipe = pipe.with_normalisation(mean, std)
        use_mirror = (cfg.mirror and split == "train") if mirror is None else mirror
        sources = fold_sources(chosen, split, steps, use_mirror)
        super().__init__(sources, tile(sources, cfg.window_steps, stride), cfg.window_steps, pipe)
        self.fold, self.split, self.config = chosen, split, cfg
