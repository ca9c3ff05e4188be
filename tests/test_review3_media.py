"""Regressions of review 3 (media and live input): bad input ends in a dmt22.errors class.

- ``view --save`` of an 8192 x 8192 recording: a LimitError before any work, the rule
  ``render`` follows for its frames (one step's images at most 256 MiB), not a SIGABRT;
- ``render`` to a GIF over a long pause with ``--keep-pauses``: a LimitError naming the frames
  and bytes (Pillow holds every GIF frame), not a MemoryError, exit 70 and tracebacks;
- ``render`` to .mp4 of a frame libx264 refuses: a LimitError before any work, never a
  success with an empty file; any encoder failure one line and no file;
- ``live --udp``: one forged datagram with the next sequence number cannot move the clock;
  a genuine pause is followed once the datagrams after it confirm it;
- ``corpus.json`` goes the one way in: a symlink out of the corpus or a FIFO is a
  BadFileError, a missing folder FileNotFoundError, a file BadFileError.

Cases that could take the process down run in their own process under an address-space limit
(``RLIMIT_AS``, 2 GiB).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from dmt22 import _core
from dmt22.errors import BadFileError, Dmt22Error, LimitError
from helpers import edat24_path, one_error_line, require, run_cli


def _write(path: Path, x: list[int], y: list[int], t: list[int], width: int, height: int) -> Path:
    ev = dmt22.Events(
        np.array(x, np.uint16),
        np.array(y, np.uint16),
        np.array(t, np.int64),
        np.arange(len(x)) % 2 == 0,
        width,
        height,
    )
    dmt22.io.write(path, ev)
    return path


# ---------------------------------------------------------------- 01: view --save


def test_view_save_of_the_largest_sensor_is_a_limit_before_any_work(tmp_path: Path) -> None:
    require("rerun", "dmt22[view]")
    _write(tmp_path / "big.npz", [1, 8000], [1, 8000], [0, 100_000], 8192, 8192)
    proc = run_cli(["view", "big.npz", "--save", "v.rrd"], tmp_path)
    line = one_error_line(proc, "view")
    assert "268,435,456 bytes a step's images may hold" in line, line
    assert "smaller sensor" in line, line
    assert not (tmp_path / "v.rrd").exists()


def test_view_and_render_share_one_rule() -> None:
    from dmt22.cli import render
    from dmt22.view.panels import MAX_FRAME_BYTES, check_step_bytes, viewer_step_bytes

    assert render.MAX_FRAME_BYTES == MAX_FRAME_BYTES
    check_step_bytes("r", "images", viewer_step_bytes(1280, 720), "")
    with pytest.raises(LimitError) as e:
        check_step_bytes("r", "images", viewer_step_bytes(8192, 8192, filters=False), "x")
    assert (e.value.size, e.value.limit) == (8 * 8192 * 8192, MAX_FRAME_BYTES)


def test_panels_are_made_one_at_a_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """A piece's panels are drawn as they are taken, not all at once (memory: one panel)."""
    from dmt22.view import panels as mod

    drawn = [0]
    original = mod.event_frame

    def counting(events: Any) -> Any:
        drawn[0] += 1
        return original(events)

    monkeypatch.setattr(mod, "event_frame", counting)
    t = np.arange(0, 3_000_000, 1000, dtype=np.int64)
    ev = dmt22.Events(
        (t // 1000 % 240).astype(np.uint16), (t // 1000 % 180).astype(np.uint16), t,
        np.ones(len(t), bool), 240, 180,
    )  # fmt: skip
    stream = mod.PanelStream(240, 180, None)
    panels = stream.push(ev)
    first = next(panels)
    assert (first.step, drawn[0]) == (0, 1)
    rest = list(panels)
    steps = [first.step] + [p.step for p in rest] + [p.step for p in stream.finish()]
    assert steps == list(range(100))


# ---------------------------------------------------------------- 03: GIF over a pause


def _gap_recording(tmp_path: Path) -> Path:
    ev = dmt22.io.read(edat24_path("pick"))[:2000]
    t = ev.t.copy()
    t[1000:] += 600_000_000
    dmt22.io.write(tmp_path / "gap.npz", dmt22.Events(ev.x, ev.y, t, ev.p, 240, 180))
    return tmp_path / "gap.npz"


def test_a_gif_of_every_step_of_a_long_pause_is_refused_before_any_work(tmp_path: Path) -> None:
    require("imageio", "dmt22[view]")
    _gap_recording(tmp_path)
    proc = run_cli(["render", "gap.npz", "-o", "r.gif", "--keep-pauses", "--fps", "1000"], tmp_path)
    line = one_error_line(proc, "render")
    for part in ("20,002 frames", "GIF holds all its frames", ".mp4", "--keep-pauses"):
        assert part in line, line
    assert "Exception ignored" not in proc.stderr, proc.stderr[-2000:]
    assert list(tmp_path.iterdir()) == [tmp_path / "gap.npz"]


def test_a_gif_past_its_bound_in_write_video_leaves_nothing(tmp_path: Path) -> None:
    require("imageio", "dmt22[view]")
    from dmt22.view import render
    from dmt22.view.panels import recording_panels

    ev = dmt22.io.read(_gap_recording(tmp_path))
    out = tmp_path / "r.gif"
    old = render.MAX_GIF_BYTES
    render.MAX_GIF_BYTES = 20 * 736 * 288 * 3  # 20 frames of 240 x 180 at scale 1
    try:
        with pytest.raises(LimitError, match="GIF holds all its frames"):
            render.write_video(recording_panels(ev, None), out, max_blank=None)
    finally:
        render.MAX_GIF_BYTES = old
    assert not out.exists()


def test_a_writer_failure_is_one_error_and_no_file(tmp_path: Path) -> None:
    """A MemoryError while encoding is a LimitError; the writer is closed (no __del__ later)."""
    require("imageio", "dmt22[view]")
    from dmt22.view import render
    from dmt22.view.panels import recording_panels

    ev = dmt22.io.read(edat24_path("pick"))[:20000]
    for kind in (".gif", ".mp4"):
        out = tmp_path / f"r{kind}"
        calls = [0]

        def failing(
            *a: Any, original: Any = render.compose, calls: list[int] = calls, **k: Any
        ) -> Any:
            calls[0] += 1
            if calls[0] == 3:
                raise MemoryError
            return original(*a, **k)

        original, render.compose = render.compose, failing
        try:
            with pytest.raises(LimitError, match="out of memory after 2 frames"):
                render.write_video(recording_panels(ev, None), out)
        finally:
            render.compose = original
        assert not out.exists()


# ---------------------------------------------------------------- 04: frame sizes x264 refuses


def test_an_mp4_frame_libx264_refuses_is_a_limit_before_any_work(tmp_path: Path) -> None:
    require("imageio_ffmpeg", "dmt22[view]")
    _write(tmp_path / "tall.npz", [0, 0], [1, 8000], [0, 100_000], 1, 8192)
    proc = run_cli(["render", "tall.npz", "-o", "r.mp4"], tmp_path, limit=None)
    line = one_error_line(proc, "render")
    assert "16 x 16496 pixels" in line, line
    assert "at most 16,384 pixels" in line, line
    assert not (tmp_path / "r.mp4").exists()
    # at --scale 1 the frame fits, and the video is written
    proc = run_cli(["render", "tall.npz", "-o", "r.mp4", "--scale", "1"], tmp_path, limit=None)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "r.mp4").stat().st_size > 0


