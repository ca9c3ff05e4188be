"""Watch a recording in the rerun viewer: events, filters, ROI, TBR, labels.

Log a recording to rerun step by step (30 ms): the raw and filtered event frames side by side,
the ROI box, the TBR frame, the % removed per packet and, with --model, the predicted label and
class probabilities as time series (with --labels also the ground truth). Opens the native
viewer, or serves a web viewer (--serve), or writes a .rrd file (--save; open it with `rerun
FILE.rrd`). Needs dmt22[view].
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

from dmt22 import io
from dmt22.cli.options import add_command, add_read_options, read_options
from dmt22.errors import Dmt22Error


def add_recording_options(p: argparse.ArgumentParser) -> None:
    """Add the recording, model, labels and filter options of ``view`` and ``render``."""
    p.add_argument("recording", metavar="REC", help="event file (any format dmt22 reads)")
    p.add_argument(
        "--model",
        metavar="MODEL",
        help="classify with this model (dmt22 export) or builtin:rn-roi, the model in the wheel",
    )
    p.add_argument("--labels", metavar="CSV", help="ground truth (label,start_us,end_us)")
    p.add_argument(
        "--filters",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="show the filtered stream beside the raw one (the model's chain, else the "
        "paper's); the ROI and TBR use it (default on)",
    )
    add_read_options(p)


def add_parser(sub: Any) -> None:
    """Add ``view`` to the ``dmt22`` subparsers."""
    v = add_command(sub, "view", __doc__)
    add_recording_options(v)
    v.add_argument("--save", metavar="FILE.rrd", help="write a rerun recording file")
    v.add_argument(
        "--serve", action="store_true", help="serve a web viewer (open the printed address)"
    )
    v.set_defaults(run=run)


def prepare(
    args: argparse.Namespace, check: Callable[[int, int], None] | None = None
) -> tuple[Any, int, Iterator[Any], bool, bool]:
    """Read the recording; return (events, steps, panels, filtering, with a model).

    `check(width, height)` sees the recording's sensor (pixels) before anything else is done
    with it (``render`` refuses a frame too large to draw).
    """
    import numpy as np

    from dmt22.features.pipeline import default_filters
    from dmt22.labels import read_labels, step_labels
    from dmt22.view.panels import recording_panels

    events = io.read(args.recording, **read_options(args))
    if len(events) == 0:
        raise Dmt22Error(f"{args.recording}: no events to show")
    if check is not None:
        check(events.width, events.height)
    prediction, filters, step_us = None, None, 30_000
    if args.model:
        from dmt22.run.infer import Classifier

        clf = Classifier(args.model)
        pipe = clf.pipeline
        if (pipe.width, pipe.height) != events.sensor:
            raise Dmt22Error(
                f"{args.recording}: a {events.width} x {events.height} recording, the model "
                f"was trained for {pipe.width} x {pipe.height}"
            )
        prediction, filters, step_us = clf.predict(events), pipe.filters, pipe.step_us
    if args.filters and filters is None:
        filters = default_filters(events.width, events.height)
    if not args.filters:
        filters = None
    t0, t1 = int(events.t[0]), int(events.t[-1])
    n = (t1 - t0) // step_us + 1
    truth = None
    if args.labels:
        times = t0 + step_us * np.arange(n, dtype=np.int64)
        truth = step_labels(times, step_us, read_labels(args.labels))
    panels = recording_panels(events, filters, prediction=prediction, truth=truth, step_us=step_us)
    return events, n, panels, filters is not None, prediction is not None


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Log every step to the viewer (and keep serving with ``--serve`` until Ctrl-C)."""
    from dmt22._progress import Progress
    from dmt22.view.viewer import Viewer

    _, n, panels, filtering, model = prepare(args, check=lambda w, h: _check_step(args, w, h))
    viewer = Viewer(
        save=args.save, serve=args.serve, filters=filtering, model=model, name=args.recording
    )
    try:
        with Progress(n, "logging steps") as bar:
            for panel in panels:
                viewer.log(panel)
                bar.update(1)
    except BaseException:
        viewer.abort()
        raise
    viewer.close()
    if args.save:
        out.write(f"wrote {viewer.steps} steps to {args.save}; open it with: rerun {args.save}\n")
    if args.serve:
        out.write(f"serving {viewer.url} in a web viewer at http://localhost:9090 ; Ctrl-C stops\n")
        out.flush()
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    return 0


def _check_step(args: argparse.Namespace, width: int, height: int) -> None:
    """Refuse (LimitError) a sensor whose step of images is too large to log, before any work.

    The rule ``render`` follows for its frames (:func:`dmt22.view.panels.check_step_bytes`),
    for the images a step logs to rerun, counted with rerun's copy of them.
    """
    from dmt22.view.panels import MAX_FRAME_BYTES, check_step_bytes, viewer_step_bytes

    size = viewer_step_bytes(width, height, filters=args.filters)
    hint = "view a recording of a smaller sensor"
    if args.filters and viewer_step_bytes(width, height, filters=False) <= MAX_FRAME_BYTES:
        hint = "view it with --no-filters (one event frame fewer)"
    check_step_bytes(
        args.recording, f"the images of a {width} x {height} sensor (and rerun's copy)", size, hint
    )
