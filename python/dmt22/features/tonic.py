"""tonic-style transforms: dmt22's filters, ROI features and TBR frames as composable callables.

Each transform takes a numpy structured array of events with fields ``x, y, t, p`` (tonic's
layout; t in microseconds, time-ordered) and is a frozen, picklable dataclass, so it works in
``tonic.transforms.Compose`` and in a ``torch.utils.data.DataLoader`` with worker processes.
The sensor size follows tonic: ``sensor_size = (width, height, polarities)``. Needs numpy only.

>>> import tonic                                                        # doctest: +SKIP
>>> from dmt22.features.tonic import Filter, ToTbr                         # doctest: +SKIP
>>> t = tonic.transforms.Compose([Filter(), ToTbr()])                  # doctest: +SKIP
>>> frames = t(events)            # uint8 (frames, 180, 240)            # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import features, filters
from dmt22.errors import Dmt22Error
from dmt22.events import DAVIS240C, Events

__all__ = ["Filter", "ToRoi", "ToTbr"]


def _check_sensor(sensor_size: tuple[int, ...]) -> tuple[int, int]:
    if len(sensor_size) not in (2, 3) or any(int(v) < 1 for v in sensor_size):
        raise Dmt22Error(
            f"sensor_size must be (width, height[, polarities]) > 0, got {sensor_size!r}"
        )
    return int(sensor_size[0]), int(sensor_size[1])


def _events(events: npt.NDArray[Any], sensor_size: tuple[int, ...], what: str) -> Events:
    if not isinstance(events, np.ndarray) or events.dtype.names is None:
        raise TypeError(
            f"{what} takes a numpy structured array with fields x, y, t, p (tonic's layout), "
            f"got {type(events).__name__}"
            + (f" of dtype {events.dtype}" if isinstance(events, np.ndarray) else "")
        )
    width, height = _check_sensor(sensor_size)
    return Events.from_structured(events, width, height)


@dataclass(frozen=True)
class Filter:
    """The paper's noise-filter chain; returns the kept events (all fields, same dtype).

    Parameters
    ----------
    sensor_size : (width, height[, polarities])
        Pixels; default DAVIS240C (240, 180, 2).
    threads : int, optional
        Threads for one call; None = all cores. The result does not depend on it.
    **config
        Filter options (:class:`dmt22.filters.FilterConfig`; default the paper's chain, s = 4).
        A bad option raises ValueError when the transform is made.
    """

    sensor_size: tuple[int, ...] = (*DAVIS240C, 2)
    threads: int | None = None
    config: dict[str, Any] = field(default_factory=dict)

    def __init__(
        self,
        sensor_size: tuple[int, ...] = (*DAVIS240C, 2),
        threads: int | None = None,
        **config: Any,
    ) -> None:
        width, height = _check_sensor(sensor_size)
        full = filters.FilterChain(width, height, **config).config
        object.__setattr__(self, "sensor_size", tuple(sensor_size))
        object.__setattr__(self, "threads", threads)
        object.__setattr__(self, "config", full)

    def __call__(self, events: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """Return the rows of `events` the chain keeps (a fresh chain per call)."""
        _events(events, self.sensor_size, "Filter")  # validates fields and coordinates
        width, height = _check_sensor(self.sensor_size)
        kept: npt.NDArray[Any] = filters.apply(
            events, width=width, height=height, threads=self.threads, **self.config
        )
        return kept


@dataclass(frozen=True)
class ToRoi:
    """Hand-ROI features per step: float32 (steps, 4) = centre x, centre y, side (px), % active.

    Parameters
    ----------
    sensor_size : (width, height[, polarities])
        Pixels; default DAVIS240C.
    step_us : int
        Step (us), default 30 000.
    edge, min_events : int
        ROI options (:func:`dmt22.features.roi`).
    """

    sensor_size: tuple[int, ...] = (*DAVIS240C, 2)
    step_us: int = 30_000
    edge: int = 2
    min_events: int = 50

    def __post_init__(self) -> None:
        _check_sensor(self.sensor_size)
        if self.step_us <= 0:
            raise Dmt22Error(f"step_us must be > 0, got {self.step_us}")

    def __call__(self, events: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
        """Return the ROI features of every step from the first event on."""
        ev = _events(events, self.sensor_size, "ToRoi")
        _, feats = features.roi(ev, self.step_us, edge=self.edge, min_events=self.min_events)
        return feats


@dataclass(frozen=True)
class ToTbr:
    """Temporal Binary Representation frames: uint8 (frames, height, width), bit i = bin i.

    Parameters
    ----------
    sensor_size : (width, height[, polarities])
        Pixels; default DAVIS240C.
    dt_bin_us : int
        Bin length (us); 3750 x 8 bits = one 30 ms frame.
    bits : int
        Bins per frame, 1-8.
    crop : "alexnet" or (width, height), optional
        Centred crop / zero-pad of every frame.
    """

    sensor_size: tuple[int, ...] = (*DAVIS240C, 2)
    dt_bin_us: int = 3750
    bits: int = 8
    crop: str | tuple[int, int] | None = None

    def __post_init__(self) -> None:
        _check_sensor(self.sensor_size)
        if self.dt_bin_us <= 0 or not 1 <= self.bits <= 8:
            raise Dmt22Error(
                f"dt_bin_us must be > 0 and bits 1-8, got {self.dt_bin_us} and {self.bits}"
            )

    def __call__(self, events: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
        """Return the TBR frames of every frame from the first event on."""
        ev = _events(events, self.sensor_size, "ToTbr")
        _, frames = features.tbr(ev, self.dt_bin_us, self.bits, crop=self.crop)
        return frames
