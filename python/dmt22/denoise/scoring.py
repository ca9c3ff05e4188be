"""Scoring the filter chain against ground truth: signal kept (TPR), noise removed (TNR).

ROC curves of any method, the chain included, are :func:`dmt22.denoise.metrics.roc`.

Origins are the per-event codes of :data:`dmt22.events.ORIGINS` (0 = signal, 1.. = noise kinds),
as the synthetic corpus writes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22.denoise.metrics import Scores, scores
from dmt22.errors import Dmt22Error
from dmt22.events import ORIGINS, Events, EventsLike
from dmt22.filters.chain import keep_mask


@dataclass(frozen=True)
class FilterScore(Scores):
    """The :class:`dmt22.denoise.metrics.Scores` of a filter configuration, by origin too.

    TPR (signal kept), TNR (noise removed) and the other rates are those of
    :class:`~dmt22.denoise.metrics.Scores`, over all noise kinds together.
    """

    #: Per origin: the fraction kept (for signal) or removed (for each noise kind); NaN if absent.
    per_origin: dict[str, float] = field(default_factory=dict)
    #: Per origin: (events, kept).
    counts: dict[str, tuple[int, int]] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)


def _origin(shape: tuple[int, ...], origin: Any) -> npt.NDArray[np.uint8]:
    """`origin` as codes, checked: one per event, each a code of ORIGINS."""
    arr = np.asarray(origin)
    if arr.shape != shape:
        raise Dmt22Error(f"origin has shape {arr.shape}, the events {shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= len(ORIGINS)):
        raise Dmt22Error(f"origin codes must be in 0..{len(ORIGINS) - 1} ({', '.join(ORIGINS)})")
    return arr.astype(np.uint8)


def score_mask(
    mask: npt.NDArray[np.bool_], origin: npt.NDArray[np.uint8], config: dict[str, Any] | None = None
) -> FilterScore:
    """Score a keep mask against per-event origins (codes of ORIGINS, else ValueError)."""
    mask = np.asarray(mask, dtype=np.bool_)
    origin = _origin(mask.shape, origin)
    total = scores(mask, origin)
    counts: dict[str, tuple[int, int]] = {}
    per: dict[str, float] = {}
    for code, name in enumerate(ORIGINS):
        sel = origin == code
        n, k = int(sel.sum()), int(mask[sel].sum())
        counts[name] = (n, k)
        per[name] = float("nan") if n == 0 else (k / n if code == 0 else 1 - k / n)
    return FilterScore(
        tp=total.tp,
        fp=total.fp,
        tn=total.tn,
        fn=total.fn,
        per_origin=per,
        counts=counts,
        config=dict(config or {}),
    )


def score(events: EventsLike, origin: Any, **config: Any) -> FilterScore:
    """Filter `events` with `config` (see :func:`dmt22.filters.apply`) and score the result."""
    ev = Events.from_any(events)
    return score_mask(keep_mask(ev, **config), _origin(ev.t.shape, origin), config)
