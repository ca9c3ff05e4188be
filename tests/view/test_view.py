"""dmt22 view (a .rrd read back with rerun's own reader) and dmt22 render (the video decoded).

Needs dmt22[view] (rerun-sdk, imageio, imageio-ffmpeg) and, for the model, dmt22[train,onnx];
CI sets DMT22_REQUIRE_ALL=1 so a missing package fails instead of skipping.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from dmt22.features.pipeline import Pipeline, default_filters
from dmt22.labels import CLASSES
from dmt22.learn.corpus import discover
from dmt22.view.panels import PanelStream, recording_panels
from helpers import edat24_path, require

rrchunk = require("rerun.chunk", "dmt22[view]")
iio = require("imageio.v3", "dmt22[view]")
imageio_ffmpeg = require("imageio_ffmpeg", "dmt22[view]")

SAMPLE = "pick"


@pytest.fixture(scope="module")
def recording() -> dmt22.Events:
    return dmt22.io.read(edat24_path(SAMPLE))


def _steps(ev: dmt22.Events) -> int:
    return (int(ev.t[-1]) - int(ev.t[0])) // 30_000 + 1


def _read_rrd(path: Path) -> dict[str, list[int]]:
    """Entity path -> the step of every row, by rerun's own reader."""
    out: dict[str, list[int]] = defaultdict(list)
    for chunk in rrchunk.RrdReader(path).store().stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        out[chunk.entity_path] += batch.column("step").to_pylist()
    return {k: sorted(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained RN-ROI exported to ONNX (what it predicts does not matter here)."""
    torch = require("torch", "dmt22[train]")
    require("onnxruntime", "dmt22[onnx]")
    from dmt22.learn import models
    from dmt22.learn.export import export
    from dmt22.learn.train import save_checkpoint

    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("model")
    pipe = Pipeline("roi").with_normalisation([120, 90, 30, 10], [60, 45, 20, 10])
    save_checkpoint(
        folder / "best.pt",
        {
            "model": models.build("rn-roi", hidden=8).state_dict(),
            "method": "rn-roi",
            "model_options": json.dumps({"hidden": 8}),
            "pipeline": json.dumps(pipe.to_dict()),
            "classes": json.dumps(list(CLASSES)),
            "fold": "none",
            "epoch": 0,
        },
    )
    export(folder / "best.pt", folder / "model.onnx")
    return folder / "model.onnx"


@pytest.fixture(scope="module")
def labelled(tiny_corpus: Path) -> tuple[Path, Path]:
    """A synthetic recording and its labels file."""
    rec = discover(tiny_corpus)[0]
    return rec.path, rec.labels


def test_view_save_reads_back(
    labelled: tuple[Path, Path],
    model: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    rrd = tmp_path / "view.rrd"
    rec, labels = labelled
    argv = ["view", str(rec), "--model", str(model), "--labels", str(labels)]
    assert main([*argv, "--save", str(rrd)]) == 0
    assert "rerun" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.tmp-*"))
    got = _read_rrd(rrd)
    events = dmt22.io.read(rec)
    n = _steps(events)
    every_step = ["/label/predicted", "/label/truth", *(f"/probabilities/{c}" for c in CLASSES)]
    for entity in every_step:
        assert got.get(entity) == list(range(n)), entity
    # the images (and the ROI row, a box or a clear) every step but a blank after a blank
    from dmt22.run.infer import Classifier

    shown = _shown(events, Classifier(model).pipeline.filters)
    assert len(shown) > n // 2
    for entity in ["/events/raw", "/events/filtered", "/tbr", "/filters/removed_percent"]:
        assert got.get(entity) == shown, entity
    assert got["/events/filtered/roi"] == shown
    # text only where the label changes
    assert 1 <= len(got["/label/text"]) < n


def test_view_without_filters_or_model(recording: dmt22.Events, tmp_path: Path) -> None:
    rrd = tmp_path / "raw.rrd"
    assert main(["view", str(edat24_path(SAMPLE)), "--no-filters", "--save", str(rrd)]) == 0
    got = _read_rrd(rrd)
    assert set(got) == {"/events/raw", "/events/raw/roi", "/tbr"}
    shown = _shown(recording, None)
    assert got["/tbr"] == shown
    # the sample has a few steps without an event: the first of each stretch is logged
    assert len(shown) > _steps(recording) - 10


def _shown(events: dmt22.Events, filters: dict[str, object] | None) -> list[int]:
    """The steps whose images the viewer logs: all but a blank step after a blank step."""
    blank = [p.blank for p in recording_panels(events, filters)]
    return [k for k, b in enumerate(blank) if not (b and k and blank[k - 1])]


def test_panels_equal_the_pipeline(recording: dmt22.Events) -> None:
    filt = default_filters()
    panels = list(recording_panels(recording, filt))
    times, tbr = Pipeline("tbr", filters=filt).steps(recording)
    _, roi = Pipeline("roi", filters=filt).steps(recording)
    assert [p.start_us for p in panels] == times.tolist()
    for p, frame, feat in zip(panels, tbr, roi, strict=True):
        np.testing.assert_array_equal(p.tbr, frame)
        if feat[2] > 0:
            assert p.roi == pytest.approx((feat[0] - feat[2] / 2, feat[1] - feat[2] / 2, feat[2]))
        else:
            assert p.roi is None
    # % removed per step from the chain's own mask
    mask = dmt22.filters.keep_mask(recording, **filt)
    step = (recording.t - recording.t[0]) // 30_000
    raw = np.bincount(step, minlength=len(panels))
    kept = np.bincount(step, weights=mask, minlength=len(panels))
    for k, p in enumerate(panels):
        if raw[k]:
            assert p.removed_percent == pytest.approx(100 * (1 - kept[k] / raw[k]))
            lit = (p.filtered.sum(axis=2) > 0).sum()
            assert 0 < lit <= kept[k] or kept[k] == 0
    # packets of any size give the same panels
    small = list(recording_panels(recording, filt, packet_us=7_000))
    assert len(small) == len(panels)
    for a, b in zip(panels, small, strict=True):
        np.testing.assert_array_equal(a.raw, b.raw)
        np.testing.assert_array_equal(a.filtered, b.filtered)
        assert a.roi == b.roi
    assert list(PanelStream().finish()) == []


def test_render_mp4_and_gif(
    recording: dmt22.Events, labelled: tuple[Path, Path], model: Path, tmp_path: Path
) -> None:
    mp4 = tmp_path / "out.mp4"
    synthetic, labels = labelled
    argv = ["render", str(synthetic), "-o", str(mp4), "--model", str(model)]
    assert main([*argv, "--labels", str(labels)]) == 0
    n = _steps(dmt22.io.read(synthetic))
    # ffmpeg (imageio-ffmpeg's binary) decodes it: the frame count, then every frame as RGB
    assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == n
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    cmd = [exe, "-v", "error", "-i", str(mp4), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    raw = subprocess.run(cmd, capture_output=True, check=True).stdout
    # three 240 x 180 panels at scale 2 with 4 px gaps, and the text strip; multiples of 16
    assert len(raw) == n * 1456 * 464 * 3
    gif = tmp_path / "out.gif"
    rec = str(edat24_path(SAMPLE))
    assert main(["render", rec, "-o", str(gif), "--no-filters", "--fps", "20"]) == 0
    g = iio.imread(gif, index=None)
    assert g.shape[0] == _steps(recording)
    assert g.shape[1:3] == (288, 496)
    assert not list(tmp_path.glob(".*tmp*"))


def _paused(ev: dmt22.Events, pause_us: int) -> dmt22.Events:
    t = ev.t.copy()
    t[t > (int(t[0]) + int(t[-1])) // 2] += pause_us
    return dmt22.Events(ev.x, ev.y, t, ev.p, ev.width, ev.height)


def _blank_runs(blank: list[bool]) -> list[int]:
    return [len(list(g)) for k, g in itertools.groupby(blank) if k]


def test_a_pause_is_streamed_shown_once_and_cut_in_the_video(
    recording: dmt22.Events, tmp_path: Path
) -> None:
    from dmt22.run.infer import GAP_STEPS
    from dmt22.view.render import MAX_BLANK

    pause = _paused(recording, 20_000_000)  # 20 s: 667 blank steps, many times GAP_STEPS
    filt = default_filters()
    panels = list(recording_panels(pause, filt))
    times, tbr = Pipeline("tbr", filters=filt).steps(pause)
    assert [p.start_us for p in panels] == times.tolist()
    for p, frame in zip(panels, tbr, strict=True):
        np.testing.assert_array_equal(p.tbr, frame)
    counts = np.bincount((pause.t - pause.t[0]) // 30_000, minlength=len(panels))
    assert [p.events for p in panels] == counts.tolist()
    blank = [p.blank for p in panels]
    assert max(_blank_runs(blank)) > 600
    # the whole recording pushed at once: the panels come a few steps at a time, not all
    stream = PanelStream(filters=filt)
    first = next(iter(stream.push(pause)))
    assert first.step == 0
    assert stream._step <= GAP_STEPS
    # the viewer logs a pause's images once: the other blank steps log none
    rrd = tmp_path / "pause.rrd"
    assert main(["view", str(tmp_path / "p.npz"), "--save", str(rrd)]) == 1  # no such file
    dmt22.io.write(tmp_path / "p.npz", pause)
    assert main(["view", str(tmp_path / "p.npz"), "--save", str(rrd)]) == 0
    got = _read_rrd(rrd)
    repeated = [k for k in range(1, len(blank)) if blank[k] and blank[k - 1]]
    assert got["/tbr"] == sorted(set(range(len(panels))) - set(repeated))
    assert got["/events/raw"] == got["/tbr"]
    # the video: each blank stretch cut to its first MAX_BLANK frames, or every frame kept
    gif = tmp_path / "pause.gif"
    argv = ["render", str(tmp_path / "p.npz"), "-o", str(gif), "--no-filters", "--fps", "20"]
    raw_blank = [p.blank for p in recording_panels(pause, None)]
    want = len(raw_blank) - sum(max(0, n - MAX_BLANK) for n in _blank_runs(raw_blank))
    assert main(argv) == 0
    assert iio.imread(gif, index=None).shape[0] == want < len(raw_blank) - 600
    assert main([*argv, "--keep-pauses"]) == 0
    assert iio.imread(gif, index=None).shape[0] == len(raw_blank)


def test_render_bad_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = str(edat24_path(SAMPLE))
    assert main(["render", rec, "-o", str(tmp_path / "out.avi")]) == 1
    assert ".mp4 or .gif" in capsys.readouterr().err
    assert main(["render", rec, "-o", str(tmp_path / "missing" / "out.mp4")]) == 1
    assert main(["view", rec, "--save", str(tmp_path / "missing" / "out.rrd")]) == 1
    assert list(tmp_path.iterdir()) == []


class _Packets:
    """A live source that hands over a recording in 30 ms packets, then ends."""

    width, height = 240, 180

    def __init__(self, events: dmt22.Events) -> None:
        t = events.t
        cuts = np.searchsorted(t, np.arange(int(t[0]), int(t[-1]) + 30_000, 30_000))
        bounds = [*cuts.tolist(), len(t)]
        self._parts = [events[a:b] for a, b in itertools.pairwise(bounds)]

    def packets(self, timeout_s: float) -> Iterator[tuple[dmt22.Events, float] | None]:
        for part in self._parts:
            yield part, time.perf_counter()

    def counts(self) -> dict[str, int]:
        return {}

    def close(self) -> None:
        pass


def test_live_view_logs_panels_and_decisions(
    labelled: tuple[Path, Path], model: Path, tmp_path: Path
) -> None:
    from dmt22.run import live
    from dmt22.run.infer import Classifier
    from dmt22.view.viewer import LiveView

    events = dmt22.io.read(labelled[0])
    clf = Classifier(model)
    view = LiveView(clf.pipeline, spawn=False, save=tmp_path / "live.rrd")
    summary = live.run(clf, _Packets(events), on_packet=view.packet)
    view.close()
    n = _steps(events)
    assert summary.steps == n
    got = _read_rrd(tmp_path / "live.rrd")
    for entity in ("/events/raw", "/events/filtered", "/tbr", "/label/predicted"):
        assert got[entity] == list(range(n)), entity
    assert got["/probabilities/Screw"] == list(range(n))
