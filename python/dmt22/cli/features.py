"""Compute ROI features or TBR frames of an event file.

Compute the classifiers' inputs: hand-ROI features every --step-us (centre x, centre y, side, %
active pixels) or TBR frames, and save them as .npz (times_us plus features or frames).
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

import numpy as np

from dmt22 import features, io
from dmt22.cli.numeric import BYTES, PNG_FIGURE, STEP_US, integer
from dmt22.cli.options import (
    add_command,
    add_keyword_options,
    add_read_options,
    distinct_outputs,
    read_options,
)
from dmt22.errors import LimitError, prefixed


def add_parser(sub: Any) -> None:
    """Add ``features`` to the ``dmt22`` subparsers."""
    ft = add_command(sub, "features", __doc__)
    ft.add_argument("input", metavar="IN", help="event file")
    ft.add_argument("--kind", choices=["roi", "tbr"], required=True, help="what to compute")
    ft.add_argument("-o", "--output", metavar="OUT.npz", help="write times_us and the result")
    ft.add_argument(
        "--plot",
        type=PNG_FIGURE,
        metavar="FIG.png",
        help="ROI: count frames with the ROI square; TBR: a grid of frames",
    )
    ft.add_argument(
        "--filter",
        action="store_true",
        help="apply the default filter chain first (as the classifiers do)",
    )
    add_keyword_options(ft, features.roi, {"step_us": "ROI step in us"}, {"step_us": STEP_US})
    add_keyword_options(
        ft,
        features.tbr,
        {"dt_bin_us": "TBR bin in us", "bits": "TBR bins per frame, 1 to 8"},
        {"dt_bin_us": STEP_US, "bits": integer(1, 8)},
    )
    ft.add_argument("--crop", choices=["alexnet"], help="TBR: crop/pad to AlexNet's 227 x 227")
    add_read_options(ft)
    ft.add_argument(
        "--max-bytes",
        type=BYTES,
        metavar="N",
        help="most bytes of features or frames to make (default 1 GiB); past it the command "
        "stops with an error before allocating",
    )
    ft.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Compute, save and draw the features."""
    from dmt22 import filters

    distinct_outputs(("-o", args.output), ("--plot", args.plot))
    events = io.read(args.input, **read_options(args))
    if args.filter:
        events = filters.apply(events)
    result: Any
    try:
        if args.kind == "roi":
            times, result = features.roi(events, args.step_us, max_bytes=args.max_bytes)
            key = "features"
        else:
            times, result = features.tbr(
                events,
                dt_bin_us=args.dt_bin_us,
                bits=args.bits,
                crop=args.crop,
                max_bytes=args.max_bytes,
            )
            key = "frames"
    except LimitError as e:
        raise prefixed(e, f"{args.input} (--max-bytes)") from None
    if args.output is not None:
        from dmt22._atomic import atomic_output

        with atomic_output(args.output) as f:
            np.savez(f, times_us=times, **{key: result})
    if args.plot is not None:
        from dmt22.view import plots

        if args.kind == "roi":
            plots.roi_frames(events, times, result, args.plot, step_us=args.step_us)
        else:
            plots.tbr_grid(times, result, args.plot)
    shape = " x ".join(str(v) for v in result.shape)
    out.write(f"{args.input}: {len(events):,} events -> {args.kind} {shape}\n")
    for what, path in (("wrote", args.output), ("drew", args.plot)):
        if path is not None:
            out.write(f"{what} {path}\n")
    return 0
