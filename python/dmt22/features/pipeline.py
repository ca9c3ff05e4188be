"""The preprocessing of a classifier, events in, normalised steps out.

Design notes: docs/design.md, Features; Export and inference.

A :class:`Pipeline` says which filters run (or none), which features are made (ROI features or
TBR frames), the step, the sensor and the normalisation learned on the training data. Training
stores it in every checkpoint and export writes it into the ONNX metadata, so inference applies
exactly what the model was trained on. It needs numpy only (no torch).

Steps are aligned to the first *raw* event and cover every step up to the one holding the last
raw event, empty ones included, with or without filters, so labels line up the same way.

>>> pipe = Pipeline("roi")                          # filters on, 30 ms steps  # doctest: +SKIP
>>> times, feats = pipe.steps(events)               # (n,), (n, 4)             # doctest: +SKIP
>>> stream = pipe.stream()                          # live, packet by packet   # doctest: +SKIP
>>> times, feats = stream.push(packet)              # the steps it completed   # doctest: +SKIP
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22.errors import Dmt22Error
from dmt22.events import Events, EventsLike, sensor_side
from dmt22.features.frames import ROI_FRAMES, ROI_WIDTH, MotionFrame, mirror_steps
from dmt22.filters.chain import FilterChain, _core_filter

#: Feature kinds: ROI features (RN-ROI) or TBR frames (LRCN-TBR).
KINDS = ("roi", "tbr")
#: Bumped when the meaning of a stored pipeline changes.
PIPELINE_VERSION = 1
#: Longest step (us) a pipeline takes: 2^40 us, the core's bound on an ROI step or TBR bin.
MAX_STEP_US = 1 << 40


def default_filters(width: int = 240, height: int = 180) -> dict[str, Any]:
    """Return the paper's chain with its defaults (docs/design.md, Filters), every key set."""
    return FilterChain(width, height).config


