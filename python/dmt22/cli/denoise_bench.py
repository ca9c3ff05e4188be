"""Score the filter chain against STCF, BAF, DWF (and dv-processing) on labelled data.

For every input and method: ROC and AUC over the method's main parameter, TPR / TNR / precision
/ BR / SNR at its defaults, MESR of the kept events and throughput. A synthetic corpus folder or
a dmt22 .npz with an origin column is scored against its ground truth; any other event file is a
real recording: leak and shot noise are injected and labelled (DND21's protocol) and its MESR is
measured without labels. Writes report.md, results.json, roc.png, mesr.png and throughput.png.
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.numeric import EVENTS, SEED, integer, real
from dmt22.cli.options import add_command, add_read_options, comma_list, read_options
from dmt22.errors import Dmt22Error

# An injected noise rate in Hz per pixel: the paper's cases are 0.1 to 5; 100 Hz on every pixel
# is already far more noise than signal. A negative rate passes the type, so that the bench
# says which rate it refuses (exit 1).
_RATE = real(-100, 100, " Hz")


def add_parser(sub: Any) -> None:
    """Add ``denoise-bench`` to the ``dmt22`` subparsers."""
    d = add_command(sub, "denoise-bench", __doc__)
    d.add_argument("inputs", nargs="+", metavar="INPUT", help="corpus folders or event files")
    d.add_argument("--out", "-o", required=True, metavar="DIR", help="folder to write")
    d.add_argument(
        "--methods",
        default="chain,stcf,baf,dwf",
        help="comma-separated: chain, stcf, baf, dwf, dv-ba (dv-processing's "
        "BackgroundActivityNoiseFilter; added by default when installed)",
    )
    d.add_argument(
        "--subsample",
        type=comma_list(integer(1, 1024), "integers"),
        default=[2, 4],
        metavar="S,...",
        help="the chain's subsample values, one variant each (default 2,4)",
    )
    d.add_argument(
        "--leak-hz",
        type=_RATE,
        default=0.2,
        help="injected leak, Hz per pixel, at most 100 (default 0.2)",
    )
    d.add_argument(
        "--shot-hz",
        type=comma_list(_RATE, "numbers"),
        default=[0.1, 1.0, 5.0],
        metavar="HZ,...",
        help="injected shot noise, Hz per pixel, at most 100, one case per value (default 0.1,1,5)",
    )
    d.add_argument("--seed", type=SEED, default=0, help="noise seed (default 0)")
    d.add_argument(
        "--packet-events", type=EVENTS, default=30_000, help="MESR packet (events, default 30000)"
    )
    d.add_argument("--no-figures", action="store_true", help="skip the figures (no matplotlib)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    add_read_options(d)
    d.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Score every method on every input and write the report."""
    from dmt22.denoise import bench as denoise_bench

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if args.methods == "chain,stcf,baf,dwf" and denoise_bench.dv_available():
        methods.append("dv-ba")
    if args.packet_events < 2:
        raise Dmt22Error(f"--packet-events must be >= 2, got {args.packet_events}")
    results = denoise_bench.run(
        args.inputs,
        args.out,
        methods=methods,
        subsamples=args.subsample,
        leak_hz=args.leak_hz,
        shot_hz=args.shot_hz,
        seed=args.seed,
        packet_events=args.packet_events,
        figures=not args.no_figures,
        progress=not args.quiet,
        read=read_options(args),
    )
    out.write(
        f"scored {len(results['cases'])} method x recording cases; wrote {args.out}/report.md\n"
    )
    return 0