def test_write_video_checks_the_frame_before_the_encoder_starts(tmp_path: Path) -> None:
    require("imageio_ffmpeg", "dmt22[view]")
    from dmt22.view.panels import recording_panels
    from dmt22.view.render import MAX_MP4_SIDE, frame_size, write_video

    ev = dmt22.Events(
        np.zeros(2, np.uint16), np.array([1, 8000], np.uint16), np.array([0, 100_000]),
        np.ones(2, bool), 1, 8192,
    )  # fmt: skip
    assert frame_size(1, 8192, 2) == (16, 16496)
    out = tmp_path / "r.mp4"
    with pytest.raises(LimitError) as e:
        write_video(recording_panels(ev, {}), out)
    assert e.value.limit == MAX_MP4_SIDE
    assert not out.exists()


def test_an_encoder_that_writes_nothing_is_an_error_not_a_success(tmp_path: Path) -> None:
    require("imageio_ffmpeg", "dmt22[view]")
    from dmt22.view import render
    from dmt22.view.panels import recording_panels

    ev = dmt22.io.read(edat24_path("pick"))[:20000]
    old = render.MAX_MP4_SIDE
    render.MAX_MP4_SIDE = 1 << 20  # let a frame libx264 refuses through to the encoder
    try:
        tall = dmt22.Events(ev.x[:2] * 0, ev.y[:2] * 0 + 1, ev.t[:2], ev.p[:2], 1, 8192)
        with pytest.raises(Dmt22Error) as e:
            render.write_video(recording_panels(tall, None), tmp_path / "r.mp4")
    finally:
        render.MAX_MP4_SIDE = old
    assert "\n" not in str(e.value), str(e.value)
    assert not (tmp_path / "r.mp4").exists()


