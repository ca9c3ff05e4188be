"""Render a recording's panels to a video (.mp4 or .gif).

Write a video, one frame per 30 ms step: raw events, filtered events with the ROI box and the
TBR frame side by side, the predicted label with the class probabilities (--model) and the
ground truth (--labels) written on each frame. mp4 through imageio-ffmpeg (no download), gif
through Pillow. A pause (steps with no event, no ROI and a dark TBR frame) gives about a second
of blank frames, not its whole length, unless --keep-pauses. Needs dmt22[view].
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, TextIO

from dmt22.cli.numeric import integer, real
from dmt22.cli.options import add_command
from dmt22.cli.view import add_recording_options, prepare
from dmt22.view.panels import MAX_FRAME_BYTES, check_step_bytes

__all__ = ["MAX_FRAME_BYTES", "add_parser", "run"]
#: Most pixels per sensor pixel (--scale).
MAX_SCALE = 16


def add_parser(sub: Any) -> None:
    """Add ``render`` to the ``dmt22`` subparsers."""
    r = add_command(sub, "render", __doc__)
    add_recording_options(r)
    r.add_argument("-o", "--output", required=True, metavar="OUT.mp4|OUT.gif")
    r.add_argument(
        "--fps",
        type=real(0.1, 1000),
        default=33.0,
        help="frames per second, 0.1 to 1000 (default 33)",
    )
    r.add_argument(
        "--scale",
        type=integer(1, MAX_SCALE),
        help=f"pixels per sensor pixel, 1 to {MAX_SCALE} (default 2 mp4, 1 gif); the frame may "
        f"hold at most {MAX_FRAME_BYTES >> 20} MiB",
    )
    r.add_argument(
        "--keep-pauses",
        action="store_true",
        help="a frame for every step of a pause too (default: a pause's first 33 blank "
        "frames, then the next step with something to show)",
    )
    r.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Write the video and print its length."""
    from dmt22._progress import Progress
    from dmt22.view.render import MAX_BLANK, write_video

    events, n, panels, filtering, _ = prepare(args, check=lambda w, h: _check_frame(args, w, h))
    if args.keep_pauses and Path(args.output).suffix.lower() == ".gif":
        # every step a frame, all held by the GIF writer: refused before the first is drawn
        from dmt22.view.render import check_gif, frame_size

        w, h = frame_size(events.width, events.height, args.scale or 1, filters=filtering)
        check_gif(args.recording, n, w * h * 3)
    with Progress(n, f"rendering {args.output}") as bar:
        frames = write_video(
            panels,
            args.output,
            fps=args.fps,
            scale=args.scale,
            progress=lambda p: bar.update(1),
            max_blank=None if args.keep_pauses else MAX_BLANK,
        )
    out.write(
        f"wrote {frames} frames ({frames / args.fps:.1f} s at {args.fps:g} fps) to {args.output}\n"
    )
    if frames < n:
        out.write(f"left out {n - frames} blank steps of pauses (--keep-pauses keeps them)\n")
    return 0


def _check_frame(args: argparse.Namespace, width: int, height: int) -> None:
    """Refuse (LimitError) the video of a `width` x `height` sensor before any work.

    Its frames (:func:`dmt22.view.render.frame_size`) may hold at most MAX_FRAME_BYTES, the
    rule ``dmt22 view`` follows too (:func:`dmt22.view.panels.check_step_bytes`), and must fit
    the encoder (:func:`dmt22.view.render.check_encoder`: libx264 takes sides of at most 16,384
    pixels; a GIF writer holds every frame, checked as they come).
    """
    from dmt22.view.render import check_encoder, frame_size

    kind = Path(args.output).suffix.lower()
    scale = args.scale or (1 if kind == ".gif" else 2)
    frame_w, frame_h = frame_size(width, height, scale, filters=getattr(args, "filters", True))
    check_step_bytes(
        args.recording,
        f"a {width} x {height} sensor at --scale {scale} makes video frames of "
        f"{frame_w} x {frame_h} pixels, which",
        frame_w * frame_h * 3,
        "choose a smaller --scale",
    )
    check_encoder(args.recording, frame_w, frame_h, kind, hint="choose a smaller --scale or .gif")
