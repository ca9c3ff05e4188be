"""The ``dmt22`` command line. Every subcommand has ``--help``; ``main`` is testable in-process."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from dmt22 import __version__, io
from dmt22.filters import FILTER_NAMES, FilterChain, FilterStats

_SWITCH_HELP = {
    "first_event": "First Event filter (removes a cell's first event)",
    "background_activity": "Background Activity filter (needs support within dt_ba)",
    "hot_pixel": "Hot Pixel filter (removes a repeat of the cell's last pixel)",
    "refractory": "Refractory filter (removes events within dt_refr of the cell's last)",
    "polarity": "Polarity filter (needs an opposite-polarity neighbour within dt_pol)",
}


def _add_filter_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("filter options (defaults: the paper's chain)")
    g.add_argument(
        "--subsample",
        "-s",
        type=int,
        default=4,
        metavar="S",
        help="cell side in pixels, a power of two (default 4)",
    )
    g.add_argument(
        "--dt-ba-us",
        type=int,
        default=1500,
        metavar="US",
        help="Background Activity support time in us (default 1500)",
    )
    g.add_argument(
        "--dt-refr-us",
        type=int,
        default=10,
        metavar="US",
        help="refractory period in us (default 10)",
    )
    g.add_argument(
        "--dt-pol-us",
        type=int,
        default=5000,
        metavar="US",
        help="polarity support time in us (default 5000)",
    )
    g.add_argument(
        "--hot-pixel-rule",
        choices=["same-pixel", "paper-literal"],
        default="same-pixel",
        help="hot pixel test (default same-pixel)",
    )
    g.add_argument(
        "--packet-us",
        type=int,
        default=30000,
        metavar="US",
        help="statistics packet length in us (default 30000)",
    )
    for name in FILTER_NAMES:
        flag = name.replace("_", "-")
        default = name != "polarity"
        g.add_argument(
            f"--{flag}",
            dest=name,
            action=argparse.BooleanOptionalAction,
            default=default,
            help=f"{_SWITCH_HELP[name]} (default {'on' if default else 'off'})",
        )


def _filter_config(args: argparse.Namespace) -> dict[str, Any]:
    config: dict[str, Any] = {
        "subsample": args.subsample,
        "dt_ba_us": args.dt_ba_us,
        "dt_refr_us": args.dt_refr_us,
        "dt_pol_us": args.dt_pol_us,
        "hot_pixel_rule": args.hot_pixel_rule,
        "packet_us": args.packet_us,
    }
    config.update({name: getattr(args, name) for name in FILTER_NAMES})
    return config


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


def _cmd_filter(args: argparse.Namespace, out: TextIO) -> int:
    events = io.read(args.input, width=args.width, height=args.height)
    chain = FilterChain(events.width, events.height, **_filter_config(args))
    kept = chain.process(events, threads=args.threads)
    stats = chain.stats
    if args.output is not None:
        io.write(args.output, kept)
    if args.plot is not None:
        from dmt22 import plots

        plots.filter_curves(
            stats,
            args.plot,
            title=f"{Path(args.input).name}: {stats.total.percent_removed:.1f} % removed",
        )
    if args.json:
        json.dump(stats.to_dict(), out)
        out.write("\n")
    else:
        out.write(
            f"{args.input}: {events.width} x {events.height}, {events.duration_us / 1e6:.3f} s\n"
        )
        out.write(format_stats(stats) + "\n")
        if args.output is not None:
            out.write(f"wrote {len(kept):,} events to {args.output}\n")
        if args.plot is not None:
            out.write(f"wrote {args.plot}\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``dmt22``."""
    parser = argparse.ArgumentParser(
        prog="dmt22",
        description="Recognise assembly primitives from event-camera data: filters, features, "
        "classifiers (Duarte & Neto).",
    )
    parser.add_argument("--version", action="version", version=f"dmt22 {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    f = sub.add_parser(
        "filter",
        help="remove noise events with the paper's filter chain",
        description="Filter an event file with the paper's chain and print what each filter "
        f"removed. Reads and writes: {', '.join(f'{k} ({v})' for k, v in io.FORMATS.items())}.",
    )
    f.add_argument("input", metavar="IN", help="event file to filter")
    f.add_argument("-o", "--output", metavar="OUT", help="write the kept events here")
    f.add_argument("--json", action="store_true", help="print the statistics as JSON")
    f.add_argument(
        "--plot",
        metavar="FIG.png",
        help="draw cumulative and per-packet %% filtered curves (needs matplotlib)",
    )
    f.add_argument("--width", type=int, help="sensor width in pixels (default: from the file)")
    f.add_argument("--height", type=int, help="sensor height in pixels (default: from the file)")
    f.add_argument(
        "--threads",
        type=int,
        default=None,
        help="threads to use (default: all cores; the output does not depend on it)",
    )
    _add_filter_options(f)
    f.set_defaults(run=_cmd_filter)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.run(args, sys.stdout)
    except (ValueError, OSError, ImportError) as e:
        print(f"dmt22 {args.command}: error: {e}", file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    sys.exit(main())
