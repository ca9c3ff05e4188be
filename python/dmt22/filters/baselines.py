"""The baseline denoisers beside the paper's chain, run by the Rust core.

Design notes: docs/design.md, Denoising benchmark.

- ``"stcf"`` (k, dt_us): an event is kept when at least ``k`` of the 8 pixels around it
  (3 x 3, itself excluded) had their last event at or after ``t - dt_us``. Every event updates
  its pixel's time, kept or not. Defaults k = 2, dt_us = 10000.
- ``"baf"`` (dt_us): jAER's BackgroundActivityFilter, STCF with k = 1. Default dt_us = 30000.
- ``"dwf"`` (window_len, dis_thr_px, k, double_window): Guo & Delbruck's double-window filter
  after jAER's DoubleWindowFilter. Two FIFOs of ``window_len // 2`` event addresses each, one
  of kept and one of removed events; an event is kept when at least ``k`` stored addresses lie
  at L1 distance ``< dis_thr_px``. No timestamps. The first ``window_len`` events are removed
  while the windows fill. Defaults window_len = 36, dis_thr_px = 9 (E-MLB's benchmark
  settings), k = 1 (jAER's). ``double_window=False`` is the fixed-window filter (FWF).

All are streaming: any split into packets gives the same decisions as one call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22.errors import Dmt22Error
from dmt22.events import Events

_B = npt.NDArray[np.bool_]

#: Every ``method=`` of :func:`dmt22.filters.keep_mask`; "chain" is the paper's chain.
METHODS: tuple[str, ...] = ("chain", "stcf", "baf", "dwf")

#: Defaults of each baseline's parameters, read from the core (``StcfConfig::DEFAULT``,
#: ``StcfConfig::BAF``, ``DwfConfig::default()``).
DEFAULTS: dict[str, dict[str, Any]] = {m: dict(d) for m, d in _core.BASELINE_DEFAULTS.items()}


def check_method(method: str) -> str:
    """Return `method` if known, else raise ValueError listing the methods."""
    if method not in METHODS:
        raise Dmt22Error(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    return method


def config(method: str, params: dict[str, Any]) -> dict[str, Any]:
    """Return the full parameters of a baseline (defaults filled in), ``method`` first.

    Raises ValueError for an unknown method or parameter.
    """
    defaults = DEFAULTS[check_method(method)] if method != "chain" else {}
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise Dmt22Error(
            f"unknown option(s) {', '.join(unknown)} for method {method!r}; "
            f"known: {', '.join(defaults)}"
        )
    return {"method": method, **defaults, **params}


#: The core's integer type of each whole-number option of the baselines.
_KINDS = {"k": "u32", "dt_us": "i64", "window_len": "usize", "dis_thr_px": "u32"}


def _int(cfg: dict[str, Any], name: str) -> int:
    return _args.whole(cfg[name], name, _KINDS[name])


class BaselineCore:
    """A baseline with the interface of ``_core.FilterChain`` that :class:`FilterChain` uses.

    Statistics are totals only (events in, kept, removed by the method); there are no
    per-packet rows.
    """

    def __init__(self, width: int, height: int, cfg: dict[str, Any]) -> None:
        method = cfg["method"]
        for name in ("k", "dt_us", "window_len", "dis_thr_px"):
            if name in cfg:
                _int(cfg, name)
        dwf = method == "dwf"
        k = 1 if method == "baf" else _int(cfg, "k")
        for name, lo in (("k", 0), ("dt_us", -1), ("window_len", 0), ("dis_thr_px", -1)):
            if name in cfg and cfg[name] <= lo:
                raise Dmt22Error(f"invalid {name}: must be > {lo}, got {cfg[name]}")
        self._core = _core.Baseline(
            width,
            height,
            method="dwf" if dwf else "stcf",
            k=k,
            dt_us=0 if dwf else _int(cfg, "dt_us"),
            window_len=_int(cfg, "window_len") if dwf else 1,
            dis_thr_px=_int(cfg, "dis_thr_px") if dwf else 0,
            double_window=_args.switch(cfg["double_window"], "double_window") if dwf else True,
        )
        self._cfg = dict(cfg)
        self.width, self.height = width, height
        self._in = self._kept = 0

    def config(self) -> dict[str, Any]:
        """Return the constructor keywords, defaults filled in."""
        return dict(self._cfg)

    def push(self, events: Events, *, threads: int = 0) -> dict[str, Any]:
        """Kept events (the core's layout); `threads` is accepted for the chain's interface."""
        out = self._core.push(events)
        self._in += len(events)
        self._kept += len(out["t"])
        return out

    def push_mask(self, events: Events, *, threads: int = 0) -> _B:
        """One bool per event, True = kept (one thread)."""
        mask = self._core.push_mask(events)
        self._in += len(mask)
        self._kept += int(np.count_nonzero(mask))
        return mask

    def reset(self) -> None:
        """Forget the state and the counts."""
        self._core.reset()
        self._in = self._kept = 0

    def stats(self) -> dict[str, Any]:
        """Totals in the layout of ``_core.FilterChain.stats`` (one filter: the method)."""
        removed = self._in - self._kept
        none = np.zeros((0, 5), dtype=np.uint64)  # the chain's five filter columns
        return {
            "filters": [self._cfg["method"]],
            "total": {
                "events_in": self._in,
                "events_kept": self._kept,
                "first_removed": [removed],
                "alone_removed": [removed],
            },
            "packets": {
                "start_us": np.zeros(0, dtype=np.int64),
                "events_in": np.zeros(0, dtype=np.uint64),
                "events_kept": np.zeros(0, dtype=np.uint64),
                "first_removed": none,
                "alone_removed": none.copy(),
            },
        }
