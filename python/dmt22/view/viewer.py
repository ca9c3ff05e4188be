"""``dmt22 view``: log panels (:mod:`dmt22.view.panels`) to rerun: a viewer, web viewer or ``.rrd``.

Entities, on the ``step`` (sequence) and ``time`` (seconds from the first event) timelines:

- ``events/raw``, ``events/filtered``: the event frames (RGB images), side by side;
- ``events/filtered/roi`` (``events/raw/roi`` without filters): the hand ROI box;
- ``tbr``: the TBR frame (grey image);
- ``filters/removed_percent``: % of the step's events the filters removed;
- ``label/predicted``, ``label/truth``: class index per step (time series, -1 = none), and
  ``label/text``: the predicted (and true) class name as a text log;
- ``probabilities/<class>``: the model's class probabilities.

Needs ``dmt22[view]`` (rerun-sdk).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from dmt22._atomic import atomic_path
from dmt22.labels import CLASSES
from dmt22.view.panels import (
    Panel,
    PanelStream,
    check_step_bytes,
    class_name,
    viewer_step_bytes,
)

if TYPE_CHECKING:
    from dmt22.events import Events
    from dmt22.features.pipeline import Pipeline
    from dmt22.run.infer import Prediction


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as e:
        raise ImportError(f"the viewer needs rerun-sdk: pip install 'dmt22[view]' ({e})") from None
    return rr


def blueprint(filters: bool = True, model: bool = True) -> Any:
    """Return the default layout: event frames and TBR side by side above the time series."""
    rr = _rerun()
    rrb = rr.blueprint
    images = [rrb.Spatial2DView(origin="events/raw", name="raw events")]
    if filters:
        images.append(rrb.Spatial2DView(origin="events/filtered", name="filtered events + ROI"))
    images.append(rrb.Spatial2DView(origin="tbr", name="TBR frame"))
    plots = [rrb.TimeSeriesView(origin="label", name="label (predicted, truth)")]
    if model:
        plots.append(rrb.TimeSeriesView(origin="probabilities", name="class probabilities"))
    if filters:
        plots.append(rrb.TimeSeriesView(origin="filters", name="% removed per packet"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*images), rrb.Horizontal(*plots), row_shares=[3, 2]),
        collapse_panels=True,
    )


class Viewer:
    """A rerun recording stream that panels are logged to.

    Parameters
    ----------
    save : path, optional
        Write a ``.rrd`` file (atomically: a temporary file, renamed on :meth:`close`).
    serve : bool
        Serve a web viewer (gRPC and an http page; prints nothing, opens no browser).
    spawn : bool
        Start the native rerun viewer (the default when neither `save` nor `serve`).
    classes : sequence of str
        Class names, for the time series.
    """

    def __init__(
        self,
        *,
        save: str | os.PathLike[str] | None = None,
        serve: bool = False,
        spawn: bool = False,
        filters: bool = True,
        model: bool = True,
        classes: Sequence[str] = CLASSES,
        name: str = "dmt22",
    ) -> None:
        rr = _rerun()
        self._rr = rr
        self.classes = tuple(classes)
        self.rec = rr.RecordingStream("dmt22", recording_id=None)
        self.rec.send_recording_name(name)
        layout = blueprint(filters, model)
        self._save = os.fspath(save) if save is not None else None
        self._tmp: contextlib.ExitStack | None = None
        self.url: str | None = None
        if self._save is not None:
            folder = os.path.dirname(os.path.abspath(self._save))
            if not os.path.isdir(folder):
                raise FileNotFoundError(f"{self._save}: no such folder {folder}")
            # rerun writes by name: into a private folder, moved into place on close
            self._tmp = contextlib.ExitStack()
            tmp = self._tmp.enter_context(atomic_path(self._save, suffix=".rrd"))
            self.rec.save(os.fspath(tmp), default_blueprint=layout)
        if serve:
            self.url = self.rec.serve_grpc(default_blueprint=layout)
            rr.serve_web_viewer(connect_to=self.url, open_browser=False)
        if spawn or (self._save is None and not serve):
            self.rec.spawn(default_blueprint=layout)
        self.steps = 0
        self._t0: int | None = None
        self._last_text: str | None = None
        self._blank_shown = False

    def _at(self, step: int, start_us: int) -> None:
        if self._t0 is None:
            self._t0 = start_us
        self.rec.set_time("step", sequence=step)
        self.rec.set_time("time", duration=(start_us - self._t0) / 1e6)

    def log(self, panel: Panel) -> None:
        """Log one step's panels (and its prediction / truth when the panel has them).

        Over a pause the images are logged once: a blank panel after a blank panel logs only
        its prediction and truth, and the viewer shows the last images logged (rerun's
        latest-at), the same blank frames, so a long pause costs no image data.
        """
        rr, rec = self._rr, self.rec
        self._at(panel.step, panel.start_us)
        blank = panel.blank
        if not (blank and self._blank_shown):
            self._images(panel)
        self._blank_shown = blank
        if panel.probabilities is not None:
            self.log_prediction(panel.step, panel.start_us, panel.predicted, panel.probabilities)
        if panel.truth >= 0 or panel.probabilities is not None:
            rec.log("label/truth", rr.Scalars(float(panel.truth)))
            self._text(panel.predicted if panel.probabilities is not None else None, panel.truth)
        self.steps += 1

    def _images(self, panel: Panel) -> None:
        rr, rec = self._rr, self.rec
        rec.log("events/raw", rr.Image(panel.raw))
        base = "events/raw"
        if panel.filtered is not None:
            rec.log("events/filtered", rr.Image(panel.filtered))
            rec.log("filters/removed_percent", rr.Scalars(float(panel.removed_percent)))
            base = "events/filtered"
        if panel.roi is not None:
            x, y, side = panel.roi
            rec.log(
                f"{base}/roi",
                rr.Boxes2D(mins=[[x, y]], sizes=[[side, side]], colors=[[255, 200, 0]]),
            )
        else:
            rec.log(f"{base}/roi", rr.Clear(recursive=False))
        rec.log("tbr", rr.Image(panel.tbr, color_model="L"))

    def log_prediction(
        self, step: int, start_us: int, label: int, probabilities: Iterable[float]
    ) -> None:
        """Log a decided step: the predicted class and every class's probability."""
        rr, rec = self._rr, self.rec
        self._at(step, start_us)
        rec.log("label/predicted", rr.Scalars(float(label)))
        for name, p in zip(self.classes, np.asarray(list(probabilities)).tolist(), strict=True):
            rec.log(f"probabilities/{name}", rr.Scalars(float(p)))

    def _text(self, predicted: int | None, truth: int) -> None:
        parts = []
        if predicted is not None:
            parts.append(f"predicted {class_name(predicted, self.classes)}")
        if truth >= 0:
            parts.append(f"truth {class_name(truth, self.classes)}")
        text = ", ".join(parts)
        if text != self._last_text:
            self.rec.log("label/text", self._rr.TextLog(text))
            self._last_text = text

    def close(self) -> None:
        """Flush; with `save`, move the finished file into place."""
        self.rec.flush()
        if self._tmp is not None:
            self.rec.disconnect()
            tmp, self._tmp = self._tmp, None
            tmp.close()

    def abort(self) -> None:
        """Stop without leaving a half-written file."""
        if self._tmp is not None:
            self.rec.disconnect()
            tmp, self._tmp = self._tmp, None
            # an exception thrown into atomic_path: it removes its folder, places nothing
            tmp.__exit__(RuntimeError, RuntimeError("aborted"), None)


