"""The two classifiers of the paper in torch; needs the ``train`` extra.

Design notes: docs/design.md, Classifiers, training, evaluation.

- :class:`RnRoi`: ROI features (batch, steps, 4) -> one bidirectional LSTM layer -> per-step
  logits (batch, steps, classes).
- :class:`LrcnTbr`: TBR frames (batch, steps, height, width) -> a CNN per frame -> the same
  BiLSTM. The CNN is :class:`SmallCnn` (trained end to end, the CPU default) or
  :class:`AlexNetFeatures` (the paper's; torchvision's parameter names, so a local ImageNet
  weight file loads; no download ever happens here).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dmt22 import _core
from dmt22._paths import open_input
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.labels import CLASSES
from dmt22.learn.config import CNNS, METHODS

_ALEXNET_HELP = (
    "dmt22 never downloads weights. On a machine with internet, torchvision stores AlexNet's "
    "ImageNet weights with\n"
    "    python -c \"import torchvision; torchvision.models.alexnet(weights='IMAGENET1K_V1')\"\n"
    "as ~/.cache/torch/hub/checkpoints/alexnet-owt-7be5be79.pth; copy that file here and pass "
    "its path (--alexnet-weights PATH), or train AlexNet from scratch with --alexnet-weights none."
)


#: Largest torch file read (bytes): torchvision's AlexNet weights are 233 MB.
MAX_TORCH_BYTES = 4 << 30


def torch_load(path: str | os.PathLike[str]) -> Any:
    """Read a torch file (``weights_only=True``: no code is unpickled) through the one way in.

    A file that is not a regular file, too large, cut short or not a torch file raises
    BadFileError (or LimitError) naming it.
    """
    with open_input(path, max_bytes=MAX_TORCH_BYTES) as f:
        try:
            return torch.load(f, map_location="cpu", weights_only=True)
        except MemoryError:
            raise
        except Exception as e:  # torch raises pickle, zip and RuntimeError types for bad files
            raise BadFileError(
                f"{path}: not a readable torch file ({type(e).__name__}: {e})", path=str(path)
            ) from None


class BiLstmHead(nn.Module):
    """One bidirectional LSTM layer over the steps, then a linear layer to class logits."""

    def __init__(self, features: int, hidden: int = 64, classes: int = len(CLASSES)) -> None:
        super().__init__()
        self.lstm = nn.LSTM(features, hidden, batch_first=True, bidirectional=True)
        self.fc = nn.Linear(2 * hidden, classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, steps, features) -> (batch, steps, classes)."""
        out: torch.Tensor = self.fc(self.lstm(x)[0])
        return out


