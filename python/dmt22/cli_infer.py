"""The ``dmt22 classify``, ``live`` and ``replay`` subcommands (onnxruntime only, no torch)."""

from __future__ import annotations

import argparse
import json
import time
from typing import Any, TextIO

import numpy as np

from dmt22 import io


def add_parsers(sub: Any) -> None:
    """Add the subcommands to the ``dmt22`` subparsers."""
    c = sub.add_parser(
        "classify",
        help="label a recording with an exported model (onnxruntime)",
        description="Classify a recording with a model from dmt22 export: the model's own "
        "filters, features and normalisation, then the BiLSTM over every 30 ms step. Prints the "
        "segments (label, start, end); with --labels also accuracy and per-class F1.",
    )
    c.add_argument("model", metavar="MODEL.onnx")
    c.add_argument("recording", metavar="RECORDING", help="event file (any format dmt22 reads)")
    c.add_argument("--labels", metavar="CSV", help="ground truth (label,start_us,end_us)")
    c.add_argument("-o", "--output", metavar="CSV", help="write the segments here")
    c.add_argument("--plot", metavar="FIG.png", help="draw the timeline (needs matplotlib)")
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.add_argument(
        "--stream",
        action="store_true",
        help="classify through the live path (30 ms packets, sliding window) instead",
    )
    _add_stream_options(c)
    c.add_argument("--chip", help="AEDAT: the chip when the header names none")
    c.set_defaults(run=_cmd_classify)

    live = sub.add_parser(
        "live",
        help="classify a live event stream from jAER (UDP) or a DV network server (TCP)",
        description="Receive events as they arrive, filter and classify them, and print each "
        "change of label with its time and latency (datagram received -> label decided). "
        "jAER: File > Remote > Enable unicast output, to this host and port, default options "
        "(sequence numbers, address first, 4-byte big-endian words). DV: a network server "
        "output (TCP) of the events. Ctrl-C stops and prints a summary.",
    )
    live.add_argument("model", metavar="MODEL.onnx")
    src = live.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--udp",
        metavar="[HOST:]PORT",
        help="listen for jAER datagrams here (HOST defaults to 127.0.0.1; 0.0.0.0 listens on "
        "every interface)",
    )
    src.add_argument("--dv", metavar="HOST:PORT", help="connect to a DV network event server")
    live.add_argument("--chip", default="DAVIS240C", help="jAER: the camera (default DAVIS240C)")
    live.add_argument("--swap-bytes", action="store_true", help="jAER: 'swap bytes' was on")
    live.add_argument(
        "--no-sequence-numbers", action="store_true", help="jAER: 'use sequence number' was off"
    )
    live.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    live.add_argument("--idle-timeout", type=float, metavar="S", help="stop after S s of silence")
    live.add_argument("-o", "--output", metavar="CSV", help="write the decided segments here")
    live.add_argument(
        "--view", action="store_true", help="watch it in the rerun viewer (needs dmt22[view])"
    )
    live.add_argument("--view-save", metavar="FILE.rrd", help="log the viewer's data to a file")
    _add_stream_options(live)
    live.set_defaults(run=_cmd_live)

    d = sub.add_parser(
        "demo",
        help="the whole system end to end on the built-in synthetic data, with a report",
        description="Generate a synthetic corpus, filter it, train RN-ROI leave-one-subject-out "
        "with and without filters (and a short LRCN-TBR run), evaluate, export ONNX, classify a "
        "held-out recording through the live path, and write DIR/report.md with figures. About "
        "3.5 minutes on 2 cores; --quick under 1. Needs dmt22[train,onnx,plot].",
    )
    d.add_argument("--out", "-o", default="dmt22-demo", metavar="DIR", help="default ./dmt22-demo")
    d.add_argument("--quick", action="store_true", help="a smaller corpus, RN-ROI only")
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(run=_cmd_demo)

    b = sub.add_parser(
        "bench",
        help="how fast dmt22 runs here: read, filters, features, classify",
        description="Time dmt22 on a synthetic stream of ~18 M events (20 copies of a 25 s "
        "recording; --quick: 4 copies, 3 runs): reading AEDAT 2.0, the filters on 1 and all "
        "threads, TBR and ROI features, and with --model a 25 s recording classified end to "
        "end. Median and best of the runs. Peers side by side: benches/peers.py.",
    )
    b.add_argument("--quick", action="store_true", help="~3.6 M events, 3 runs")
    b.add_argument("--runs", type=int, default=5, help="timed runs per case (default 5)")
    b.add_argument("--model", metavar="MODEL.onnx", help="also time classification")
    b.add_argument("--json", action="store_true", help="print the rows as JSON")
    b.set_defaults(run=_cmd_bench)

    r = sub.add_parser(
        "replay",
        help="send a recording as jAER UDP datagrams (to try dmt22 live without a camera)",
        description="Send a recording to HOST:PORT in jAER's unicast format, paced in real time "
        "(or --speed times faster; 0 = as fast as possible).",
    )
    r.add_argument("recording", metavar="RECORDING")
    r.add_argument("--udp", required=True, metavar="[HOST:]PORT", help="where to send")
    r.add_argument("--speed", type=float, default=1.0, help="time factor (default 1)")
    r.add_argument("--events-per-datagram", type=int, default=1000, help="default 1000")
    r.set_defaults(run=_cmd_replay)