def check_live_step(width: int, height: int, *, filters: bool) -> None:
    """Refuse (LimitError) a live sensor whose step of images is too large to log.

    The rule of ``dmt22 view`` (:func:`dmt22.view.panels.check_step_bytes`): the bytes of one
    step's event frames and TBR frame, with rerun's copy of them (`width` x `height` pixels;
    `filters`: the model filters, one event frame more), checked before anything is allocated.
    """
    size = viewer_step_bytes(width, height, filters=filters)
    check_step_bytes(
        "live --view",
        f"the images of a {width} x {height} sensor (and rerun's copy)",
        size,
        "watch a model of a smaller sensor, or run without --view",
    )


class LiveView:
    """``dmt22 live --view``: each raw packet's panels and each decided step, logged as they come.

    Pass :meth:`packet` as ``on_packet`` of :func:`dmt22.run.live.run`. The panels use the model's
    own filters and step; predictions are logged at the step they decide (a few steps behind,
    the look-ahead). A sensor whose step of images is too large is refused first
    (:func:`check_live_step`).
    """

    def __init__(
        self,
        pipeline: Pipeline,
        *,
        spawn: bool = True,
        save: str | os.PathLike[str] | None = None,
    ) -> None:
        p = pipeline
        check_live_step(p.width, p.height, filters=p.filters is not None)
        self.viewer = Viewer(save=save, spawn=spawn, filters=p.filters is not None, name="live")
        self.panels = PanelStream(
            p.width,
            p.height,
            p.filters,
            step_us=p.step_us,
            roi_edge=p.roi_edge,
            roi_min_events=p.roi_min_events,
            tbr_bits=p.tbr_bits,
        )
        self.step_us = p.step_us
        self._t0: int | None = None

    def packet(self, events: Events | None, prediction: Prediction) -> None:
        """Log what a packet completed (`events` None: the end of the stream)."""
        if events is not None and len(events) and self._t0 is None:
            self._t0 = int(events.t[0])
        panels = self.panels.push(events) if events is not None else self.panels.finish()
        for panel in panels:
            self.viewer.log(panel)
        if self._t0 is None:
            return
        for t, k, probs in zip(
            prediction.times.tolist(),
            prediction.labels.tolist(),
            prediction.probabilities,
            strict=True,
        ):
            self.viewer.log_prediction((t - self._t0) // self.step_us, t, k, probs)

    def close(self) -> None:
        """Flush the viewer (and finish the file)."""
        self.viewer.close()
