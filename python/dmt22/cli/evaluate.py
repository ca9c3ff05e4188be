"""Metrics and a markdown report with figures for trained runs.

Accuracy, per-class precision / recall / F1 and the confusion matrix of each run's test
predictions, mean ± std over folds; writes OUT/report.md, OUT/metrics.json and figures (pass the
filtered and the unfiltered run together to compare them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, TextIO

from dmt22._paths import each_once
from dmt22.cli.options import add_command, write_json
from dmt22.errors import Dmt22Error


def add_parser(sub: Any) -> None:
    """Add ``evaluate`` to the ``dmt22`` subparsers."""
    e = add_command(sub, "evaluate", __doc__)
    e.add_argument("runs", nargs="+", metavar="RUN", help="run folders (dmt22 train --out)")
    e.add_argument(
        "--out",
        "-o",
        metavar="DIR",
        help="report folder (default: RUN/report; for runs in one folder, that folder's report)",
    )
    e.add_argument("--no-plots", action="store_true", help="no figures (no matplotlib needed)")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Evaluate the runs, write the report and print one line per run."""
    from dmt22.learn.evaluate import load_run
    from dmt22.learn.report import write_report

    paths = [Path(r) for r in args.runs]
    # a grid's report folder sits beside its runs, so `dmt22 evaluate DIR/*` meets it again
    reports = [p for p in paths if (p / "report.md").is_file() and not (p / "run.json").exists()]
    for p in reports:
        sys.stderr.write(f"skipping {p}: an evaluation report, not a run\n")
    paths = [p for p in paths if p not in reports]
    if not paths:
        raise Dmt22Error("no run folders given (dmt22 train --out writes one)")
    each_once(paths, "run")  # a run given twice would be pooled twice into the results table
    results = [load_run(p) for p in paths]
    shared = len(paths) > 1 and len({p.resolve().parent for p in paths}) == 1
    default = paths[0].parent / "report" if shared else paths[0] / "report"
    folder = Path(args.out) if args.out else default
    report = write_report(results, folder, figures=not args.no_plots)
    if args.json:
        return write_json([r.summary() for r in results], out, indent=1)
    for r in results:
        s = r.summary()
        out.write(
            f"{r.name}: accuracy {100 * s['accuracy_mean']:.2f} ± {100 * s['accuracy_std']:.2f} %, "
            f"macro F1 {100 * s['macro_f1_mean']:.2f} ± {100 * s['macro_f1_std']:.2f} % "
            f"over {len(s['folds'])} folds\n"
        )
    out.write(f"wrote {report}\n")
    return 0
