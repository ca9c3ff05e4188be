"""The ``dmt22`` command line. Every subcommand has ``--help``; ``main`` is testable in-process."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from dmt22 import __version__, io
from dmt22.errors import LimitError, prefixed
from dmt22.events import Events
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
        "step_us": args.packet_us,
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


def _origin_of(path: str) -> Any:

    if io.detect_format(path) != "npz":
        raise ValueError(f"{path}: --score and --roc need a dmt22 .npz with an origin column")
    with np.load(path) as data:
        if "origin" not in data:
            raise ValueError(
                f"{path}: --score and --roc need an origin column (dmt22 synth writes one)"
            )
        return data["origin"]


def _cmd_score(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import scoring

    events = io.read(args.input, width=args.width, height=args.height, chip=args.chip)
    origin = _origin_of(args.input)
    config = _filter_config(args)
    s = scoring.score(events, origin, **config)
    result: dict[str, Any] = {
        "tpr": s.tpr,
        "tnr": s.tnr,
        "per_origin": s.per_origin,
        "counts": s.counts,
    }
    if args.roc is not None:
        from dmt22 import plots

        curve = scoring.roc(events, origin, **{k: v for k, v in config.items() if k != "dt_ba_us"})
        plots.roc_curve(
            curve,
            args.roc,
            title=f"{Path(args.input).name}: sweep of dt_ba_us, AUC {curve.auc:.3f}",
        )
        result["roc"] = {
            "sweep": curve.sweep,
            "values": curve.values,
            "tpr": curve.tpr.tolist(),
            "fpr": curve.fpr.tolist(),
            "auc": curve.auc,
        }
    if args.json:
        json.dump(result, out)
        out.write("\n")
        return 0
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


def _cmd_filter(args: argparse.Namespace, out: TextIO) -> int:
    if args.score or args.roc is not None:
        return _cmd_score(args, out)
    # Stream: chunks in, chunks out, so a file larger than memory works (AEDAT 2.0 and CSV
    # outputs are written as they come; npz and npy are gathered and written at the end).
    stream = _stream_arg(args.stream)
    chunks = io.iter_chunks(
        args.input, chunk_events=args.chunk_events, chip=args.chip, stream=stream
    )
    first = next(chunks, None)
    # The sensor (size and name) goes from the input to the output, also with no events.
    in_fmt = io.detect_format(args.input)
    in_chip = None
    if first is None or in_fmt in ("aedat2", "aedat3", "aedat4"):
        in_width, in_height, in_chip = io.sensor_of(args.input, chip=args.chip, stream=stream)
    else:
        in_width, in_height = first.sensor
    width, height = args.width or in_width, args.height or in_height
    out_chip = args.chip
    to_aedat4 = args.output is not None and Path(args.output).suffix.lower() == ".aedat4"
    if out_chip is None and (in_fmt in ("aedat2", "aedat3") or to_aedat4):
        out_chip = in_chip  # a jAER chip name, or any name for AEDAT 4's source
    chain = FilterChain(width, height, **_filter_config(args))
    writer = (
        io.EventWriter(args.output, chip=out_chip, width=width, height=height)
        if args.output is not None
        else None
    )
    n_in = 0
    t_first = t_last = None
    try:
        for chunk in itertools.chain([first] if first is not None else [], chunks):
            if (args.width or args.height) and chunk.sensor != (width, height):
                chunk = Events(*chunk.columns(), width, height)
            kept = chain.push(chunk, threads=args.threads)
            n_in += len(chunk)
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
        duration = (t_last - t_first) / 1e6 if t_first is not None and t_last is not None else 0
        out.write(f"{args.input}: {width} x {height}, {duration:.3f} s\n")
        out.write(format_stats(stats) + "\n")
        if writer is not None:
            out.write(f"wrote {writer.events_written:,} events to {args.output}\n")
        if args.plot is not None:
            out.write(f"wrote {args.plot}\n")
    return 0


_STREAM_HELP = (
    "AEDAT 4: the event stream to read, by id or originalOutputName (default: the first EVTS)"
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``dmt22``."""
    parser = argparse.ArgumentParser(
        prog="dmt22",
        description="Recognise assembly primitives from event-camera data: filters, features, "
        "classifiers (Duarte & Neto).",
    )
    parser.add_argument("--version", action="version", version=f"dmt22 {__version__}")
    parser.add_argument("--debug", action="store_true", help="on an error, show the full traceback")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    f = sub.add_parser(
        "filter",
        help="remove noise events with the paper's filter chain",
        description="Filter an event file with the paper's chain and print what each filter "
        f"removed. Reads and writes: {'; '.join(io.FORMATS.values())}. The file is read and "
        "filtered in chunks, so any size works.",
    )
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
    f.add_argument(
        "--score",
        action="store_true",
        help="score against the file's origin column: signal kept, noise removed per kind",
    )
    f.add_argument(
        "--roc",
        metavar="FIG.png",
        help="with an origin column: sweep dt_ba_us and draw the ROC curve (needs matplotlib)",
    )
    f.add_argument(
        "--chip",
        help="AEDAT 2.0: the chip when the header names none (DAVIS240C, DAVIS346, DVS128); "
        "also the chip written",
    )
    f.add_argument("--stream", help=_STREAM_HELP)
    f.add_argument(
        "--chunk-events",
        type=int,
        default=4_000_000,
        metavar="N",
        help="events read and filtered at a time (default 4,000,000)",
    )
    _add_filter_options(f)
    f.set_defaults(run=_cmd_filter)

    y = sub.add_parser(
        "synth",
        help="write the synthetic DMT22-like corpus",
        description="Write the synthetic corpus in the DMT22 layout (subject<k>/<setup>/"
        "<object>_<take>.npz with a per-event origin column, _labels.csv, corpus.json): 5 "
        "subjects, subject 5 also with the mirrored left-sided setup, 3 objects, 4 takes = "
        "72 recordings. Deterministic for a seed.",
    )
    y.add_argument("output", metavar="OUT", nargs="?", help="folder to write (created)")
    y.add_argument(
        "--preview",
        metavar="FIG.png",
        help="draw frames of one recording (the first of the corpus) with their labels",
    )
    y.add_argument("--subjects", type=int, default=5, help="subjects (default 5)")
    y.add_argument("--takes", type=int, default=4, help="takes per object (default 4)")
    y.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    y.add_argument(
        "--duration-s", type=float, default=25.0, help="recording length (s, default 25)"
    )
    y.add_argument("--threads", type=int, default=None, help="threads (default: all cores)")
    y.add_argument(
        "--format",
        choices=["npz", "aedat2"],
        default="npz",
        help="npz (with the origin column) or jAER AEDAT 2.0 (origins in _origin.npy)",
    )
    y.set_defaults(run=_cmd_synth)

    ft = sub.add_parser(
        "features",
        help="compute ROI features or TBR frames of an event file",
        description="Compute the classifiers' inputs: hand-ROI features every --dt-us (centre x, "
        "centre y, side, %% active pixels) or TBR frames, and save them as .npz (times_us plus "
        "features or frames).",
    )
    ft.add_argument("input", metavar="IN", help="event file")
    ft.add_argument("--kind", choices=["roi", "tbr"], required=True, help="what to compute")
    ft.add_argument("-o", "--output", metavar="OUT.npz", help="write times_us and the result")
    ft.add_argument(
        "--plot",
        metavar="FIG.png",
        help="ROI: count frames with the ROI square; TBR: a grid of frames",
    )
    ft.add_argument(
        "--filter",
        action="store_true",
        help="apply the default filter chain first (as the classifiers do)",
    )
    ft.add_argument("--dt-us", type=int, default=30_000, help="ROI step (us, default 30000)")
    ft.add_argument("--dt-bin-us", type=int, default=3750, help="TBR bin (us, default 3750)")
    ft.add_argument("--bits", type=int, default=8, help="TBR bins per frame (default 8)")
    ft.add_argument("--crop", choices=["alexnet"], help="TBR: crop/pad to AlexNet's 227 x 227")
    ft.add_argument("--chip", help="AEDAT: the chip when the header names none")
    ft.add_argument(
        "--max-bytes",
        type=int,
        metavar="N",
        help="most bytes of features or frames to make (default 1 GiB); past it the command "
        "stops with an error before allocating",
    )
    ft.set_defaults(run=_cmd_features)

    i = sub.add_parser(
        "info",
        help="describe an event file",
        description="Print an event file's format, sensor, event count, duration and rate "
        "(AEDAT 2.0: also the chip, header, skipped records and timestamp wraps).",
    )
    i.add_argument("input", metavar="FILE", help="event file")
    i.add_argument("--json", action="store_true", help="print as JSON")
    i.add_argument("--chip", help="AEDAT 2.0: the chip when the header names none")
    i.add_argument("--width", type=int, help="EVT, HDF5: sensor width when the file has none")
    i.add_argument("--height", type=int, help="EVT, HDF5: sensor height when the file has none")
    i.add_argument("--stream", help=_STREAM_HELP)
    i.set_defaults(run=_cmd_info)

    from dmt22 import cli_denoise, cli_grid, cli_infer, cli_models, cli_view

    cli_models.add_parsers(sub)
    cli_infer.add_parsers(sub)
    cli_grid.add_parsers(sub)
    cli_view.add_parsers(sub)
    cli_denoise.add_parsers(sub)
    return parser


