"""What a training run trains and how: :class:`TrainConfig`, the one home of its defaults.

Torch-free, so the command line, the grid and the reports can read the method list and the
defaults without the train extra. ``dmt22 train`` and ``dmt22 grid`` make their training
options from the fields' metadata (:func:`cli_fields`), so a default is written once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from dmt22.errors import BadFileError, Dmt22Error
from dmt22.features.accumulators import ALEXNET
from dmt22.features.frames import ROI_FRAMES, ROI_WIDTH
from dmt22.features.pipeline import Pipeline, default_filters

#: The classifiers, in the paper's order, and the features each one reads.
METHODS = {"rn-roi": "roi", "lrcn-tbr": "tbr"}
#: LRCN-TBR's convolutional front: a small CNN, or AlexNet (227 x 227 crops).
CNNS = ("small", "alexnet")
#: Most LSTM units per direction (``--hidden`` takes 1..MAX_HIDDEN; a checkpoint's too).
MAX_HIDDEN = 4096


def _opt(default: Any, help: str, **more: Any) -> Any:
    """Declare a field that ``dmt22 train`` and ``dmt22 grid`` offer as an option."""
    return field(default=default, metadata={"help": help, **more})


@dataclass(frozen=True)
class TrainConfig:
    """What a run trains and how; stored in ``run.json``.

    method: ``rn-roi`` or ``lrcn-tbr``. protocol: see :mod:`dmt22.learn.corpus`. filters: the
    paper's chain before the features (False: raw events). epochs, batch_size, window_steps
    (steps per training window; 30 ms each), windows_per_recording (per epoch), lr (Adam),
    hidden (LSTM units per direction), patience (epochs without a better validation loss),
    seed, repeats (random / s5-*: splits or seeds), mirror (augmentation), cnn (``small`` or
    ``alexnet``), alexnet_weights (torchvision's file; None = from scratch), freeze_cnn,
    filter_options (overrides of the chain's defaults); shift_px, scale, rotation, pace and
    activity: augmentation of ROI features (:class:`dmt22.learn.data.Augment`).
    """

    method: str = "rn-roi"
    protocol: str = "loso"
    filters: bool = True
    epochs: int = _opt(40, "maximum epochs")
    batch_size: int = _opt(16, "windows per batch")
    window_steps: int = _opt(128, "steps per window")
    windows_per_recording: int = _opt(4, "windows per recording and epoch")
    lr: float = _opt(3e-3, "Adam learning rate")
    hidden: int = _opt(64, "LSTM units per direction")
    patience: int = _opt(8, "early-stopping patience in epochs")
    seed: int = 0
    repeats: int | None = _opt(None, "random / s5-*: splits or seeds (default 5 / 3)", type=int)
    mirror: bool = _opt(True, "left-right mirror augmentation")
    cnn: str = _opt("small", "LRCN-TBR's CNN", choices=CNNS)
    alexnet_weights: str | None = _opt(
        None,
        "torchvision's AlexNet ImageNet weight file (on a cluster: on every node), or 'none' to "
        "train it from scratch",
        metavar="PATH",
    )
    freeze_cnn: bool = _opt(False, "do not train the CNN")
    roi_frame: str | None = _opt(
        None,
        "RN-ROI features in the sensor's frame (the paper's) or relative to the hand's motion "
        "(default sensor, or the --init model's)",
        choices=ROI_FRAMES,
    )
    shift_px: float = _opt(
        0.0, "position augmentation: shift ROI centres by up to this many pixels per window"
    )
    scale: float = _opt(
        1.0,
        "scale augmentation: scale ROI geometry by a factor in [1/S, S] per window (1 = off)",
    )
    rotation: float = _opt(
        0.0,
        "rotation augmentation: turn sensor-frame ROI centres by up to this many radians about "
        "the sensor's centre per window",
    )
    pace: float = _opt(
        1.0,
        "time-scale augmentation: replay each window faster or slower by a factor in [1/P, P] "
        "(1 = off)",
    )
    activity: float = _opt(
        1.0, "scale the ROI's share of active pixels by a factor in [1/A, A] per window (1 = off)"
    )
    init: str | None = _opt(
        None,
        "fine-tune: start from this model's weights and pipeline (an exported .onnx, a run "
        "folder, a best.pt or builtin:rn-roi)",
        metavar="MODEL",
    )
    freeze_lstm: bool = _opt(False, "do not train the LSTM (only the output layer learns)")
    filter_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise Dmt22Error(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.cnn not in CNNS:
            raise Dmt22Error(f"cnn must be one of {', '.join(CNNS)}, got {self.cnn!r}")
        for name in ("epochs", "batch_size", "window_steps", "windows_per_recording", "hidden"):
            if getattr(self, name) < 1:
                raise Dmt22Error(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.hidden > MAX_HIDDEN:
            raise Dmt22Error(f"hidden must be at most {MAX_HIDDEN}, got {self.hidden}")
        if self.roi_frame is not None and self.roi_frame not in ROI_FRAMES:
            raise Dmt22Error(
                f"roi_frame must be one of {', '.join(ROI_FRAMES)}, got {self.roi_frame!r}"
            )
        if self.roi_frame == "motion" and self.method != "rn-roi":
            raise Dmt22Error("roi_frame 'motion' is for rn-roi (ROI features) only")
        if not (self.shift_px >= 0 and self.scale >= 1):
            raise Dmt22Error(
                f"need shift_px >= 0 and scale >= 1, got {self.shift_px}, {self.scale}"
            )
        if not (0 <= self.rotation <= 1 and 1 <= self.pace <= 4 and 1 <= self.activity <= 4):
            raise Dmt22Error(
                "need 0 <= rotation <= 1 rad, 1 <= pace <= 4 and 1 <= activity <= 4, got "
                f"{self.rotation}, {self.pace}, {self.activity}"
            )
        if self.patience < 1 or self.lr <= 0:
            raise Dmt22Error(f"patience must be >= 1 and lr > 0, got {self.patience}, {self.lr}")

    def pipeline(self, width: int, height: int) -> Pipeline:
        """Return the preprocessing this configuration trains on (normalisation not learned)."""
        filt = {**default_filters(width, height), **self.filter_options} if self.filters else None
        crop = ALEXNET if self.method == "lrcn-tbr" and self.cnn == "alexnet" else None
        kind = METHODS[self.method]
        frame = self.roi_frame or "sensor"
        return Pipeline(kind, width, height, filt, tbr_crop=crop, roi_frame=frame)

    def model_options(self) -> dict[str, Any]:
        """Keyword options of :func:`dmt22.learn.models.build`."""
        return {
            "hidden": self.hidden,
            "cnn": self.cnn,
            "freeze_cnn": self.freeze_cnn,
            "freeze_lstm": self.freeze_lstm,
            "inputs": ROI_WIDTH[self.roi_frame or "sensor"],
        }


def check_model_options(options: Any, where: str) -> dict[str, Any]:
    """Check a checkpoint's ``model_options`` against what training makes them.

    An object with only the keys of :meth:`TrainConfig.model_options`: ``hidden`` a whole
    number in 1..MAX_HIDDEN, ``inputs`` a ROI feature width (``ROI_WIDTH``: 4 or 6), ``cnn``
    one of CNNS, ``freeze_cnn`` and ``freeze_lstm`` true or false. Anything else (torch would
    refuse it with a plain error, or allocate without bound) is a BadFileError naming `where`
    (the checkpoint) and the key.
    """

    def bad(key: str, why: str) -> BadFileError:
        return BadFileError(f"{where}: model_options.{key} {why}", path=where)

    if not isinstance(options, dict):
        raise BadFileError(f"{where}: model_options must be an object", path=where)
    known = TrainConfig().model_options()
    if extra := sorted(str(k) for k in options if k not in known):
        raise bad(extra[0], f"is not an option of the model (it has {', '.join(known)})")
    hidden = options.get("hidden", known["hidden"])
    if isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= MAX_HIDDEN:
        raise bad("hidden", f"= {hidden!r:.40} is not a whole number in 1..{MAX_HIDDEN}")
    inputs = options.get("inputs", known["inputs"])
    widths = sorted(set(ROI_WIDTH.values()))
    if isinstance(inputs, bool) or not isinstance(inputs, int) or inputs not in widths:
        raise bad("inputs", f"= {inputs!r:.40} is not a ROI feature width ({widths})")
    if options.get("cnn", known["cnn"]) not in CNNS:
        raise bad("cnn", f"= {options['cnn']!r:.40} is not one of {', '.join(CNNS)}")
    for key in ("freeze_cnn", "freeze_lstm"):
        if not isinstance(options.get(key, False), bool):
            raise bad(key, f"= {options[key]!r:.40} is not true or false")
    return options


def cli_fields() -> list[dataclasses.Field[Any]]:
    """Return the fields of :class:`TrainConfig` that the command line offers, in order."""
    return [f for f in dataclasses.fields(TrainConfig) if "help" in f.metadata]