class RnRoi(nn.Module):
    """RN-ROI: normalised ROI features (batch, steps, inputs) -> logits (batch, steps, classes).

    `inputs`: 4 (the sensor frame, the paper's) or 6 (the motion frame).
    """

    def __init__(self, hidden: int = 64, classes: int = len(CLASSES), inputs: int = 4) -> None:
        super().__init__()
        self.head = BiLstmHead(inputs, hidden, classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, steps, inputs) -> (batch, steps, classes)."""
        out: torch.Tensor = self.head(x)
        return out


class _FirstBlockOfBytes(torch.autograd.Function):
    """The small CNN's first block (convolution, batch norm, ReLU) of TBR frames as bytes.

    The frames are given as their stored bytes, normalised in the core, and made float32 a
    chunk of frames at a time, in the forward pass and again in the backward pass, which
    keeps only the bytes, the batch's statistics and the block's output. The convolution's
    output (which batch norm would keep: 177 MiB for a 16 x 128-frame batch) is made again
    instead of kept, and the batch norm's and ReLU's gradients are worked out a chunk at a
    time from two sums per channel over the whole batch, so the statistics are the batch's,
    as in the module. Frames where `valid` is False are zeros, as padding is.
    """

    @staticmethod
    def forward(
        ctx: Any,
        frames: torch.Tensor,
        valid: torch.Tensor,
        norm: tuple[float, float],
        weight: torch.Tensor,
        bias: torch.Tensor,
        geometry: tuple[Any, Any],
        bn_weight: torch.Tensor,
        bn_bias: torch.Tensor,
        bn: nn.BatchNorm2d,
    ) -> torch.Tensor:
        stride, padding = geometry
        parts = [
            torch.nn.functional.conv2d(
                _float_frames(frames[part], valid[part], norm), weight, bias, stride, padding
            )
            for part in _chunks(len(frames))
        ]
        h = torch.cat(parts) if len(parts) != 1 else parts[0]
        del parts
        # the module's own kernel (running statistics updated once, as nn.BatchNorm2d does)
        y, mean, invstd = torch.ops.aten.native_batch_norm(
            h, bn_weight, bn_bias, bn.running_mean, bn.running_var, True, bn.momentum, bn.eps
        )
        del h
        out: torch.Tensor = y.relu_()
        ctx.save_for_backward(frames, valid, weight, bias, bn_weight, mean, invstd, out)
        ctx.norm, ctx.geometry = norm, (stride, padding)
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[Any, ...]:
        frames, valid, weight, bias, bn_weight, mean, invstd, y = ctx.saved_tensors
        channel = (1, -1, 1, 1)
        mean, invstd = mean.reshape(channel), invstd.reshape(channel)

        def chunk(part: slice) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            """Return the frames, the normalised convolution output, the gradient past the ReLU."""
            x = _float_frames(frames[part], valid[part], ctx.norm)
            xhat = (torch.nn.functional.conv2d(x, weight, bias, *ctx.geometry) - mean) * invstd
            return x, xhat, grad[part] * (y[part] > 0)

        # the convolution's output is made again (a chunk at a time, twice) rather than kept
        sum_g = torch.zeros(y.shape[1], dtype=y.dtype)
        sum_gx = torch.zeros(y.shape[1], dtype=y.dtype)
        for part in _chunks(len(frames)):
            _, xhat, g = chunk(part)
            sum_g += g.sum((0, 2, 3))
            sum_gx += (g * xhat).sum((0, 2, 3))
        count = y.numel() // y.shape[1]
        mean_g, mean_gx = (sum_g / count).reshape(channel), (sum_gx / count).reshape(channel)
        k = bn_weight.reshape(channel) * invstd
        gw, gb = torch.zeros_like(weight), torch.zeros_like(bias)
        for part in _chunks(len(frames), _WEIGHT_GRAD_FRAMES):
            x, xhat, g = chunk(part)
            gh = (g - mean_g - xhat * mean_gx) * k  # batch norm's input gradient
            _, w, b = torch.ops.aten.convolution_backward(
                gh, x, weight, [weight.shape[0]], *ctx.geometry, [1, 1], False,
                [0, 0], 1, [False, True, True],
            )  # fmt: skip
            gw += w
            gb += b
        return None, None, None, gw, gb, None, sum_gx, sum_g, None


class _ChunkedConv(torch.autograd.Function):
    """``conv2d(x, weight, bias, stride, padding)``, its backward a chunk of frames at a time.

    torch's CPU convolution backward unfolds its whole input at once (a workspace of
    in-channels x kernel area x output pixels per frame: 407 MiB for the small CNN's second
    convolution over a 16 x 128-frame batch, the peak of a training step); a chunk at a time
    it is an eighth of that. The input's gradient is the same per frame; the weight's and
    bias's are summed over the chunks.
    """

    @staticmethod
    def forward(
        ctx: Any,
        x: torch.Tensor,
        weight: torch.Tensor,
        bias: torch.Tensor,
        geometry: tuple[Any, Any],
    ) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        ctx.geometry = geometry
        return torch.nn.functional.conv2d(x, weight, bias, *geometry)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[Any, ...]:
        x, weight = ctx.saved_tensors
        gx, gw, gb = _conv_backward(
            grad, lambda part: x[part], len(x), weight, ctx.geometry, need_input=True
        )
        return gx, gw, gb, None


def _conv_backward(
    grad: torch.Tensor,
    inputs: Any,
    n: int,
    weight: torch.Tensor,
    geometry: tuple[Any, Any],
    *,
    need_input: bool,
) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
    """Gradients of a convolution of `n` frames, a chunk of frames at a time.

    `inputs(part)` gives the convolution's input frames of the slice `part`. Returns the
    input's gradient (None unless `need_input`), the weight's and the bias's.
    """
    stride, padding = geometry
    gx = None
    gw, gb = torch.zeros_like(weight), torch.zeros(weight.shape[0], dtype=grad.dtype)
    for part in _chunks(n):
        x = inputs(part)
        if need_input and gx is None:
            gx = torch.empty((n, *x.shape[1:]), dtype=x.dtype)
        i, w, b = torch.ops.aten.convolution_backward(
            grad[part], x, weight, [weight.shape[0]], stride, padding, [1, 1], False,
            [0, 0], 1, [need_input, True, True],
        )  # fmt: skip
        if gx is not None:
            gx[part] = i
        gw += w
        gb += b
    return gx, gw, gb


def _chunks(n: int, size: int | None = None) -> list[slice]:
    """Slices of `n` frames, `size` (default :data:`_CHUNK_FRAMES`) at a time."""
    step = size or _CHUNK_FRAMES
    return [slice(s, s + step) for s in range(0, max(n, 1), step)]


#: Frames per chunk of the first convolution's weight gradient: its backward kernel unfolds the
#: chunk's frames (64 x 2,700 floats per frame), the most memory of a step's chunks.
_WEIGHT_GRAD_FRAMES = 64

#: Frames per chunk of the small CNN's convolutions in training (:class:`_FirstBlockOfBytes`,
#: :class:`_ChunkedConv`).
_CHUNK_FRAMES = 256


def _float_frames(
    frames: torch.Tensor, valid: torch.Tensor, norm: tuple[float, float]
) -> torch.Tensor:
    """(n, 1, h, w) bytes -> float32 ``(byte - mean) / std`` in the core; invalid frames 0."""
    flat = _core.normalise_frames(np.ascontiguousarray(frames.numpy()).reshape(-1), *norm)
    x = torch.from_numpy(flat).reshape(frames.shape)
    x[~valid] = 0
    return x


class SmallCnn(nn.Module):
    """A small CNN for one-channel frames, trained end to end.

    A strided 8 x 8 convolution (the frame / 4), three strided 3 x 3 blocks, global pooling to
    3 x 4 and a projection.

    About 40 k parameters and ~3.5 M multiply-adds per 180 x 240 frame, so it trains on a CPU.
    """

    def __init__(self, out_features: int = 64) -> None:
        super().__init__()

        def block(cin: int, cout: int, k: int, stride: int, pad: int) -> list[nn.Module]:
            return [nn.Conv2d(cin, cout, k, stride, pad), nn.BatchNorm2d(cout), nn.ReLU()]

        self.features = nn.Sequential(
            *block(1, 8, 8, 4, 2),
            *block(8, 16, 3, 2, 1),
            *block(16, 32, 3, 2, 1),
            *block(32, 32, 3, 2, 1),
            nn.AdaptiveAvgPool2d((3, 4)),
        )
        self.project = nn.Sequential(nn.Flatten(), nn.Linear(32 * 12, out_features), nn.ReLU())
        self.out_features = out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(n, 1, height, width) -> (n, out_features)."""
        out: torch.Tensor = self.project(self.features(x))
        return out

    def forward_bytes(
        self, frames: torch.Tensor, valid: torch.Tensor, mean: float, std: float
    ) -> torch.Tensor:
        """:meth:`forward` of uint8 frames (n, 1, h, w) normalised as ``(x - mean) / std``.

        Frames where `valid` (n,) is False are zeros. Equal to :meth:`forward` of the float
        frames, with the float32 input never kept for the backward pass.
        """
        conv, bn = self.features[0], self.features[1]
        assert isinstance(conv, nn.Conv2d)
        assert isinstance(bn, nn.BatchNorm2d)
        assert bn.training, "forward_bytes is the training pass"
        assert bn.momentum is not None
        assert bn.num_batches_tracked is not None
        h = _FirstBlockOfBytes.apply(
            frames, valid, (mean, std), conv.weight, conv.bias, (conv.stride, conv.padding),
            bn.weight, bn.bias, bn,
        )  # fmt: skip
        bn.num_batches_tracked.add_(1)  # as the module counts its batches
        for layer in self.features[3:]:
            if isinstance(layer, nn.Conv2d):  # its backward a chunk of frames at a time
                geometry = (layer.stride, layer.padding)
                h = _ChunkedConv.apply(h, layer.weight, layer.bias, geometry)
            else:
                h = layer(h)
        out: torch.Tensor = self.project(h)
        return out


