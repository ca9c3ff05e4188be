"""``dmt22 render``: the viewer's panels (:mod:`dmt22.view.panels`) as a video, one frame per step.

Each frame shows the raw events, the filtered events with the ROI box and the TBR frame side
by side, and below them the predicted label with the class probabilities as bars, the ground
truth and the % removed. A pause (a stretch of blank steps: no event, no ROI, a dark TBR frame)
is cut to its first :data:`MAX_BLANK` frames, unless asked to keep it: the next frame's time
shows the jump. ``.mp4`` is written by imageio-ffmpeg (its wheel ships ffmpeg), frame by
frame, and its frame size is checked against what libx264 takes (:func:`check_encoder`) before
the encoder starts; ``.gif`` by Pillow, which holds every frame until the file is written, so
a GIF's frames may hold at most :data:`MAX_GIF_BYTES` (:func:`check_gif`). The file appears
only when complete: an encoder that fails, writes nothing or runs out of memory is one
``Dmt22Error`` / ``LimitError`` and leaves no file. Needs ``dmt22[view]``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22._atomic import atomic_path
from dmt22.errors import Dmt22Error, LimitError
from dmt22.labels import CLASSES
from dmt22.view.panels import Panel, class_name

_STRIP = 104  # pixels of text and bars under the panels (with the panels: a multiple of 16)
_BOX = (255, 200, 0)
_BAR = (90, 200, 120)
_GAP = 4  # pixels between the panels
#: Blank frames a pause keeps (33: about 1 s at the default 33 fps); the rest are left out.
MAX_BLANK = 33
#: Most pixels of an .mp4 frame's side: libx264 refuses larger ("invalid width x height");
#: found by encoding 16 x 16,384 (written) and 16 x 16,400 (an empty file) frames.
MAX_MP4_SIDE = 16384
#: Most bytes of all a GIF's frames (RGB): Pillow holds every frame until it writes the file.
MAX_GIF_BYTES = 512 << 20


def frame_size(width: int, height: int, scale: int, *, filters: bool = True) -> tuple[int, int]:
    """(width, height) in pixels of the frame :func:`compose` draws for a `width` x `height` sensor.

    The panels (raw, filtered with `filters`, TBR) side by side with their gaps, the strip of
    text under them, both rounded up to 16 pixels.
    """
    tiles = 3 if filters else 2
    w = tiles * width * scale + (tiles - 1) * _GAP
    return -(-w // 16) * 16, -(-(height * scale + _STRIP) // 16) * 16


def check_encoder(source: str, width: int, height: int, kind: str, *, hint: str) -> None:
    """Refuse (LimitError) a `width` x `height` frame the encoder of `kind` (".mp4") cannot take.

    libx264 takes sides of at most :data:`MAX_MP4_SIDE` pixels (and even sides: frames are
    multiples of 16). `hint` says the way out.
    """
    side = max(width, height)
    if kind == ".mp4" and side > MAX_MP4_SIDE:
        raise LimitError(
            f"{source}: video frames of {width} x {height} pixels; the .mp4 encoder (libx264) "
            f"takes sides of at most {MAX_MP4_SIDE:,} pixels; {hint}",
            what="mp4 frame side",
            size=side,
            limit=MAX_MP4_SIDE,
        )


def check_gif(source: str, frames: int, frame_bytes: int) -> None:
    """Refuse (LimitError) a GIF of `frames` frames of `frame_bytes` each over MAX_GIF_BYTES."""
    size = frames * frame_bytes
    if size > MAX_GIF_BYTES:
        raise LimitError(
            f"{source}: a GIF holds all its frames until it is written, and {frames:,} frames "
            f"take {size:,} bytes, more than the {MAX_GIF_BYTES:,} it may hold; write an .mp4 "
            "(encoded frame by frame), or leave out --keep-pauses, or render a shorter recording",
            what="GIF frames",
            size=size,
            limit=MAX_GIF_BYTES,
        )


def _draw_box(img: npt.NDArray[np.uint8], roi: tuple[float, float, float], scale: int) -> None:
    x, y, side = (v * scale for v in roi)
    h, w = img.shape[:2]
    x0, y0 = max(round(x), 0), max(round(y), 0)
    x1, y1 = min(round(x + side), w - 1), min(round(y + side), h - 1)
    if x1 <= x0 or y1 <= y0:
        return
    for t in range(2):  # 2 px lines
        img[y0 + t, x0 : x1 + 1] = _BOX
        img[y1 - t, x0 : x1 + 1] = _BOX
        img[y0 : y1 + 1, x0 + t] = _BOX
        img[y0 : y1 + 1, x1 - t] = _BOX


def _scaled(img: npt.NDArray[np.uint8], scale: int) -> npt.NDArray[np.uint8]:
    if img.ndim == 2:  # a TBR frame, brightened for display: any set bit >= 64
        grey = np.where(img > 0, 64 + (img.astype(np.uint16) * 191) // 255, 0).astype(np.uint8)
        img = np.repeat(grey[:, :, None], 3, axis=2)
    return np.ascontiguousarray(img.repeat(scale, axis=0).repeat(scale, axis=1))


@functools.lru_cache(maxsize=4)
def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def compose(
    panel: Panel, *, scale: int = 2, classes: Sequence[str] = CLASSES
) -> npt.NDArray[np.uint8]:
    """One video frame (height, width, 3) of a panel; the size is a multiple of 16 pixels."""
    from PIL import Image, ImageDraw

    raw = _scaled(panel.raw, scale)
    tiles = [raw]
    if panel.filtered is not None:
        tiles.append(_scaled(panel.filtered, scale))
    if panel.roi is not None:
        _draw_box(tiles[-1], panel.roi, scale)
    tiles.append(_scaled(panel.tbr, scale))
    gap = np.full((tiles[0].shape[0], _GAP, 3), 60, np.uint8)
    top = np.concatenate([t for tile in tiles for t in (tile, gap)][:-1], axis=1)
    h, w = top.shape[:2]
    width = -(-w // 16) * 16
    height = -(-(h + _STRIP) // 16) * 16
    frame = np.zeros((height, width, 3), np.uint8)
    frame[:h, :w] = top
    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    big, small = _font(20), _font(14)
    names = ["raw events", "filtered events + ROI", "TBR frame"]
    if panel.filtered is None:
        names = ["events + ROI", "TBR frame"]
    tile_w = panel.raw.shape[1] * scale + _GAP
    for k, name in enumerate(names):
        draw.text((k * tile_w + 6, 4), name, fill=(255, 255, 0), font=small)
    y = h + 8
    label = (
        f"predicted {class_name(panel.predicted, classes)}"
        if panel.probabilities is not None
        else ""
    )
    if panel.truth >= 0:
        label += ("   " if label else "") + f"truth {class_name(panel.truth, classes)}"
    draw.text((8, y), label or "no model", fill=(255, 255, 255), font=big)
    info = f"t = {panel.start_us / 1e6:.2f} s   step {panel.step}"
    if panel.removed_percent == panel.removed_percent:  # not NaN
        info += f"   removed {panel.removed_percent:.0f} %"
    draw.text((8, y + 30), info, fill=(200, 200, 200), font=small)
    if panel.probabilities is not None:
        x0, bar_w = width // 2, (width // 2 - 16) // len(classes)
        for k, (name, p) in enumerate(zip(classes, panel.probabilities.tolist(), strict=True)):
            bx = x0 + k * bar_w
            full = _STRIP - 44
            draw.rectangle(
                (bx + 4, y + 4 + full * (1 - p), bx + bar_w - 4, y + 4 + full),
                fill=_BAR if k == panel.predicted else (110, 110, 110),
            )
            draw.text((bx + 4, y + full + 8), name, fill=(255, 255, 255), font=small)
    return np.asarray(img)


def write_video(
    panels: Iterable[Panel],
    out: str | os.PathLike[str],
    *,
    fps: float = 33.0,
    scale: int | None = None,
    classes: Sequence[str] = CLASSES,
    progress: Callable[[Panel], None] | None = None,
    max_blank: int | None = MAX_BLANK,
) -> int:
    """Write one frame per panel to `out` (.mp4 or .gif); return the number of frames.

    `scale` (pixels per sensor pixel) defaults to 2 for .mp4, 1 for .gif. A stretch of blank
    panels (:attr:`Panel.blank`, a pause) gives its first `max_blank` frames and no more (None:
    every panel a frame), so a 10-minute pause is about a second of video, not ten minutes;
    `progress` is called for every panel, shown or not. Panels are drawn and encoded one at
    a time, so memory does not grow with the recording. The file is written under a
    temporary name and renamed when complete; on an error nothing is left.
    """
    if max_blank is not None and max_blank < 0:
        raise Dmt22Error(f"max_blank must be >= 0 or None, got {max_blank}")
    path = Path(out)
    kind = path.suffix.lower()
    if kind not in (".mp4", ".gif"):
        raise Dmt22Error(f"{path}: the video must end in .mp4 or .gif")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: no such folder {path.parent}")
    if fps <= 0:
        raise Dmt22Error(f"fps must be > 0, got {fps}")
    s = scale or (2 if kind == ".mp4" else 1)
    n = blanks = 0
    # the encoder writes by name: into a private folder, moved into place when complete
    with atomic_path(path, suffix=kind) as tmp:
        writer = _Mp4(tmp, fps) if kind == ".mp4" else _Gif(tmp, fps)
        try:
            for panel in panels:
                blanks = blanks + 1 if panel.blank else 0
                if max_blank is None or blanks <= max_blank:
                    frame = compose(panel, scale=s, classes=classes)
                    if kind == ".gif":
                        check_gif(str(path), n + 1, frame.nbytes)
                    writer.append(frame)
                    n += 1
                if progress is not None:
                    progress(panel)
            writer.close()
        except MemoryError:
            raise LimitError(
                f"{path}: out of memory after {n:,} frames; render at a smaller --scale or "
                "to an .mp4, or a shorter recording",
                what="video frames",
                size=n,
                limit=n,
            ) from None
        finally:
            writer.close(failed=True)  # after an error (closed already otherwise): no file
        if n == 0:
            raise Dmt22Error("no steps to render (the recording has no events)")
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise Dmt22Error(f"{path}: the {kind[1:]} encoder wrote nothing")
    return n


def _encoder_error(path: Path, e: BaseException) -> Dmt22Error:
    """Return an encoder's failure (imageio-ffmpeg's many-line report) as one line."""
    first = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return Dmt22Error(f"{path.name}: the video encoder failed: {first}")


class _Mp4:
    """H.264 through imageio-ffmpeg's frame writer (its own ffmpeg binary)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = path, fps
        self._gen: Any = None

    def append(self, frame: npt.NDArray[np.uint8]) -> None:
        try:
            if self._gen is None:
                import imageio_ffmpeg

                h, w = frame.shape[:2]
                check_encoder(str(self.path), w, h, ".mp4", hint="render at a smaller scale")
                self._gen = imageio_ffmpeg.write_frames(
                    str(self.path), (w, h), fps=self.fps, codec="libx264", quality=7
                )
                self._gen.send(None)
            self._gen.send(np.ascontiguousarray(frame).tobytes())
        except (OSError, RuntimeError) as e:
            raise _encoder_error(self.path, e) from None

    def close(self, *, failed: bool = False) -> None:
        """Stop ffmpeg (and wait for it); a failure to finish is a Dmt22Error unless `failed`."""
        gen, self._gen = self._gen, None
        if gen is None:
            return
        try:
            gen.close()
        except (OSError, RuntimeError) as e:
            if not failed:
                raise _encoder_error(self.path, e) from None


class _Gif:
    """An animated GIF through imageio's Pillow plugin (it holds the frames until close)."""

    def __init__(self, path: Path, fps: float) -> None:
        import imageio.v2 as imageio

        self.path = path
        self._writer: Any = imageio.get_writer(
            path, format="GIF", mode="I", duration=1000 / fps, loop=0
        )

    def append(self, frame: npt.NDArray[np.uint8]) -> None:
        self._writer.append_data(frame)

    def close(self, *, failed: bool = False) -> None:
        """Write the file (not when `failed`: the frames are dropped), closing the writer once.

        Closed here on every path, so its ``__del__`` has nothing left to do (no traceback at
        exit); a writer that fails to write is a Dmt22Error unless `failed`.
        """
        writer, self._writer = self._writer, None
        if writer is None:
            return
        if failed:  # nothing to write: the output is thrown away
            getattr(writer.instance, "images_to_write", []).clear()
        try:
            writer.close()
        except (OSError, ValueError, RuntimeError, MemoryError) as e:
            if failed:
                return
            if isinstance(e, MemoryError):
                raise
            raise _encoder_error(self.path, e) from None
        finally:
            writer.closed = True  # its __del__ must not try again
            getattr(writer.instance, "images_to_write", []).clear()
