"""Remove noise events with the paper's filter chain.

Filter an event file with the paper's chain and print what each filter removed. The file is read
and filtered in chunks, so any size works.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, TextIO

from dmt22 import io
from dmt22.cli.numeric import EVENTS, FIGURE, FIGURE_FORMATS, PNG_FIGURE, THREADS
from dmt22.cli.options import (
    add_command,
    add_filter_options,
    add_read_options,
    distinct_outputs,
    filter_config,
    read_options,
    write_json,
)
from dmt22.errors import Dmt22Error
from dmt22.filters.chain import FILTER_NAMES, FilterChain, FilterStats


def add_parser(sub: Any) -> None:
    """Add ``filter`` to the ``dmt22`` subparsers."""
    f = add_command(sub, "filter", __doc__, f"Reads and writes: {'; '.join(io.FORMATS.values())}.")
    f.add_argument("input", metavar="IN", help="event file to filter")
    f.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        help="write the kept events here (.aedat, .aedat4, .npz, .npy or .csv; the input's "
        "sensor is kept)",
    )
    f.add_argument("--json", action="store_true", help="print the statistics as JSON")
    f.add_argument(
        "--plot",
        type=FIGURE,
        metavar="FIG.png",
        help="draw cumulative and per-packet %% filtered curves (needs matplotlib); the "
        f"extension gives the format: {', '.join(FIGURE_FORMATS)}",
    )
    f.add_argument(
        "--threads",
        type=THREADS,
        default=None,
        help="threads to use (default: all cores; the output does not depend on it)",
    )
    f.add_argument(
        "--score",
        action="store_true",
        help="score against the file's origin column: signal kept, noise removed per kind",
    )
    f.add_argument(
        "--roc",
        type=PNG_FIGURE,
        metavar="FIG.png",
        help="with an origin column: sweep dt_ba_us and draw the ROC curve (needs matplotlib)",
    )
    f.add_argument(
        "--chunk-events",
        type=EVENTS,
        default=4_000_000,
        metavar="N",
        help="events read and filtered at a time (default 4,000,000)",
    )
    add_read_options(f)
    add_filter_options(f)
    f.set_defaults(run=run)


def format_stats(stats: FilterStats) -> str:
    """Format the statistics as a plain-text table."""
    t = stats.total
    n = t.events_in

    def pct(k: int) -> str:
        return f"{100 * k / n:5.1f} %" if n else "    - "

    rows = [f"{'filter':<21} {'first remover':>22} {'alone':>22}"]
    for name in FILTER_NAMES:
        if not stats.config[name]:
            rows.append(f"{name:<21} {'off':>22} {'off':>22}")
            continue
        first, alone = t.first_removed[name], t.alone_removed[name]
        rows.append(f"{name:<21} {first:>13,} {pct(first)} {alone:>13,} {pct(alone)}")
    rows.append(f"{'removed':<21} {t.events_removed:>13,} {pct(t.events_removed)}")
    rows.append(f"{'kept':<21} {t.events_kept:>13,} {pct(t.events_kept)}")
    rows.append(f"{'events in':<21} {n:>13,}   ({len(stats.packets)} packets)")
    return "\n".join(rows)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Filter the file (or score it, with ``--score`` / ``--roc``)."""
    distinct_outputs(("-o", args.output), ("--plot", args.plot), ("--roc", args.roc))
    if args.score or args.roc is not None:
        return _score(args, out)
    # Stream: chunks in, chunks out, so a file larger than memory works (AEDAT 2.0 and CSV
    # outputs are written as they come; npz and npy are gathered and written at the end). The
    # input is opened once; the sensor (size and name) goes from it to the output.
    with io.open(args.input, **read_options(args)) as reader:
        width, height = reader.sensor
        chain = FilterChain(width, height, **filter_config(args))
        writer = (
            io.EventWriter(args.output, chip=args.chip, like=reader)
            if args.output is not None
            else None
        )
        t_first = t_last = None
        try:
            for chunk in reader.chunks(chunk_events=args.chunk_events):
                kept = chain.push(chunk, threads=args.threads)
                if len(chunk):
                    t_first = int(chunk.t[0]) if t_first is None else t_first
                    t_last = int(chunk.t[-1])
                if writer is not None:
                    writer.write(kept)
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
        if writer is not None:
            writer.close()
    stats = chain.stats
    if args.plot is not None:
        from dmt22.view import plots

        plots.filter_curves(
            stats,
            args.plot,
            title=f"{Path(args.input).name}: {stats.total.percent_removed:.1f} % removed",
        )
    if args.json:
        return write_json(stats.to_dict(), out)
    duration = (t_last - t_first) / 1e6 if t_first is not None and t_last is not None else 0
    out.write(f"{args.input}: {width} x {height}, {duration:.3f} s\n")
    out.write(format_stats(stats) + "\n")
    if writer is not None:
        out.write(f"wrote {writer.events_written:,} events to {args.output}\n")
    if args.plot is not None:
        out.write(f"wrote {args.plot}\n")
    return 0


def _score(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22.denoise import scoring

    with io.open(args.input, **read_options(args)) as reader:
        events = reader.read()
        origin = reader.extra.get("origin")
    if origin is None:
        raise Dmt22Error(
            f"{args.input}: --score and --roc need an origin column (a dmt22 .npz as "
            "dmt22 synth writes it)"
        )
    config = filter_config(args)
    s = scoring.score(events, origin, **config)
    result: dict[str, Any] = {
        "tpr": s.tpr,
        "tnr": s.tnr,
        "per_origin": s.per_origin,
        "counts": s.counts,
    }
    if args.roc is not None:
        from dmt22.denoise import metrics
        from dmt22.view import plots

        fixed = {k: v for k, v in config.items() if k != "dt_ba_us"}
        curve = metrics.roc(events, origin, "chain", **fixed)
        plots.roc_curve(
            curve,
            args.roc,
            title=f"{Path(args.input).name}: sweep of dt_ba_us, AUC {curve.auc:.3f}",
        )
        result["roc"] = {
            "sweep": curve.parameter,
            "values": curve.values,
            "tpr": curve.tpr.tolist(),
            "fpr": curve.fpr.tolist(),
            "auc": curve.auc,
        }
    if args.json:
        return write_json(result, out)
    out.write(
        f"{args.input}: signal kept (TPR) {100 * s.tpr:.1f} %, noise removed (TNR) "
        f"{100 * s.tnr:.1f} %\n"
    )
    for name, (n, _k) in s.counts.items():
        what = "kept" if name == "signal" else "removed"
        share = s.per_origin[name]
        text = "-" if n == 0 else f"{100 * share:5.1f} % {what}"
        out.write(f"  {name:<8} {n:>10,} events  {text}\n")
    if args.roc is not None:
        out.write(f"wrote {args.roc} (AUC {result['roc']['auc']:.3f})\n")
    return 0