class AlexNetFeatures(nn.Module):
    """AlexNet's convolutional part, classifier removed, with torchvision's parameter names.

    Names as ``features.0.weight``, ...; (n, 1, 227, 227) frames (grey copied to 3 channels)
    -> 9216 features.
    """

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, 64, kernel_size=11, stride=4, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            nn.Conv2d(64, 192, kernel_size=5, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            nn.Conv2d(192, 384, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(384, 256, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
        )
        self.avgpool = nn.AdaptiveAvgPool2d((6, 6))
        self.out_features = 256 * 6 * 6

    def load_imagenet(self, path: str | os.PathLike[str]) -> None:
        """Load torchvision's AlexNet weight file (the classifier's entries are dropped).

        Raises FileNotFoundError saying how to get the file, ValueError for a file that is not
        AlexNet's.
        """
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"AlexNet weight file {p} not found. {_ALEXNET_HELP}")
        state = torch_load(p)
        if not isinstance(state, dict):
            raise Dmt22Error(f"{p}: not a state dict (got {type(state).__name__})")
        wanted = {k: v for k, v in state.items() if k.startswith("features.")}
        mine = self.state_dict()
        missing = sorted(set(mine) - set(wanted))
        shapes = [k for k in mine if k in wanted and wanted[k].shape != mine[k].shape]
        if missing or shapes:
            raise Dmt22Error(
                f"{p}: not torchvision's AlexNet: missing {missing[:4]}, wrong shapes {shapes[:4]}"
            )
        self.load_state_dict(wanted, strict=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(n, 1, h, w) -> (n, 9216)."""
        x = x.expand(-1, 3, -1, -1)
        return torch.flatten(self.avgpool(self.features(x)), 1)


class LrcnTbr(nn.Module):
    """LRCN-TBR: normalised TBR frames (batch, steps, h, w) -> logits (batch, steps, classes)."""

    def __init__(
        self,
        cnn: str = "small",
        hidden: int = 64,
        classes: int = len(CLASSES),
        *,
        alexnet_weights: str | os.PathLike[str] | None = None,
        freeze_cnn: bool = False,
    ) -> None:
        super().__init__()
        if cnn not in CNNS:
            raise Dmt22Error(f"cnn must be one of {', '.join(CNNS)}, got {cnn!r}")
        self.cnn: SmallCnn | AlexNetFeatures
        if cnn == "small":
            self.cnn = SmallCnn()
        else:
            self.cnn = AlexNetFeatures()
            if alexnet_weights is not None:
                self.cnn.load_imagenet(alexnet_weights)
        if freeze_cnn:
            for param in self.cnn.parameters():
                param.requires_grad_(False)
        self.head = BiLstmHead(self.cnn.out_features, hidden, classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, steps, h, w) -> (batch, steps, classes)."""
        b, t = x.shape[0], x.shape[1]
        feats = self.cnn(x.reshape(b * t, 1, x.shape[2], x.shape[3]))
        out: torch.Tensor = self.head(feats.reshape(b, t, -1))
        return out

    def forward_bytes(
        self, frames: torch.Tensor, steps: torch.Tensor, mean: float, std: float
    ) -> torch.Tensor:
        """:meth:`forward` of stored TBR bytes (batch, steps, h, w), normalised in the core.

        Training's input (:class:`dmt22.learn.data.PackedWindows`): window b holds `steps[b]`
        steps of its recording, the rest is padding (zeros, as :class:`StepWindows` pads).
        Equal to ``forward`` of the float32 window; the small CNN never keeps that float32
        input for the backward pass. Inference and ONNX take float frames (:meth:`forward`).
        """
        b, t = frames.shape[0], frames.shape[1]
        valid = (torch.arange(t)[None, :] < steps[:, None]).reshape(-1)
        flat = frames.reshape(b * t, 1, frames.shape[2], frames.shape[3])
        if isinstance(self.cnn, SmallCnn):
            feats = self.cnn.forward_bytes(flat, valid, mean, std)
        else:
            feats = self.cnn(_float_frames(flat, valid, (mean, std)))
        out: torch.Tensor = self.head(feats.reshape(b, t, -1))
        return out


def build(method: str, **options: Any) -> nn.Module:
    """Build the model of a method (``rn-roi`` or ``lrcn-tbr``) with its options."""
    model: nn.Module
    if method == "rn-roi":
        model = RnRoi(hidden=options.get("hidden", 64), inputs=options.get("inputs", 4))
    elif method == "lrcn-tbr":
        model = LrcnTbr(
            options.get("cnn", "small"),
            hidden=options.get("hidden", 64),
            alexnet_weights=options.get("alexnet_weights"),
            freeze_cnn=options.get("freeze_cnn", False),
        )
    else:
        raise Dmt22Error(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if options.get("freeze_lstm", False):
        freeze_lstm(model)
    return model


def freeze_lstm(model: nn.Module) -> None:
    """Stop training the BiLSTM of `model` (fine-tuning: only the output layer learns)."""
    head = getattr(model, "head", None)
    if not isinstance(head, BiLstmHead):
        raise Dmt22Error(f"{type(model).__name__} has no BiLSTM head to freeze")
    for param in head.lstm.parameters():
        param.requires_grad_(False)
