"""Scoring the filter chain against ground truth: signal kept (TPR), noise removed (TNR).

ROC curves of any method, the chain included, are :func:`dmt22.denoise.metrics.roc`.

Origins are the per-event codes of :data:`dmt22.synth.ORIGINS` (0 = signal, 1.. = noise kinds),
as the synthetic corpus writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22.events import ORIGINS, Events, EventsLike
from dmt22.filters.chain import keep_mask


@dataclass(frozen=True)
class FilterScore:
    """How a filter configuration did against the ground truth."""

    #: Fraction of signal events kept (true-positive rate).
    tpr: float
    #: Fraction of noise events removed (true-negative rate).
    tnr: float
    #: Per origin: the fraction kept (for signal) or removed (for each noise kind); NaN if absent.
    per_origin: dict[str, float]
    #: Per origin: (events, kept).
    counts: dict[str, tuple[int, int]]
    config: dict[str, Any]

    @property
    def fpr(self) -> float:
        """Fraction of noise events kept (false-positive rate, 1 - TNR)."""
        return 1.0 - self.tnr


def _origin(events: Events, origin: Any) -> npt.NDArray[np.uint8]:
    arr = np.asarray(origin)
    if arr.shape != events.t.shape:
        raise ValueError(f"origin has shape {arr.shape}, the events {events.t.shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= len(ORIGINS)):
        raise ValueError(f"origin codes must be in 0..{len(ORIGINS) - 1} ({', '.join(ORIGINS)})")
    return arr.astype(np.uint8)


def score_mask(
    mask: npt.NDArray[np.bool_], origin: npt.NDArray[np.uint8], config: dict[str, Any] | None = None
) -> FilterScore:
    """Score a keep mask against per-event origins."""
    signal = origin == 0
    n_sig, n_noise = int(signal.sum()), int((~signal).sum())
    kept_sig = int(mask[signal].sum())
    kept_noise = int(mask[~signal].sum())
    counts: dict[str, tuple[int, int]] = {}
    per: dict[str, float] = {}
    for code, name in enumerate(ORIGINS):
        sel = origin == code
        n, k = int(sel.sum()), int(mask[sel].sum())
        counts[name] = (n, k)
        per[name] = float("nan") if n == 0 else (k / n if code == 0 else 1 - k / n)
    return FilterScore(
        tpr=kept_sig / n_sig if n_sig else float("nan"),
        tnr=1 - kept_noise / n_noise if n_noise else float("nan"),
        per_origin=per,
        counts=counts,
        config=dict(config or {}),
    )


def score(events: EventsLike, origin: Any, **config: Any) -> FilterScore:
    """Filter `events` with `config` (see :func:`dmt22.filters.apply`) and score the result."""
    ev = Events.from_any(events)
    return score_mask(keep_mask(ev, **config), _origin(ev, origin), config)
