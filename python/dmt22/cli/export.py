"""Export a trained fold to ONNX with its preprocessing in the metadata.

Write the best model of a fold as ONNX (dynamic batch and steps) with the classes, step,
features, filters, sensor and normalisation in its metadata; checks onnxruntime against torch
(max |logit difference| < 1e-4).
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.options import add_command


def add_parser(sub: Any) -> None:
    """Add ``export`` to the ``dmt22`` subparsers."""
    x = add_command(sub, "export", __doc__)
    x.add_argument("run_dir", metavar="RUN", help="run folder")
    x.add_argument("--output", "-o", required=True, metavar="MODEL.onnx")
    x.add_argument("--fold", help="which fold's model (default: the first)")
    x.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    x.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Export the fold's model and print what was written."""
    from dmt22.learn.export import export, fold_checkpoint

    summary = export(fold_checkpoint(args.run_dir, args.fold), args.output, check=not args.no_check)
    diff = summary.get("max_abs_diff")
    check = f", onnxruntime vs torch max |diff| {diff:.2e}" if diff is not None else ""
    out.write(f"wrote {args.output} ({summary['bytes']:,} bytes, {summary['method']}{check})\n")
    return 0