@dataclass(frozen=True)
class Pipeline:
    """Events -> steps of features, as a model was trained.

    Parameters
    ----------
    kind : "roi" or "tbr"
        ROI features (4 or 6 per step, float32, see `roi_frame`) or TBR frames (uint8,
        height x width, or the crop).
    width, height : int
        Sensor size (pixels).
    filters : dict or None
        Filter configuration (:class:`dmt22.filters.FilterConfig`), None = no filtering.
        Default: the paper's chain.
    step_us : int
        Step (us); one ROI window or one TBR frame of `tbr_bits` bins of ``step_us / bits``.
    roi_edge, roi_min_events : int
        ROI options (:func:`dmt22.features.roi`).
    roi_frame : "sensor" or "motion"
        ROI features in sensor coordinates (4 per step, the paper's) or relative to the
        hand's motion (6 per step; :mod:`dmt22.features.frames`).
    tbr_bits : int
        Bins per TBR frame (1-8); `step_us` must be a multiple.
    tbr_crop : (width, height) or None
        Crop / zero-pad TBR frames to this size (AlexNet: 227 x 227).
    mean, std : tuple of float
        Normalisation, learned on the training split: one per ROI feature or 1 (TBR,
        grey level). Empty = not yet learned (identity).
    """

    kind: str
    width: int = 240
    height: int = 180
    filters: dict[str, Any] | None = field(default_factory=default_filters)
    step_us: int = 30_000
    roi_edge: int = 2
    roi_min_events: int = 50
    roi_frame: str = "sensor"
    tbr_bits: int = 8
    tbr_crop: tuple[int, int] | None = None
    mean: tuple[float, ...] = ()
    std: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        # every argument is checked here, naming it, not at the first packet (the ranges of a
        # model's stored pipeline, dmt22._schema.check_pipeline, bar the step's)
        if not isinstance(self.kind, str) or self.kind not in KINDS:
            raise Dmt22Error(f"pipeline kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.roi_frame not in ROI_FRAMES or (self.kind == "tbr" and self.roi_frame != "sensor"):
            raise Dmt22Error(
                f"roi_frame must be one of {', '.join(ROI_FRAMES)} (sensor for TBR), got "
                f"{self.roi_frame!r}"
            )
        self._set("width", sensor_side(self.width, "width"))
        self._set("height", sensor_side(self.height, "height"))
        self._set(
            "step_us", _args.whole(self.step_us, "step_us", "i64", minimum=1, maximum=MAX_STEP_US)
        )
        side = int(_core.MAX_SENSOR_SIDE)
        self._set(
            "roi_edge", _args.whole(self.roi_edge, "roi_edge", "usize", minimum=1, maximum=side)
        )
        self._set(
            "roi_min_events",
            _args.whole(self.roi_min_events, "roi_min_events", "u32", maximum=1 << 31),
        )
        self._set("tbr_bits", _args.whole(self.tbr_bits, "tbr_bits", "u32"))
        if self.kind == "tbr" and (
            not 1 <= self.tbr_bits <= 8 or self.step_us % self.tbr_bits != 0
        ):
            raise Dmt22Error(
                f"tbr_bits must be 1-8 and divide step_us ({self.step_us}), got {self.tbr_bits}"
            )
        self._check_normalisation()
        if self.filters is not None:
            if not isinstance(self.filters, Mapping):
                raise Dmt22Error(
                    f"filters must be a mapping of filter options or None, got {self.filters!r:.60}"
                )
            # a bad option fails here, naming it, not at the first packet
            self._set("filters", FilterChain(self.width, self.height, **self.filters).config)
        if self.tbr_crop is not None:
            crop = self.tbr_crop
            if not isinstance(crop, (tuple, list)) or len(crop) != 2:
                raise Dmt22Error(f"tbr_crop must be (width, height) or None, got {crop!r:.60}")
            w, h = (_args.whole(v, "tbr_crop", "u16", minimum=1, maximum=side) for v in crop)
            self._set("tbr_crop", (w, h))

    def _set(self, name: str, value: Any) -> None:
        """Store a checked field (the dataclass is frozen)."""
        object.__setattr__(self, name, value)

    def _check_normalisation(self) -> None:
        """Check mean and std: finite float32 numbers, one per feature (or none), std > 0."""
        if not isinstance(self.mean, (tuple, list)) or not isinstance(self.std, (tuple, list)):
            raise Dmt22Error("mean and std must be sequences of numbers (with_normalisation)")
        # float32 holds them (the features are normalised in float32): no infinite features
        big, tiny = float(np.finfo(np.float32).max), float(np.finfo(np.float32).tiny)
        mean = tuple(
            _args.real(v, f"mean[{i}]", minimum=-big, maximum=big) for i, v in enumerate(self.mean)
        )
        std = tuple(_args.real(v, f"std[{i}]", maximum=big) for i, v in enumerate(self.std))
        for i, v in enumerate(std):
            if not v >= tiny:
                raise Dmt22Error(f"std[{i}] = {v:g}: need std > 0, at least float32's {tiny:g}")
        want = ROI_WIDTH[self.roi_frame] if self.kind == "roi" else 1
        if len(mean) != len(std) or len(mean) not in (0, want):
            raise Dmt22Error(
                f"mean and std need {want} values each for {self.kind} features (or none), got "
                f"{len(mean)} and {len(std)}"
            )
        self._set("mean", mean)
        self._set("std", std)

    @property
    def feature_shape(self) -> tuple[int, ...]:
        """Shape of one step's features: (4,), (6,) or (height, width) of the (cropped) frame."""
        if self.kind == "roi":
            return (ROI_WIDTH[self.roi_frame],)
        w, h = self.tbr_crop or (self.width, self.height)
        return (h, w)

    def with_normalisation(self, mean: Any, std: Any) -> Pipeline:
        """Return a copy with the normalisation constants set.

        `mean` and `std`: one finite number per ROI feature (4, or 6 in the motion frame) or
        one for TBR (a number or a 1-D array), std > 0; else Dmt22Error naming the argument.
        """
        m = _args.array(np.atleast_1d(_numbers(mean, "mean")), "mean", ndim=1)
        s = _args.array(np.atleast_1d(_numbers(std, "std")), "std", ndim=1)
        return replace(self, mean=tuple(float(v) for v in m), std=tuple(float(v) for v in s))

    def normalise(self, features: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Features as the network takes them: float32, ``(x - mean) / std``.

        ROI features are shaped ``(..., 4)`` (6 in the motion frame), TBR grey levels any
        shape; numbers only (Dmt22Error otherwise).

        TBR frames as stored (uint8) are converted in the core, without a float64 or second
        float32 copy, bit-exact with the float32 arithmetic of any other input.
        """
        raw = _numbers(features, "features")
        width = self.feature_shape[0] if self.kind == "roi" else None
        if width is not None and (raw.ndim == 0 or raw.shape[-1] != width):
            raise Dmt22Error(
                f"features must be shaped (..., {width}) for this pipeline's roi features, got "
                f"{raw.shape}"
            )
        if self.kind == "tbr" and self.mean and raw.dtype == np.uint8:
            flat = _core.normalise_frames(
                np.ascontiguousarray(raw).reshape(-1),
                float(np.float32(self.mean[0])),
                float(np.float32(self.std[0])),
            )
            return flat.reshape(raw.shape)
        x = np.asarray(raw, dtype=np.float32)
        if not self.mean:
            return x
        mean = np.asarray(self.mean, np.float32)
        std = np.asarray(self.std, np.float32)
        return (x - mean) / std if self.kind == "roi" else (x - mean[0]) / std[0]

    def check_features(self, features: npt.ArrayLike, name: str) -> npt.NDArray[Any]:
        """Return `features` as an array of numbers shaped ``(..., *feature_shape)``.

        Dmt22Error naming `name` for anything else (a ragged list, strings, another shape).
        """
        raw = _numbers(features, name)
        shape = self.feature_shape
        if raw.ndim < len(shape) or raw.shape[raw.ndim - len(shape) :] != shape:
            raise Dmt22Error(
                f"{name} must be shaped (..., {', '.join(map(str, shape))}) for this pipeline's "
                f"{self.kind} features, got {raw.shape}"
            )
        return raw

    def mirror(self, features: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """Return the steps of the recording mirrored left-right (un-normalised features)."""
        if self.kind == "roi":
            return mirror_steps(features, self.roi_frame, self.width)
        return np.ascontiguousarray(features[..., ::-1])

    def steps(self, events: EventsLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any]]:
        """All steps of a recording: (start_us (n,), features (n, *feature_shape)).

        Features are not normalised (see :meth:`normalise`): float32 ROI features or uint8
        frames. No events give no steps.
        """
        stream = self.stream()
        a = stream.push(events)
        b = stream.finish()
        return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]])

    def stream(self) -> PipelineStream:
        """Start a live pipeline: push packets in time order, get the steps each completed."""
        return PipelineStream(self)

    def cache_key(self) -> str:
        """Return the options that decide the features (not normalisation) as canonical JSON."""
        d = self.to_dict()
        del d["mean"], d["std"]
        return json.dumps(d, sort_keys=True)

    def to_dict(self) -> dict[str, Any]:
        """Describe the pipeline as JSON-ready data, read back by :meth:`from_dict`."""
        d = asdict(self)
        d["version"] = PIPELINE_VERSION
        d["mean"], d["std"] = list(self.mean), list(self.std)
        d["tbr_crop"] = list(self.tbr_crop) if self.tbr_crop else None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Pipeline:
        """Read a stored pipeline; raises ValueError naming an unknown or missing field."""
        d = dict(d)
        version = d.pop("version", None)
        if version != PIPELINE_VERSION:
            raise Dmt22Error(
                f"pipeline version {version!r} is not supported (this dmt22 reads "
                f"{PIPELINE_VERSION}); re-export the model with this version"
            )
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise Dmt22Error(f"unknown pipeline field(s): {', '.join(unknown)}")
        if "kind" not in d:
            raise Dmt22Error("the pipeline has no 'kind'")
        d["mean"], d["std"] = tuple(d.get("mean", ())), tuple(d.get("std", ()))
        if d.get("tbr_crop") is not None:
            d["tbr_crop"] = tuple(d["tbr_crop"])
        return cls(**d)


def _numbers(value: Any, name: str) -> npt.NDArray[Any]:
    """`value` as an array of real numbers (any shape); Dmt22Error naming `name` otherwise."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:  # a ragged list
        raise Dmt22Error(f"{name} must be an array of numbers ({e})") from None
    if arr.dtype.kind not in "iuf":
        raise Dmt22Error(f"{name} must hold numbers, got dtype {arr.dtype}")
    return arr


class PipelineStream:
    """The pipeline applied packet by packet.

    Pushing a recording in any split of packets gives exactly :meth:`Pipeline.steps` of the
    whole.

    Steps come out as soon as the stream's clock (the last raw event) passes their end, also
    when the filters removed every event of them. The filters, the features and the crop run in
    one core call per packet (``dmt22._core.PipelineStream``); the kept events stay in the core.
    """

    def __init__(self, pipeline: Pipeline) -> None:
        self.pipeline = pipeline
        p = pipeline
        filters = _core_filter(p.width, p.height, p.filters) if p.filters is not None else None
        self._core = _core.PipelineStream(
            p.width,
            p.height,
            kind=p.kind,
            filters=filters,
            step_us=p.step_us,
            roi_edge=p.roi_edge,
            roi_min_events=p.roi_min_events,
            tbr_bits=p.tbr_bits,
            tbr_crop=p.tbr_crop if p.kind == "tbr" else None,
        )
        self._motion = MotionFrame(p.step_us) if p.roi_frame == "motion" else None

    @property
    def t0_us(self) -> int | None:
        """Start of the first step (the first raw event), once a packet came."""
        return self._core.t0_us

    @property
    def events_in(self) -> int:
        """Raw events pushed so far."""
        return self._core.events_in

    @property
    def events_kept(self) -> int:
        """Events the filters kept so far (all of them without filters)."""
        return self._core.events_kept

    def _out(self, raw: tuple[Any, Any]) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any]]:
        times, flat = raw
        if self._motion is not None:
            return times, self._motion.push(flat.reshape(len(times), 4))
        return times, flat.reshape(len(times), *self.pipeline.feature_shape)

    def push(self, packet: EventsLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any]]:
        """Add the next raw packet (time order); return the steps it completed."""
        p = self.pipeline
        return self._out(self._core.push(Events.from_any(packet, p.width, p.height)))

    def advance(self, t_us: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any]]:
        """Mark that the stream reached `t_us` with no events (a quiet sensor); return steps."""
        return self._out(self._core.advance(_args.whole(t_us, "t_us", "i64")))

    def finish(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any]]:
        """End of the recording: return the steps up to the one holding the last event."""
        return self._out(self._core.finish())
