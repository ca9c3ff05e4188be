"""How fast dmt22 runs here: read, filters, features, classify.

Time dmt22 on a synthetic stream of ~18 M events (20 copies of a 25 s recording; --quick: 4
copies, 3 runs): reading AEDAT 2.0, the filters on 1 and all threads, TBR and ROI features, and
with --model a 25 s recording classified end to end. Median and best of the runs, with the CPU
model and the filter kernel that ran (AVX-512, AVX2 or portable; DMT22_KERNEL=portable,
avx2 or avx512 forces one, and one the CPU lacks falls back, saying so). Peers side by side:
benches/peers.py.
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.numeric import integer
from dmt22.cli.options import add_command, write_json
from dmt22.errors import Dmt22Error


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the ``dmt22`` subparsers."""
    b = add_command(sub, "bench", __doc__)
    b.add_argument("--quick", action="store_true", help="~3.6 M events, 3 runs")
    # 0 passes the type, so that the command says why it is refused (exit 1)
    b.add_argument(
        "--runs", type=integer(0, 1000), default=5, help="timed runs per case (default 5)"
    )
    b.add_argument("--model", metavar="MODEL.onnx", help="also time classification")
    b.add_argument("--json", action="store_true", help="print the rows as JSON")
    b.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Time the cases and print the table."""
    import os
    import platform

    import numpy as np

    from dmt22 import __version__
    from dmt22.run import bench

    if args.runs < 1:
        raise Dmt22Error("--runs must be >= 1")
    rows = bench.run(quick=args.quick, runs=args.runs, model=args.model)
    if args.json:
        return write_json(rows, out, indent=1)
    out.write(
        f"dmt22 {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores\nCPU {bench.cpu_model()}; {bench.filter_kernel_line()}\n"
        f"{bench.table(rows)}\n"
    )
    return 0
