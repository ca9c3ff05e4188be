"""The event stream type: four numpy columns and a sensor size, validated once in Rust.

Columns are kept as given when they already have the right dtype and are contiguous (no copy);
other integer dtypes are converted once. The caller's arrays are never written to. Python
converts dtypes only; the core checks the values (:func:`dmt22._core.validate_events`), and
events the core returns (one dict layout, see :meth:`Events._from_core`) are not checked again.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from dmt22 import _core
from dmt22.errors import BadEventsError, Dmt22Error, LimitError

#: The per-event columns of :class:`Events`, in the order of :meth:`Events.columns`.
COLUMNS = ("x", "y", "t", "p")

#: Sensor size of the DAVIS240C (width, height) in pixels, the default everywhere.
DAVIS240C = (240, 180)

#: Names of the per-event origin codes of labelled events (index = code; 0 = signal, the
#: others noise kinds), from the core.
ORIGINS: tuple[str, ...] = tuple(_core.ORIGINS)


def sensor_side(value: Any, name: str) -> int:
    """Return a sensor side (pixels) as an int: a whole number in 1..``MAX_SENSOR_SIDE``.

    Raises LimitError past ``MAX_SENSOR_SIDE`` (8192) and Dmt22Error for anything else that
    is not a whole number >= 1 (a float with a fraction, an infinity, an array of several).
    """
    v = np.asarray(value)
    ok = v.ndim == 0 and (v.dtype.kind in "iu" or (v.dtype.kind == "f" and np.isfinite(v)))
    if not ok or (v.dtype.kind == "f" and not float(v).is_integer()):
        raise Dmt22Error(f"sensor {name} must be a whole number of pixels, got {value!r:.60}")
    side = int(v)
    if side < 1:
        raise Dmt22Error(f"sensor {name} must be >= 1 pixel, got {side}")
    if side > _core.MAX_SENSOR_SIDE:
        raise LimitError(
            f"sensor {name} {side} is over the limit of {_core.MAX_SENSOR_SIDE} pixels; "
            f"dmt22 handles sensors of at most {_core.MAX_SENSOR_SIDE} x "
            f"{_core.MAX_SENSOR_SIDE} pixels",
            what=f"sensor {name}",
            size=side,
            limit=int(_core.MAX_SENSOR_SIDE),
        )
    return side


EventsLike: TypeAlias = "Events | npt.NDArray[Any] | Mapping[str, Any]"


def _integers(values: Any, name: str, dtype: type[np.integer[Any]], what: str, bad: str) -> Any:
    """Column `name` as `dtype`: as it is when it already is one, else converted once.

    Only what the conversion could lose is checked here (a value outside `dtype`: `bad` names
    it); the values themselves are the core's to check.
    """
    arr = _one_dimensional(values, name)
    if arr.dtype == dtype:
        return _as_slice_ready(arr)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        raise BadEventsError(f"{name} must hold {what}, got dtype {arr.dtype}", name)
    if arr.size:
        info = np.iinfo(dtype)
        out = (arr < 0) | (arr > info.max) if info.min == 0 else arr > info.max
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise BadEventsError(f"{name}[{i}] = {arr[i]} {bad}", name, i)
    return arr.astype(dtype)


def _coordinate(values: Any, name: str) -> npt.NDArray[np.uint16]:
    bad = "is not a pixel coordinate (0..65534)"
    return _integers(values, name, np.uint16, "integer pixel coordinates", bad)  # type: ignore[no-any-return]


def _timestamps(values: Any) -> npt.NDArray[np.int64]:
    return _integers(values, "t", np.int64, "integer microseconds", "us does not fit int64")  # type: ignore[no-any-return]


def _polarity(values: Any) -> npt.NDArray[np.bool_]:
    arr = _one_dimensional(values, "p")
    if arr.dtype == np.bool_:
        return _as_slice_ready(arr)
    if not np.issubdtype(arr.dtype, np.integer):
        raise BadEventsError(
            f"p must hold bools or integers (> 0 = ON), got dtype {arr.dtype}", "p"
        )
    return arr > 0


def _as_slice_ready(arr: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """Return the array itself when contiguous and aligned (Rust borrows it), else a copy."""
    return np.require(arr, requirements=["C", "A"])


def _one_dimensional(values: Any, name: str) -> npt.NDArray[Any]:
    try:
        arr = np.asarray(values)
    except (ValueError, TypeError) as e:  # a ragged list, an object numpy cannot hold
        raise BadEventsError(f"{name} must be a 1-D array of numbers ({e})", name) from None
    if arr.ndim != 1:
        raise BadEventsError(f"{name} must be one-dimensional, got shape {arr.shape}", name)
    if arr.size == 0 and not np.issubdtype(arr.dtype, np.integer) and arr.dtype != np.bool_:
        return arr.astype(np.int64)  # an empty list arrives as float64
    return arr


class Events:
    """An event stream: columns x, y, t, p and the sensor size.

    Parameters
    ----------
    x, y : array_like of int
        Pixel coordinates, ``0 <= x < width``, ``0 <= y < height``; stored as uint16.
    t : array_like of int
        Timestamps in microseconds, non-decreasing; stored as int64.
    p : array_like of bool or int
        Polarity, True (or an integer > 0) = ON; stored as bool.
    width, height : int
        Sensor size in pixels (default DAVIS240C, 240 x 180).

    Notes
    -----
    Columns that already have these dtypes and are contiguous are used as they are, without a
    copy. Raises :class:`dmt22.errors.BadEventsError` naming the column and the first bad index
    for unequal lengths, coordinates outside the sensor and decreasing timestamps.
    """

    __slots__ = ("height", "p", "t", "width", "x", "y")

    x: npt.NDArray[np.uint16]
    y: npt.NDArray[np.uint16]
    t: npt.NDArray[np.int64]
    p: npt.NDArray[np.bool_]
    width: int
    height: int

    def __init__(self, x: Any, y: Any, t: Any, p: Any, width: int = 240, height: int = 180) -> None:
        self.x, self.y = _coordinate(x, "x"), _coordinate(y, "y")
        self.t, self.p = _timestamps(t), _polarity(p)
        self.width, self.height = sensor_side(width, "width"), sensor_side(height, "height")
        _core.validate_events(self)

    @classmethod
    def _trusted(
        cls,
        x: npt.NDArray[np.uint16],
        y: npt.NDArray[np.uint16],
        t: npt.NDArray[np.int64],
        p: npt.NDArray[np.bool_],
        width: int,
        height: int,
    ) -> Events:
        """Wrap columns known to be valid (a slice of valid events, or Rust's output)."""
        events = cls.__new__(cls)
        events.x, events.y, events.t, events.p = x, y, t, p
        events.width, events.height = width, height
        return events

    @classmethod
    def _from_core(cls, out: Mapping[str, Any]) -> Events:
        """Wrap events the core returned (x, y, t, p, width, height; not checked again)."""
        return cls._trusted(out["x"], out["y"], out["t"], out["p"], out["width"], out["height"])

    @classmethod
    def empty(cls, width: int = 240, height: int = 180) -> Events:
        """No events on a `width` x `height` sensor."""
        return cls([], [], [], [], width, height)

    @classmethod
    def from_structured(
        cls, array: npt.NDArray[Any], width: int = 240, height: int = 180
    ) -> Events:
        """Build from a numpy structured array with fields ``x, y, t, p`` (tonic's layout).

        Each field is copied once into its own contiguous column (a field of a structured
        array is strided); other fields are ignored.
        """
        names = array.dtype.names or ()
        missing = [f for f in COLUMNS if f not in names]
        if missing:
            raise BadEventsError(
                f"structured array lacks field(s) {', '.join(missing)}; it has {list(names)}"
            )
        return cls(array["x"], array["y"], array["t"], array["p"], width, height)

    @classmethod
    def from_mapping(
        cls, columns: Mapping[str, Any], width: int | None = None, height: int | None = None
    ) -> Events:
        """Build from a mapping with keys ``x, y, t, p`` (a dict, or an opened ``.npz``).

        The sensor size is taken from `width`/`height`, else from the mapping's own
        ``width``/``height`` entries, else DAVIS240C.
        """
        missing = [f for f in COLUMNS if f not in columns]
        if missing:
            raise BadEventsError(
                f"mapping lacks key(s) {', '.join(missing)}; it has {sorted(columns)}"
            )
        w = (
            sensor_side(columns["width"], "width")
            if width is None and "width" in columns
            else width
        )
        h = (
            sensor_side(columns["height"], "height")
            if height is None and "height" in columns
            else height
        )
        return cls(
            columns["x"],
            columns["y"],
            columns["t"],
            columns["p"],
            DAVIS240C[0] if w is None else w,
            DAVIS240C[1] if h is None else h,
        )

    @classmethod
    def from_any(
        cls, events: EventsLike, width: int | None = None, height: int | None = None
    ) -> Events:
        """Events from an Events (returned as is), a structured array or a mapping."""
        if isinstance(events, Events):
            if (width is not None and width != events.width) or (
                height is not None and height != events.height
            ):
                raise BadEventsError(
                    f"the events are for a {events.width} x {events.height} sensor, "
                    f"not {width} x {height}"
                )
            return events
        if isinstance(events, np.ndarray):
            if events.dtype.names is None:
                raise BadEventsError(
                    "a numpy array of events must be structured with fields x, y, t, p; "
                    f"got dtype {events.dtype} (use dmt22.io.read for the (4, N) .npy layout)"
                )
            return cls.from_structured(events, width or DAVIS240C[0], height or DAVIS240C[1])
        if isinstance(events, Mapping):
            return cls.from_mapping(events, width, height)
        raise TypeError(
            "events must be dmt22.Events, a structured numpy array or a mapping of columns, "
            f"got {type(events).__name__}"
        )

    def columns(
        self,
    ) -> tuple[
        npt.NDArray[np.uint16],
        npt.NDArray[np.uint16],
        npt.NDArray[np.int64],
        npt.NDArray[np.bool_],
    ]:
        """Return the four columns (x, y, t, p), not copied."""
        return self.x, self.y, self.t, self.p

    @property
    def sensor(self) -> tuple[int, int]:
        """Sensor size (width, height) in pixels."""
        return self.width, self.height

    @property
    def duration_us(self) -> int:
        """Time from the first to the last event (us); 0 when there are fewer than two."""
        return int(self.t[-1] - self.t[0]) if len(self) else 0

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, index: slice | npt.NDArray[Any]) -> Events:
        """Events by a slice (a view, no copy) or a boolean mask / sorted index array (a copy)."""
        if isinstance(index, slice):
            if index.step not in (None, 1):
                raise Dmt22Error("slices of events take no step (events must stay in order)")
            return Events._trusted(
                self.x[index], self.y[index], self.t[index], self.p[index], self.width, self.height
            )
        idx = np.asarray(index)
        if idx.dtype == np.bool_:
            if idx.shape != self.t.shape:
                raise Dmt22Error(f"mask has shape {idx.shape}, the events {self.t.shape}")
            return Events._trusted(
                self.x[idx], self.y[idx], self.t[idx], self.p[idx], self.width, self.height
            )
        if isinstance(index, (int, np.integer)):
            raise TypeError("index events with a slice (events[i:i+1]) or a mask, not an int")
        return Events(self.x[idx], self.y[idx], self.t[idx], self.p[idx], self.width, self.height)

    def time_slice(self, start_us: int | None = None, end_us: int | None = None) -> Events:
        """Events with ``start_us <= t < end_us`` (either bound may be None); a view."""
        lo = 0 if start_us is None else int(np.searchsorted(self.t, start_us, side="left"))
        hi = len(self) if end_us is None else int(np.searchsorted(self.t, end_us, side="left"))
        return self[lo : max(lo, hi)]

    def to_structured(self) -> npt.NDArray[Any]:
        """Return a structured array with fields x (u2), y (u2), t (i8), p (bool); a copy."""
        out = np.empty(len(self), dtype=[("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "?")])
        out["x"], out["y"], out["t"], out["p"] = self.x, self.y, self.t, self.p
        return out

    def to_dict(self) -> dict[str, Any]:
        """Columns and sensor size as a dict (the layout of dmt22's ``.npz``); not copied."""
        return {
            **dict(zip(COLUMNS, self.columns(), strict=True)),
            "width": self.width,
            "height": self.height,
        }

    def equals(self, other: Events) -> bool:
        """Tell whether both streams hold the same events on the same sensor."""
        return (
            self.sensor == other.sensor
            and np.array_equal(self.x, other.x)
            and np.array_equal(self.y, other.y)
            and np.array_equal(self.t, other.t)
            and np.array_equal(self.p, other.p)
        )

    def __repr__(self) -> str:
        span = f", {self.t[0]}..{self.t[-1]} us" if len(self) else ""
        return f"Events({len(self)} events, {self.width} x {self.height}{span})"
