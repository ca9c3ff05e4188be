"""Render a recording's panels to a video (.mp4 or .gif).

Write a video, one frame per 30 ms step: raw events, filtered events with the ROI box and the
TBR frame side by side, the predicted label with the class probabilities (--model) and the
ground truth (--labels) written on each frame. mp4 through imageio-ffmpeg (no download), gif
through Pillow. A pause (steps with no event, no ROI and a dark TBR frame) gives about a second
of blank frames, not its whole length, unless --keep-pauses. Needs dmt22[view].
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.options import add_command
from dmt22.cli.view import add_recording_options, prepare


def add_parser(sub: Any) -> None:
    """Add ``render`` to the ``dmt22`` subparsers."""
    r = add_command(sub, "render", __doc__)
    add_recording_options(r)
    r.add_argument("-o", "--output", required=True, metavar="OUT.mp4|OUT.gif")
    r.add_argument("--fps", type=float, default=33.0, help="frames per second (default 33)")
    r.add_argument("--scale", type=int, help="pixels per sensor pixel (default 2 mp4, 1 gif)")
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

    _, n, panels, _, _ = prepare(args)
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
