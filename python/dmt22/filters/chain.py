"""The paper's event-noise filters (docs/design.md, Filters), run by the Rust core.

First Event, Background Activity, Hot Pixel, Refractory and (optional) Polarity filters share
one state per ``s x s`` cell (``s = subsample``, a power of two; cell of a pixel is
``(x >> n, y >> n)``). Every event updates the state whether it passes or not, so any split of
a stream into packets gives the same result as one call, and a long call can be cut across
threads with identical output.

>>> import dmt22
>>> kept = dmt22.filters.apply(events)                        # doctest: +SKIP
>>> chain = dmt22.filters.FilterChain(240, 180, subsample=2)  # doctest: +SKIP
>>> for packet in packets:                                    # doctest: +SKIP
...     kept = chain.push(packet)
>>> chain.stats.total.percent_removed                         # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal, TypedDict, overload

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22.errors import Dmt22Error
from dmt22.events import Events, EventsLike, sensor_side
from dmt22.filters import baselines

#: The filters in table order: "first remover" statistics credit the first of these that removes.
FILTER_NAMES: tuple[str, ...] = (
    "first_event",
    "background_activity",
    "hot_pixel",
    "refractory",
    "polarity",
)

HotPixelRule = Literal["same-pixel", "paper-literal"]

#: The chain's defaults, read from the core (``FilterConfig::DEFAULT``): the keyword names of
#: :class:`FilterChain` and :func:`apply` and their values. The one source of every default.
DEFAULTS: Mapping[str, Any] = MappingProxyType(dict(_core.FILTER_DEFAULTS))


class FilterConfig(TypedDict, total=False):
    """Keyword configuration of the chain; every key is optional, its default in :data:`DEFAULTS`.

    subsample: cell side in pixels, a power of two. dt_ba_us: Background Activity support time
    (us), removed when ``t - S >= dt_ba_us``. dt_refr_us: refractory period (us), removed when
    ``t - S <= dt_refr_us``. dt_pol_us: polarity support time (us). first_event,
    background_activity, hot_pixel, refractory, polarity: switches. hot_pixel_rule:
    "same-pixel" or "paper-literal" (remove on a shared row or column). step_us: statistics
    packet length (us); None makes each call one packet.
    """

    subsample: int
    dt_ba_us: int
    dt_refr_us: int
    dt_pol_us: int
    first_event: bool
    background_activity: bool
    hot_pixel: bool
    refractory: bool
    polarity: bool
    hot_pixel_rule: HotPixelRule
    step_us: int | None


#: The core's integer type of each whole-number option of the chain.
_KINDS = {"subsample": "u32", "dt_ba_us": "i64", "dt_refr_us": "i64", "dt_pol_us": "i64"}
_SWITCHES = ("first_event", "background_activity", "hot_pixel", "refractory", "polarity")


def _checked(config: dict[str, Any]) -> dict[str, Any]:
    """Return the chain's options, whole numbers and switches checked (Dmt22Error naming one)."""
    out = dict(config)
    for key, kind in _KINDS.items():
        if key in out:
            out[key] = _args.whole(out[key], key, kind)
    for key in _SWITCHES:
        if key in out:
            out[key] = _args.switch(out[key], key)
    if "step_us" in out:
        out["step_us"] = _args.optional(out["step_us"], "step_us", "i64")
    return out


@dataclass(frozen=True)
class FilterCounts:
    """Event counts over a stretch of the stream.

    ``events_in == events_kept + sum(first_removed.values())`` always holds.
    """

    events_in: int
    events_kept: int
    #: Per filter, events it was the first enabled filter (table order) to remove.
    first_removed: dict[str, int]
    #: Per filter, events its own test removes as if it ran alone (0 when switched off).
    alone_removed: dict[str, int]

    @property
    def events_removed(self) -> int:
        """Events removed by the chain."""
        return self.events_in - self.events_kept

    @property
    def percent_removed(self) -> float:
        """Percentage of events removed (0 for no events)."""
        return 100.0 * self.events_removed / self.events_in if self.events_in else 0.0


