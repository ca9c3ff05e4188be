"""Label a recording with an exported model (onnxruntime).

Classify a recording with a model from dmt22 export: the model's own filters, features and
normalisation, then the BiLSTM over every 30 ms step. Prints the segments (label, start, end);
with --labels also accuracy and per-class F1. --publish sends every decision where a robot
cell listens, as dmt22 live does (to try a robot program without a camera): with --stream
decision by decision as the recording is read, otherwise all at the end.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, TextIO

import numpy as np

from dmt22 import io
from dmt22.cli.numeric import PNG_FIGURE
from dmt22.cli.options import (
    add_command,
    add_publish_options,
    add_read_options,
    add_stream_options,
    distinct_outputs,
    open_sinks,
    publish_files,
    read_options,
    write_json,
)
from dmt22.errors import Dmt22Error


def add_parser(sub: Any) -> None:
    """Add ``classify`` to the ``dmt22`` subparsers."""
    c = add_command(sub, "classify", __doc__)
    c.add_argument(
        "model",
        metavar="MODEL",
        help="an exported model (dmt22 export) or builtin:rn-roi, the model in the wheel",
    )
    c.add_argument("recording", metavar="RECORDING", help="event file (any format dmt22 reads)")
    c.add_argument("--labels", metavar="CSV", help="ground truth (label,start_us,end_us)")
    c.add_argument("-o", "--output", metavar="CSV", help="write the segments here")
    c.add_argument(
        "--plot", type=PNG_FIGURE, metavar="FIG.png", help="draw the timeline (needs matplotlib)"
    )
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.add_argument(
        "--stream",
        action="store_true",
        help="classify through the live path (30 ms packets, sliding window) instead",
    )
    add_stream_options(c)
    add_read_options(c, stream_flag="--input-stream")
    add_publish_options(c)
    c.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Classify the recording; print its segments (and the metrics with ``--labels``)."""
    from dmt22.labels import read_labels, step_labels, write_labels
    from dmt22.run.decision import Decisions
    from dmt22.run.infer import Classifier, Prediction
    from dmt22.run.sinks import Publisher

    distinct_outputs(("-o", args.output), ("--plot", args.plot), *publish_files(args.publish))
    clf = Classifier(args.model)
    if args.json and "jsonl:-" in args.publish:
        raise Dmt22Error("--json and --publish jsonl:- both want stdout: choose one")
    sinks, out = open_sinks(args, out)
    publisher = Publisher(sinks)
    numbering = Decisions()

    def published(part: Prediction, received: float | None) -> Prediction:
        for decision in numbering.of(part, received):
            publisher.publish(decision)
        return part

    start = time.perf_counter()
    try:
        if args.stream:
            stream = clf.stream(args.context_steps, args.lookahead_steps)
            parts = []
            for c in io.iter_chunks(args.recording, step_us=30_000, **read_options(args)):
                read = time.perf_counter()  # a decision's latency counts from its chunk's read
                parts.append(published(stream.push(c), read))
            pred = Prediction.join([*parts, published(stream.finish(), None)])
        else:
            events = io.read(args.recording, **read_options(args))
            read = time.perf_counter()
            pred = published(clf.predict(events), read)
        elapsed = time.perf_counter() - start
    finally:
        publisher.close()
    segments = pred.segments()
    result: dict[str, Any] = {
        "model": str(args.model),
        "recording": str(args.recording),
        "steps": len(pred),
        "seconds": elapsed,
        "segments": [[s.label, s.start_us, s.end_us] for s in segments],
    }
    if sinks:
        result["published"] = {s.name: s.counts() for s in sinks}
    truth = None
    if args.labels:
        from dmt22.learn.evaluate import metrics

        truth = step_labels(pred.times, pred.step_us, read_labels(args.labels))
        m = metrics(truth, pred.labels, clf.classes)
        result["metrics"] = m.to_dict()
    if args.output:
        write_labels(args.output, segments, classes=pred.classes)
    if args.plot:
        from dmt22.view import plots

        shown = truth if truth is not None else np.full(len(pred), -1)
        plots.timeline(pred.times, shown, pred.labels, args.plot, title=str(args.recording))
    if args.json:
        return write_json(result, out, indent=1)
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
    for line in publisher.summary():
        out.write(f"published to {line}\n")
    for path in (args.output, args.plot):
        if path:
            out.write(f"wrote {path}\n")
    return 0