def _cmd_synth(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import synth

    if args.subjects < 1 or args.takes < 1 or args.duration_s <= 0:
        raise ValueError("--subjects and --takes must be >= 1 and --duration-s > 0")
    if args.output is None and args.preview is None:
        raise ValueError("give a folder to write the corpus to, or --preview FIG.png")
    if args.output is None:
        return _synth_preview(args, out)
    start = time.perf_counter()

    def progress(done: int, total: int, path: str) -> None:
        bar = "#" * (30 * done // total)
        sys.stderr.write(f"\r[{bar:<30}] {done}/{total} {path:<45}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    root = synth.write_corpus(
        args.output,
        subjects=args.subjects,
        takes=args.takes,
        seed=args.seed,
        duration_s=args.duration_s,
        threads=args.threads,
        format=args.format,
        progress=progress,
    )
    manifest = json.loads((root / "corpus.json").read_text())
    n = sum(r["events"] for r in manifest["recordings"])
    out.write(
        f"wrote {len(manifest['recordings'])} recordings, {n:,} events, to {root} "
        f"in {time.perf_counter() - start:.1f} s\n"
    )
    if args.preview is not None:
        from dmt22 import labels, plots

        first = manifest["recordings"][0]
        origin = np.load(root / first.get("origin", first["path"]))
        origin = origin["origin"] if isinstance(origin, np.lib.npyio.NpzFile) else origin
        events = io.read(root / first["path"])
        segments = labels.read_labels(root / first["labels"])
        plots.preview(events, segments, args.preview, origin=origin, title=first["path"])
        out.write(f"wrote {args.preview}\n")
    return 0


def _synth_preview(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import plots, synth

    subject = synth.Subject.make(1, np.random.default_rng([args.seed, 99]))
    rec = synth.make_recording(
        subject, "right", "wii_remote", 1, seed=args.seed, duration_s=args.duration_s
    )
    plots.preview(
        rec.events,
        rec.labels,
        args.preview,
        origin=rec.origin,
        title=f"synthetic subject 1, right setup, wii_remote take 1 (seed {args.seed}); "
        "grey = noise",
    )
    out.write(f"wrote {args.preview} ({len(rec.events):,} events)\n")
    return 0


def _cmd_features(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import features, filters

    events = io.read(args.input, chip=args.chip)
    if args.filter:
        events = filters.apply(events)
    result: Any
    try:
        if args.kind == "roi":
            times, result = features.roi(events, step_us=args.dt_us, max_bytes=args.max_bytes)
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
        from dmt22 import plots

        if args.kind == "roi":
            plots.roi_frames(events, times, result, args.plot, dt_us=args.dt_us)
        else:
            plots.tbr_grid(times, result, args.plot)
    shape = " x ".join(str(v) for v in result.shape)
    out.write(f"{args.input}: {len(events):,} events -> {args.kind} {shape}\n")
    for what, path in (("wrote", args.output), ("drew", args.plot)):
        if path is not None:
            out.write(f"{what} {path}\n")
    return 0


def _stream_arg(text: str | None) -> int | str | None:
    """``--stream``: an AEDAT 4 stream id (digits) or its originalOutputName."""
    if text is None:
        return None
    return int(text) if text.lstrip("-").isdigit() else text


def _cmd_info(args: argparse.Namespace, out: TextIO) -> int:
    d = io.info(
        args.input,
        chip=args.chip,
        width=args.width,
        height=args.height,
        stream=_stream_arg(args.stream),
    )
    if args.json:
        json.dump(d, out)
        out.write("\n")
        return 0
    rows = [
        ("file", d["path"]),
        ("format", f"{d['format']} ({io.FORMATS[d['format']]})"),
        ("sensor", f"{d['sensor'][0]} x {d['sensor'][1]}"),
    ]
    if "chip" in d:
        rows.append(("chip", d["chip"]))
    rows += [
        ("events", f"{d['events']:,}"),
        ("duration", f"{d['duration_us'] / 1e6:.3f} s"),
        ("rate", f"{d['rate_ev_s'] / 1e6:.3f} M events/s"),
        ("size", f"{d['bytes']:,} bytes"),
    ]
    if "skipped" in d:
        rows += [
            ("skipped records", f"{d['skipped']:,} (APS, IMU, external input)"),
            ("timestamp wraps", str(d["wraps"])),
        ]
        if d["truncated_bytes"]:
            rows.append(("truncated", f"{d['truncated_bytes']} bytes after the last record"))
    out.write("".join(f"{k:<16} {v}\n" for k, v in rows))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 on success, 2 for a bad command line (argparse), 1 for bad input (a bad or missing file,
    a limit passed, a missing optional package): one line ``dmt22 CMD: error: ...`` on stderr,
    or the traceback with ``--debug``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.run(args, sys.stdout)
    except (ValueError, OSError, ImportError, MemoryError, RecursionError) as e:
        if args.debug:
            raise
        message = " ".join(str(e).split()) or type(e).__name__
        print(f"dmt22 {args.command}: error: {message}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