@dataclass(frozen=True)
class PacketStats:
    """Per-packet counts, one row per non-empty packet, in time order."""

    #: Packet start (us): ``t0 + k * step_us`` with ``t0`` the stream's first timestamp.
    start_us: npt.NDArray[np.int64]
    events_in: npt.NDArray[np.uint64]
    events_kept: npt.NDArray[np.uint64]
    #: Shape (packets, 5), columns in FILTER_NAMES order.
    first_removed: npt.NDArray[np.uint64]
    #: Shape (packets, 5), columns in FILTER_NAMES order.
    alone_removed: npt.NDArray[np.uint64]

    def __len__(self) -> int:
        return len(self.start_us)


@dataclass(frozen=True)
class FilterStats:
    """Statistics of a chain: overall and per packet, plus the configuration that made them."""

    total: FilterCounts
    packets: PacketStats
    config: dict[str, Any]

    @classmethod
    def _from_core(cls, raw: dict[str, Any], config: dict[str, Any]) -> FilterStats:
        tot = raw["total"]
        names = raw["filters"]
        total = FilterCounts(
            events_in=tot["events_in"],
            events_kept=tot["events_kept"],
            first_removed=dict(zip(names, tot["first_removed"], strict=True)),
            alone_removed=dict(zip(names, tot["alone_removed"], strict=True)),
        )
        return cls(total=total, packets=PacketStats(**raw["packets"]), config=config)

    def enabled(self) -> list[str]:
        """Names of the filters that were switched on."""
        return [f for f in FILTER_NAMES if self.config.get(f)]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values: config, totals and per-packet lists."""
        t = self.total
        p = self.packets
        return {
            "config": self.config,
            "events_in": t.events_in,
            "events_kept": t.events_kept,
            "events_removed": t.events_removed,
            "percent_removed": t.percent_removed,
            "first_removed": t.first_removed,
            "alone_removed": t.alone_removed,
            "packets": {
                "start_us": p.start_us.tolist(),
                "events_in": p.events_in.tolist(),
                "events_kept": p.events_kept.tolist(),
                "first_removed": {
                    f: p.first_removed[:, i].tolist() for i, f in enumerate(FILTER_NAMES)
                },
                "alone_removed": {
                    f: p.alone_removed[:, i].tolist() for i, f in enumerate(FILTER_NAMES)
                },
            },
        }


#: The dtypes of :meth:`FilterChain.push_into`'s output columns x, y, t, p.
_OUT_DTYPES = (np.uint16, np.uint16, np.int64, np.bool_)


def _threads(threads: int | None) -> int:
    if threads is None:
        return 0
    if not _args.is_whole(threads) or threads < 1:
        raise Dmt22Error(f"threads must be >= 1 (or None for all cores), got {threads!r:.60}")
    return _args.whole(threads, "threads", "u32")


class FilterChain:
    """A stateful filter chain for one sensor; feed it packets in time order.

    Parameters
    ----------
    width, height : int
        Sensor size in pixels (default DAVIS240C, 240 x 180).
    method : str
        ``"chain"`` (default: the paper's chain) or a baseline, ``"stcf"``, ``"baf"`` or
        ``"dwf"``, whose options are in :mod:`dmt22.filters.baselines` (statistics: totals only).
    **config
        For the chain, see :class:`FilterConfig`; the defaults (the paper's chain, s = 4) are
        :data:`DEFAULTS`. A bad value raises ValueError naming it.

    Notes
    -----
    Any split of a stream into packets gives the same kept events and statistics as one call on
    the whole stream (in per-call packet mode, ``step_us=None``, only the packet rows differ).
    """

    def __init__(
        self, width: int = 240, height: int = 180, *, method: str = "chain", **config: Any
    ) -> None:
        self._build(width, height, {"method": method, **config}, stats=True)

    def _build(self, width: int, height: int, config: dict[str, Any], *, stats: bool) -> None:
        width, height = sensor_side(width, "width"), sensor_side(height, "height")
        config = dict(config)
        method = baselines.check_method(config.pop("method", "chain"))
        if method != "chain":
            self._chain: _core.FilterChain | baselines.BaselineCore = baselines.BaselineCore(
                width, height, baselines.config(method, config)
            )
            self._config: dict[str, Any] = self._chain.config()
            return
        unknown = sorted(set(config) - set(FilterConfig.__annotations__))
        if unknown:
            raise Dmt22Error(
                f"unknown filter option(s) {', '.join(unknown)}; "
                f"known: {', '.join(FilterConfig.__annotations__)}"
            )
        self._chain = _core.FilterChain(width, height, stats=stats, **_checked(config))
        self._config = self._chain.config()

    @classmethod
    def _one_shot(cls, width: int, height: int, config: dict[str, Any]) -> FilterChain:
        """Build a chain that keeps no statistics, for apply() and keep_mask() (faster)."""
        chain = cls.__new__(cls)
        chain._build(width, height, config, stats=False)
        return chain

    @property
    def width(self) -> int:
        """Sensor width in pixels."""
        return self._chain.width

    @property
    def height(self) -> int:
        """Sensor height in pixels."""
        return self._chain.height

    @property
    def config(self) -> dict[str, Any]:
        """The full configuration (constructor keywords), defaults filled in."""
        return dict(self._config)

    @property
    def stats(self) -> FilterStats:
        """Statistics of everything processed since construction or :meth:`reset`."""
        return FilterStats._from_core(self._chain.stats(), self.config)

    def reset(self) -> None:
        """Forget the state and the statistics (start a new stream)."""
        self._chain.reset()

    def _events(self, events: EventsLike) -> Events:
        return Events.from_any(events, self.width, self.height)

    @overload
    def push(self, events: Events, *, threads: int | None = None) -> Events: ...
    @overload
    def push(self, events: npt.NDArray[Any], *, threads: int | None = None) -> npt.NDArray[Any]: ...
    @overload
    def push(self, events: Mapping[str, Any], *, threads: int | None = None) -> dict[str, Any]: ...

    def push(self, events: EventsLike, *, threads: int | None = None) -> Any:
        """Filter the next packet; returns the kept events, of the same kind as given.

        A structured array comes back as a structured array (all its fields), a mapping as a
        dict in which every per-event column is filtered and other entries are passed through.
        `threads`: None = all cores (used for calls of >= 2**19 events per thread, polarity
        filter off); the output does not depend on it. The GIL is released during the work.
        Raises ValueError for events that start before the previous packet ended.
        """
        ev = self._events(events)
        if isinstance(events, Events):
            return Events._from_core(self._chain.push(ev, threads=_threads(threads)))
        mask = self._chain.push_mask(ev, threads=_threads(threads))
        return _select(events, mask)

    def push_into(
        self,
        events: EventsLike,
        out: tuple[
            npt.NDArray[np.uint16],
            npt.NDArray[np.uint16],
            npt.NDArray[np.int64],
            npt.NDArray[np.bool_],
        ],
        *,
        threads: int | None = None,
    ) -> int:
        """Filter the next packet into caller arrays; returns the number kept, `k`.

        For streams that reuse one buffer: nothing is allocated and no fresh memory is touched.
        `out` is (x, y, t, p): four separate writable, contiguous 1-D arrays of dtypes uint16,
        uint16, int64 and bool, each at least ``len(events)`` long, made once (``np.empty``).
        Afterwards their first `k` slots hold the kept events and the slots after them scratch.
        Raises Dmt22Error naming the array when `out` is not so (another count, dtype or shape,
        not contiguous, read-only, too short, sharing memory with another or with `events`),
        or when the method is a baseline.
        """
        if not isinstance(self._chain, _core.FilterChain):
            raise Dmt22Error(
                f"push_into is for the paper's chain (method='chain'), not "
                f"method={self._config['method']!r}"
            )
        ev = self._events(events)
        columns: dict[str, npt.NDArray[Any]] = {"x": ev.x, "y": ev.y, "t": ev.t, "p": ev.p}
        ox, oy, ot, op = _args.outputs(out, "out", _OUT_DTYPES, len(ev), columns)
        return int(self._chain.push_into(ev, ox, oy, ot, op, threads=_threads(threads)))

    def push_mask(self, events: EventsLike, *, threads: int | None = None) -> npt.NDArray[np.bool_]:
        """Filter the next packet; returns one bool per event, True = kept."""
        ev = self._events(events)
        return self._chain.push_mask(ev, threads=_threads(threads))

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self._config.items())
        return f"FilterChain({self.width}, {self.height}, {opts})"


def _core_filter(
    width: int, height: int, config: dict[str, Any]
) -> _core.FilterChain | _core.Baseline:
    """Return the core object that filters as ``FilterChain(width, height, **config)`` does.

    It keeps no statistics; for the core's streams that hold their own copy (the pipeline's).
    """
    chain = FilterChain._one_shot(width, height, config)._chain
    return chain._core if isinstance(chain, baselines.BaselineCore) else chain


def _select(events: npt.NDArray[Any] | Mapping[str, Any], mask: npt.NDArray[np.bool_]) -> Any:
    if isinstance(events, np.ndarray):
        return events[mask]
    n = len(mask)
    out: dict[str, Any] = {}
    for key, value in events.items():
        arr = np.asarray(value)
        out[key] = arr[mask] if arr.ndim == 1 and len(arr) == n else value
    return out


def _one_shot_for(
    events: EventsLike, width: int | None, height: int | None, method: str, config: dict[str, Any]
) -> FilterChain:
    """Return the chain that apply() and keep_mask() run: no statistics, sensor from `events`."""
    w, h = _sensor(events, width, height)
    return FilterChain._one_shot(w, h, {"method": method, **config})


def _sensor(events: EventsLike, width: int | None, height: int | None) -> tuple[int, int]:
    if isinstance(events, Events):
        return events.width if width is None else width, events.height if height is None else height
    if isinstance(events, Mapping):
        w = width if width is not None else int(events.get("width", 240))
        h = height if height is not None else int(events.get("height", 180))
        return w, h
    return width or 240, height or 180


@overload
def apply(
    events: Events,
    *,
    width: int | None = ...,
    height: int | None = ...,
    threads: int | None = ...,
    method: str = ...,
    **config: Any,
) -> Events: ...
@overload
def apply(
    events: npt.NDArray[Any],
    *,
    width: int | None = ...,
    height: int | None = ...,
    threads: int | None = ...,
    method: str = ...,
    **config: Any,
) -> npt.NDArray[Any]: ...
@overload
def apply(
    events: Mapping[str, Any],
    *,
    width: int | None = ...,
    height: int | None = ...,
    threads: int | None = ...,
    method: str = ...,
    **config: Any,
) -> dict[str, Any]: ...


def apply(
    events: EventsLike,
    *,
    width: int | None = None,
    height: int | None = None,
    threads: int | None = None,
    method: str = "chain",
    **config: Any,
) -> Any:
    """Filter a whole stream; returns the kept events, of the same kind as given.

    Parameters
    ----------
    events : Events, structured array (fields x, y, t, p) or mapping of columns
        x, y pixels; t microseconds, non-decreasing; p True/1 = ON.
    width, height : int, optional
        Sensor size in pixels; from the events (an Events, a mapping's ``width``/``height``)
        or DAVIS240C 240 x 180.
    threads : int, optional
        Threads to use; None = all cores. The result does not depend on it.
    method : str
        ``"chain"`` (default), ``"stcf"``, ``"baf"`` or ``"dwf"`` (see
        :mod:`dmt22.filters.baselines`; baselines run on one thread).
    **config
        Filter options, see :class:`FilterConfig` (defaults: the paper's chain, s = 4), or
        the baseline's options.

    Returns
    -------
    The kept events: Events for Events; for a structured array the kept rows (all fields);
    for a mapping a dict with every per-event column filtered.
    """
    return _one_shot_for(events, width, height, method, config).push(events, threads=threads)


def keep_mask(
    events: EventsLike,
    *,
    width: int | None = None,
    height: int | None = None,
    threads: int | None = None,
    method: str = "chain",
    **config: Any,
) -> npt.NDArray[np.bool_]:
    """One bool per event, True where the filter chain keeps it (see :func:`apply`)."""
    return _one_shot_for(events, width, height, method, config).push_mask(events, threads=threads)
