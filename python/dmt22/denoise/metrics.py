"""Denoising scores as the literature reports them (docs/design.md, Denoising benchmark).

With ground truth (synthetic origins, or noise injected into a real recording):

- TPR (signal kept / signal), TNR (noise removed / noise), precision (signal among kept),
- BR, the harmonic mean of TPR and precision (jAER's NoiseTesterFilter),
- SNR in dB, ``10 log10(TP / FP)`` over the kept events (DVSCLEAN),
- ROC and AUC over each method's main parameter (DND21, Guo & Delbruck 2022).

Without labels: E-MLB's ESR and MESR (Ding et al., IEEE TMM 2023), computed in the Rust core.
With ``n_i`` the per-pixel event count (polarity ignored), ``N`` the events,
``M = floor(2N/3)``, ``K = width * height``: ``NTSS = sum n_i (n_i - 1) / (N (N - 1))``,
``L_N = K - sum (1 - M/N)^n_i``, ``ESR = sqrt(NTSS * L_N)``; MESR is the mean ESR over
consecutive packets of 30 000 events, the last incomplete packet dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from dmt22 import _core
from dmt22.errors import Dmt22Error
from dmt22.events import Events, EventsLike
from dmt22.filters.chain import keep_mask

#: The parameter each method's ROC curve sweeps.
MAIN_PARAMETER: dict[str, str] = {
    "chain": "dt_ba_us",
    "stcf": "dt_us",
    "baf": "dt_us",
    "dwf": "dis_thr_px",
}

#: Default sweep of each main parameter (us for times, pixels for dis_thr_px).
SWEEPS: dict[str, list[int]] = {
    "chain": [30, 100, 300, 1000, 1500, 3000, 10_000, 30_000, 100_000],
    "stcf": [30, 100, 300, 1000, 3000, 10_000, 30_000, 100_000],
    "baf": [30, 100, 300, 1000, 3000, 10_000, 30_000, 100_000],
    "dwf": [1, 2, 3, 5, 7, 9, 12, 16, 24, 40],
}


@dataclass(frozen=True)
class Scores:
    """Counts and rates of one keep mask against ground truth (signal = positive)."""

    #: The rates (properties), in the order of :meth:`to_dict`, after the counts.
    RATES: ClassVar[tuple[str, ...]] = ("tpr", "tnr", "precision", "br", "snr_db")

    #: Signal kept, noise kept, noise removed, signal removed (events).
    tp: int
    fp: int
    tn: int
    fn: int

    @property
    def tpr(self) -> float:
        """Signal kept / signal (NaN without signal)."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else math.nan

    @property
    def tnr(self) -> float:
        """Noise removed / noise (NaN without noise)."""
        return self.tn / (self.tn + self.fp) if self.tn + self.fp else math.nan

    @property
    def fpr(self) -> float:
        """Noise kept / noise, 1 - TNR."""
        return 1.0 - self.tnr

    @property
    def precision(self) -> float:
        """Signal among the kept events (NaN when nothing is kept)."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else math.nan

    @property
    def br(self) -> float:
        """Harmonic mean of TPR and precision (0 when both are 0)."""
        r, p = self.tpr, self.precision
        if math.isnan(r) or math.isnan(p):
            return math.nan
        return 2 * r * p / (r + p) if r + p else 0.0

    @property
    def snr_db(self) -> float:
        """``10 log10(TP / FP)`` in dB; +inf when no noise is kept, NaN when nothing is."""
        if self.fp == 0:
            return math.inf if self.tp else math.nan
        return -math.inf if self.tp == 0 else 10.0 * math.log10(self.tp / self.fp)

    def to_dict(self) -> dict[str, float]:
        """Return the counts and rates, JSON-ready (inf and NaN as floats)."""
        return {k: getattr(self, k) for k in ("tp", "fp", "tn", "fn", *self.RATES)}


def _signal(labels: Any, n: int) -> npt.NDArray[np.bool_]:
    arr = np.asarray(labels)
    if arr.shape != (n,):
        raise Dmt22Error(f"labels have shape {arr.shape}, the events ({n},)")
    if arr.dtype == np.bool_:
        return arr.astype(np.bool_, copy=False)
    if arr.size and arr.min() < 0:
        raise Dmt22Error("origin codes must be >= 0 (0 = signal, > 0 = a noise kind)")
    return np.asarray(arr == 0, dtype=np.bool_)


def scores(mask: Any, labels: Any) -> Scores:
    """Score a keep mask.

    Parameters
    ----------
    mask : array of bool, one per event
        True = kept.
    labels : array, one per event
        bool (True = signal) or origin codes (0 = signal, > 0 = a noise kind, as
        :data:`dmt22.events.ORIGINS` and :func:`dmt22.synth.inject.inject_noise` write them).
    """
    keep = np.asarray(mask, dtype=np.bool_)
    if keep.ndim != 1:
        raise Dmt22Error(f"mask must be 1-d, got shape {keep.shape}")
    sig = _signal(labels, len(keep))
    tp = int(np.count_nonzero(keep & sig))
    fp = int(np.count_nonzero(keep & ~sig))
    n_sig = int(np.count_nonzero(sig))
    return Scores(tp=tp, fp=fp, tn=len(keep) - n_sig - fp, fn=n_sig - tp)


def auc(
    fpr: Sequence[float] | npt.NDArray[np.float64], tpr: Sequence[float] | npt.NDArray[np.float64]
) -> float:
    """Area under the ROC curve through (0, 0), the points sorted by FPR, and (1, 1)."""
    f, r = np.asarray(fpr, dtype=np.float64), np.asarray(tpr, dtype=np.float64)
    order = np.lexsort((r, f))
    xs = np.concatenate([[0.0], f[order], [1.0]])
    ys = np.concatenate([[0.0], r[order], [1.0]])
    return float(np.sum((xs[1:] - xs[:-1]) * (ys[1:] + ys[:-1]) / 2))


@dataclass(frozen=True)
class Roc:
    """Scores of one method over a sweep of its main parameter."""

    method: str
    parameter: str
    values: list[int]
    scores: list[Scores]
    #: Other options of the method held fixed during the sweep.
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def tpr(self) -> npt.NDArray[np.float64]:
        """TPR at each value."""
        return np.array([s.tpr for s in self.scores])

    @property
    def fpr(self) -> npt.NDArray[np.float64]:
        """FPR (1 - TNR) at each value."""
        return np.array([s.fpr for s in self.scores])

    @property
    def auc(self) -> float:
        """Area under the curve (see :func:`auc`)."""
        return auc(self.fpr, self.tpr)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "method": self.method,
            "parameter": self.parameter,
            "values": list(self.values),
            "config": self.config,
            "tpr": self.tpr.tolist(),
            "fpr": self.fpr.tolist(),
            "auc": self.auc,
        }


def roc(
    events: EventsLike,
    labels: Any,
    method: str = "chain",
    values: Sequence[int] | None = None,
    **config: Any,
) -> Roc:
    """Score `method` at each value of its main parameter (:data:`MAIN_PARAMETER`).

    Parameters
    ----------
    events : Events or anything :meth:`dmt22.Events.from_any` takes
    labels : array, one per event
        bool (True = signal) or origin codes (0 = signal).
    method : str
        "chain", "stcf", "baf" or "dwf".
    values : sequence of int, optional
        Values of the main parameter (us, or pixels for DWF); default :data:`SWEEPS`.
    **config
        The method's other options, held fixed (e.g. ``subsample=2`` for the chain).
    """
    if method not in MAIN_PARAMETER:
        raise Dmt22Error(f"unknown method {method!r}; known: {', '.join(MAIN_PARAMETER)}")
    ev = Events.from_any(events)
    sig = _signal(labels, len(ev))
    name = MAIN_PARAMETER[method]
    vals = [int(v) for v in (SWEEPS[method] if values is None else values)]
    out = [scores(keep_mask(ev, method=method, **{**config, name: v}), sig) for v in vals]
    return Roc(method=method, parameter=name, values=vals, scores=out, config=dict(config))


def _events(events: EventsLike, width: int | None, height: int | None) -> Events:
    ev = Events.from_any(events)
    if (width is not None and width != ev.width) or (height is not None and height != ev.height):
        w, h = width or ev.width, height or ev.height
        ev = Events(ev.x, ev.y, ev.t, ev.p, w, h)
    return ev


def esr(events: EventsLike, *, width: int | None = None, height: int | None = None) -> float:
    """E-MLB's Event Structural Ratio of all the events (dimensionless; NaN below 2 events).

    The sensor size (pixels) is the events' own unless given; ``K = width * height``.
    """
    ev = _events(events, width, height)
    return float(_core.esr(ev))


def esr_packets(
    events: EventsLike,
    packet_events: int = 30_000,
    *,
    width: int | None = None,
    height: int | None = None,
) -> npt.NDArray[np.float64]:
    """ESR of each consecutive packet of `packet_events` events; the incomplete tail dropped."""
    if packet_events < 2:
        raise Dmt22Error(f"packet_events must be >= 2, got {packet_events}")
    ev = _events(events, width, height)
    return _core.esr_packets(ev, packet_events=packet_events)


def mesr(
    events: EventsLike,
    packet_events: int = 30_000,
    *,
    width: int | None = None,
    height: int | None = None,
) -> float:
    """Mean ESR over packets of `packet_events` events (E-MLB's MESR); NaN with no full packet."""
    per = esr_packets(events, packet_events, width=width, height=height)
    return float(per.mean()) if len(per) else math.nan