# ---------------------------------------------------------------- 05: live clock


def _datagram(seq: int, ts: list[int]) -> bytes:
    """A jAER datagram: sequence number `seq`, one ON event at (100, 80) per timestamp."""
    events = b"".join(struct.pack(">iI", (80 << 22) | (100 << 12) | (1 << 11), t) for t in ts)
    return struct.pack(">i", seq) + events


def test_one_forged_in_sequence_datagram_moves_no_time() -> None:
    genuine = [_datagram(k, [1000 * k + 10 * i for i in range(10)]) for k in range(1, 101)]
    forged = _datagram(51, [2**31 - 1])
    # the forger sends the next number; the genuine datagrams go on after it
    renumbered = [struct.pack(">i", 51 + k) + g[4:] for k, g in enumerate(genuine[50:], 1)]
    d = _core.JaerUdpDecoder()
    cols = d.decode([*genuine[:50], forged, *renumbered])
    c = d.counts()
    assert (c["unconfirmed"], c["jumps"], c["resets"], c["datagrams"]) == (1, 0, 0, 100)
    want = [1000 * k + 10 * i for k in range(1, 101) for i in range(10)]
    np.testing.assert_array_equal(cols["t"], want)


def test_a_long_pause_in_a_real_stream_is_followed_once_confirmed() -> None:
    before = [_datagram(k, [1000 * k + 10 * i for i in range(10)]) for k in range(1, 21)]
    pause = 10 * 60 * 1_000_000
    after = [_datagram(k, [pause + 1000 * k + 10 * i for i in range(10)]) for k in range(21, 41)]
    d = _core.JaerUdpDecoder()
    cols = d.decode(before + after)
    c = d.counts()
    assert (c["jumps"], c["unconfirmed"], c["resets"], c["datagrams"]) == (1, 0, 0, 40)
    assert len(cols["t"]) == 400
    assert cols["t"][-1] == pause + 40_090


# ---------------------------------------------------------------- 15: corpus.json


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from dmt22.synth import write_corpus

    return write_corpus(
        tmp_path_factory.mktemp("c") / "syn", subjects=1, takes=1, duration_s=1.0, threads=1
    )


def _copy(corpus: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(corpus, to, symlinks=True)
    return to


def test_a_manifest_that_is_a_symlink_out_of_the_corpus_is_refused(
    corpus: Path, tmp_path: Path
) -> None:
    from dmt22.learn.corpus import discover

    root = _copy(corpus, tmp_path / "syn")
    info = json.loads((root / "corpus.json").read_text())
    info["recordings"] = info["recordings"][:1]
    outside = tmp_path / "outside.json"
    outside.write_text(json.dumps(info))
    (root / "corpus.json").unlink()
    (root / "corpus.json").symlink_to(outside)
    with pytest.raises(BadFileError, match="leads outside"):
        discover(root)
    proc = run_cli(
        ["denoise-bench", str(root), "--out", "db", "--no-figures", "--quiet", "--methods",
         "chain"], tmp_path, limit=None,
    )  # fmt: skip
    assert "leads outside" in one_error_line(proc, "denoise-bench")
    # a symlink that stays inside is read
    (root / "corpus.json").unlink()
    (root / "inner.json").write_text(json.dumps(info))
    (root / "corpus.json").symlink_to(root / "inner.json")
    assert len(discover(root)) == 1


def test_a_manifest_that_is_a_fifo_or_a_folder_is_refused(corpus: Path, tmp_path: Path) -> None:
    from dmt22.learn.corpus import discover

    root = _copy(corpus, tmp_path / "syn")
    (root / "corpus.json").unlink()
    os.mkfifo(root / "corpus.json")
    with pytest.raises(BadFileError, match="not a regular file"):
        discover(root)
    (root / "corpus.json").unlink()
    (root / "corpus.json").mkdir()
    with pytest.raises(BadFileError, match="not a regular file"):
        discover(root)


def test_discover_names_a_missing_folder_or_a_file(tmp_path: Path) -> None:
    from dmt22.learn.corpus import discover

    with pytest.raises(FileNotFoundError) as e:
        discover(tmp_path / "none")
    assert e.value.filename == str(tmp_path / "none")
    (tmp_path / "f").write_text("x")
    with pytest.raises(BadFileError, match="not a folder"):
        discover(tmp_path / "f")