def _add_stream_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--context-steps", type=int, default=100, help="BiLSTM window in steps (default 100)"
    )
    p.add_argument(
        "--lookahead-steps",
        type=int,
        default=5,
        help="steps after a step before it is decided (latency; default 5 = 150 ms)",
    )


def _truth(path: str, times: Any, step_us: int) -> Any:
    from dmt22.features import step_labels
    from dmt22.labels import read_labels

    return step_labels(times, step_us, read_labels(path))


def _cmd_classify(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22.infer import Classifier, Prediction

    clf = Classifier(args.model)
    start = time.perf_counter()
    if args.stream:
        stream = clf.stream(args.context_steps, args.lookahead_steps)
        parts = [
            stream.push(c) for c in io.iter_chunks(args.recording, step_us=30_000, chip=args.chip)
        ]
        pred = Prediction.join([*parts, stream.finish()])
    else:
        pred = clf.predict(io.read(args.recording, chip=args.chip))
    elapsed = time.perf_counter() - start
    segments = pred.segments()
    result: dict[str, Any] = {
        "model": str(args.model),
        "recording": str(args.recording),
        "steps": len(pred),
        "seconds": elapsed,
        "segments": [[s.label, s.start_us, s.end_us] for s in segments],
    }
    truth = None
    if args.labels:
        from dmt22.evaluate import metrics

        truth = _truth(args.labels, pred.times, pred.step_us)
        m = metrics(truth, pred.labels, clf.classes)
        result["metrics"] = m.to_dict()
    if args.output:
        from dmt22.labels import write_labels

        write_labels(args.output, segments)
    if args.plot:
        from dmt22 import plots

        shown = truth if truth is not None else np.full(len(pred), -1)
        plots.timeline(pred.times, shown, pred.labels, args.plot, title=str(args.recording))
    if args.json:
        out.write(json.dumps(result, indent=1) + "\n")
        return 0
    out.write(f"{clf}\n{len(pred)} steps of {pred.step_us / 1000:g} ms in {elapsed * 1e3:.1f} ms\n")
    t0 = int(pred.times[0]) if len(pred) else 0
    for s in segments:
        out.write(f"  {(s.start_us - t0) / 1e6:8.2f} - {(s.end_us - t0) / 1e6:8.2f} s  {s.label}\n")
    if "metrics" in result:
        m = result["metrics"]
        f1 = ", ".join(
            f"{c} {100 * v:.1f}" for c, v in zip(clf.classes, m["f1"], strict=True) if v is not None
        )
        out.write(f"accuracy {100 * m['accuracy']:.2f} %, F1 % {f1}\n")
    for path in (args.output, args.plot):
        if path:
            out.write(f"wrote {path}\n")
    return 0


def _source(args: argparse.Namespace) -> Any:
    from dmt22 import live

    if args.udp is not None:
        host, port = live.parse_address(args.udp, "127.0.0.1")
        return live.JaerUdpSource(
            host,
            port,
            chip=args.chip,
            little_endian=args.swap_bytes,
            sequence_numbers=not args.no_sequence_numbers,
        )
    host, port = live.parse_address(args.dv, "127.0.0.1")
    return live.DvTcpSource(host, port)


def _cmd_live(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import live
    from dmt22.infer import Classifier, Prediction

    clf = Classifier(args.model)
    source = _source(args)
    where = args.udp or args.dv
    out.write(f"{clf}\nlistening on {where} ({source.width} x {source.height}); Ctrl-C stops\n")
    out.flush()
    first: list[int] = []

    def changed(t: int, label: str, latency: float) -> None:
        if not first:
            first.append(t)
        out.write(f"  {(t - first[0]) / 1e6:9.2f} s  {label:<7}  latency {latency * 1e3:6.2f} ms\n")
        out.flush()

    view = None
    if args.view or args.view_save:
        from dmt22.viewer import LiveView

        view = LiveView(clf.pipeline, spawn=args.view, save=args.view_save)
    try:
        summary = live.run(
            clf,
            source,
            context_steps=args.context_steps,
            lookahead_steps=args.lookahead_steps,
            duration_s=args.duration,
            idle_timeout_s=args.idle_timeout,
            on_change=changed,
            on_packet=view.packet if view is not None else None,
        )
    finally:
        if view is not None:
            view.close()
    c = summary.counts
    net = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("events",))
    out.write(
        f"{summary.steps} steps, {len(summary.changes)} label changes; events "
        f"{summary.events_in:,} received, {summary.events_kept:,} kept by the filters; {net}\n"
        f"latency per packet: median {summary.latency_ms(50):.2f} ms, "
        f"p99 {summary.latency_ms(99):.2f} ms (plus the look-ahead of "
        f"{args.lookahead_steps * clf.pipeline.step_us / 1000:g} ms)\n"
    )
    if args.output and summary.predictions:
        from dmt22.labels import write_labels

        write_labels(args.output, Prediction.join(summary.predictions).segments())
        out.write(f"wrote {args.output}\n")
    return 0


def _cmd_demo(args: argparse.Namespace, out: TextIO) -> int:
    try:
        import matplotlib  # noqa: F401
        import onnxruntime  # noqa: F401
        import torch  # noqa: F401
    except ImportError as e:
        raise ImportError(f"the demo needs dmt22[train,onnx,plot] ({e})") from None
    from dmt22 import demo

    start = time.perf_counter()
    report = demo.run(args.out, quick=args.quick, seed=args.seed, log=out)
    out.write(f"wrote {report} in {time.perf_counter() - start:.0f} s\n")
    return 0


def _cmd_bench(args: argparse.Namespace, out: TextIO) -> int:
    import os
    import platform

    from dmt22 import __version__, bench

    if args.runs < 1:
        raise ValueError("--runs must be >= 1")
    rows = bench.run(quick=args.quick, runs=args.runs, model=args.model)
    if args.json:
        out.write(json.dumps(rows, indent=1) + "\n")
        return 0
    out.write(
        f"dmt22 {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores\n{bench.table(rows)}\n"
    )
    return 0


def _cmd_replay(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import live

    host, port = live.parse_address(args.udp, "127.0.0.1")
    events = io.read(args.recording)
    if args.events_per_datagram < 1 or args.events_per_datagram > 7874:
        raise ValueError("--events-per-datagram must be in 1..7874 (a 63000-byte datagram)")
    start = time.perf_counter()
    n = live.replay_udp(events, host, port, speed=args.speed, max_events=args.events_per_datagram)
    out.write(
        f"sent {len(events):,} events in {n:,} datagrams to {host}:{port} in "
        f"{time.perf_counter() - start:.1f} s\n"
    )
    return 0
