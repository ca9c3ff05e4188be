"""Classify a live event stream from jAER (UDP) or a DV network server (TCP).

Receive events as they arrive, filter and classify them, and print each change of label with its
time and latency (datagram received -> label decided). jAER: File > Remote > Enable unicast
output, to this host and port, default options (sequence numbers, address first, 4-byte
big-endian words). --udp listens on 127.0.0.1 unless HOST is given (0.0.0.0: every interface).
DV: a network server output (TCP) of the events. Ctrl-C stops and prints a summary.
--publish sends every decision (the dmt22.decision/1 JSON message) where a robot cell listens:
a JSON-lines file or stdout, UDP datagrams, an MQTT topic, a ROS 2 MCAP recording; several at
once, each from its own thread and bounded queue (a slow sink drops and counts, never slowing
classification); the summary says what each sent and dropped.
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.numeric import SECONDS
from dmt22.cli.options import (
    add_command,
    add_publish_options,
    add_stream_options,
    distinct_outputs,
    open_sinks,
    publish_files,
)


def add_parser(sub: Any) -> None:
    """Add ``live`` to the ``dmt22`` subparsers."""
    live = add_command(sub, "live", __doc__)
    live.add_argument(
        "model",
        metavar="MODEL",
        help="an exported model (dmt22 export) or builtin:rn-roi, the model in the wheel",
    )
    src = live.add_mutually_exclusive_group(required=True)
    src.add_argument("--udp", metavar="[HOST:]PORT", help="listen for jAER datagrams here")
    src.add_argument("--dv", metavar="HOST:PORT", help="connect to a DV network event server")
    live.add_argument("--chip", default="DAVIS240C", help="jAER: the camera (default DAVIS240C)")
    live.add_argument("--swap-bytes", action="store_true", help="jAER: 'swap bytes' was on")
    live.add_argument(
        "--no-sequence-numbers", action="store_true", help="jAER: 'use sequence number' was off"
    )
    live.add_argument(
        "--duration", type=SECONDS, metavar="S", help="stop after S seconds (S > 0, finite)"
    )
    live.add_argument(
        "--idle-timeout", type=SECONDS, metavar="S", help="stop after S s of silence (S > 0)"
    )
    live.add_argument("-o", "--output", metavar="CSV", help="write the decided segments here")
    live.add_argument(
        "--view", action="store_true", help="watch it in the rerun viewer (needs dmt22[view])"
    )
    live.add_argument("--view-save", metavar="FILE.rrd", help="log the viewer's data to a file")
    add_stream_options(live)
    add_publish_options(live)
    live.set_defaults(run=run)


def _source(args: argparse.Namespace) -> Any:
    from dmt22.run import live

    if args.udp is not None:
        host, port = live.parse_address(args.udp, "127.0.0.1", "--udp")
        return live.JaerUdpSource(
            host,
            port,
            chip=args.chip,
            little_endian=args.swap_bytes,
            sequence_numbers=not args.no_sequence_numbers,
        )
    host, port = live.parse_address(args.dv, "127.0.0.1", "--dv")
    return live.DvTcpSource(host, port)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Classify until stopped; print each change of label, then a summary."""
    from dmt22.run import live
    from dmt22.run.infer import Classifier, Prediction

    distinct_outputs(
        ("-o", args.output), ("--view-save", args.view_save), *publish_files(args.publish)
    )
    clf = Classifier(args.model)
    if args.view or args.view_save:
        from dmt22.view.viewer import check_live_step

        # the step of images the viewer would log, checked before anything is opened
        p = clf.pipeline
        check_live_step(p.width, p.height, filters=p.filters is not None)
    sinks, out = open_sinks(args, out)
    source = _source(args)
    where = args.dv
    if args.udp:
        host, port = source.address[:2]  # the port bound, when the one asked for was 0
        where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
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
        from dmt22.view.viewer import LiveView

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
            publish=sinks,
            keep=bool(args.output),
        )
    finally:
        if view is not None:
            view.close()
    c = summary.counts
    net = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("events",))
    out.write(
        f"{summary.steps} steps, {summary.label_changes} label changes; events "
        f"{summary.events_in:,} received, {summary.events_kept:,} kept by the filters; {net}\n"
        f"latency per packet: median {summary.latency_ms(50):.2f} ms, "
        f"p99 {summary.latency_ms(99):.2f} ms (plus the look-ahead of "
        f"{args.lookahead_steps * clf.pipeline.step_us / 1000:g} ms)\n"
    )
    for line, sink in zip(summary.published, summary.sinks, strict=True):
        lat = sink.latencies
        if lat.count:
            line += (
                f"; received -> published median {lat.percentile(50) * 1e3:.2f} ms, "
                f"p99 {lat.percentile(99) * 1e3:.2f} ms"
            )
        out.write(f"published to {line}\n")
    if args.output and summary.predictions:
        from dmt22.labels import write_labels

        joined = Prediction.join(summary.predictions)
        write_labels(args.output, joined.segments(), classes=joined.classes)
        out.write(f"wrote {args.output}\n")
    return 0
