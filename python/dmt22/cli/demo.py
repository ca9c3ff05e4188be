"""The whole system end to end on the built-in synthetic data, with a report.

Generate a synthetic corpus, filter it, train RN-ROI leave-one-subject-out with and without
filters (and a short LRCN-TBR run), evaluate, export ONNX, classify a held-out recording through
the live path, and write DIR/report.md with figures. About 3.5 minutes on 2 cores; --quick under
1. Needs dmt22[train,onnx,plot].
"""

from __future__ import annotations

import argparse
import time
from typing import Any, TextIO

from dmt22.cli.numeric import SEED
from dmt22.cli.options import add_command, require


def add_parser(sub: Any) -> None:
    """Add ``demo`` to the ``dmt22`` subparsers."""
    d = add_command(sub, "demo", __doc__)
    d.add_argument("--out", "-o", default="dmt22-demo", metavar="DIR", help="default ./dmt22-demo")
    d.add_argument("--quick", action="store_true", help="a smaller corpus, RN-ROI only")
    d.add_argument("--seed", type=SEED, default=0, help="seed (default 0)")
    d.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Run the demo and print where its report is."""
    require("the demo", "train,onnx,plot", "matplotlib", "onnxruntime", "torch")
    from dmt22.learn import demo

    start = time.perf_counter()
    report = demo.run(args.out, quick=args.quick, seed=args.seed, log=out)
    out.write(f"wrote {report} in {time.perf_counter() - start:.0f} s\n")
    return 0
