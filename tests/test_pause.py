"""A recording with a 10-minute pause goes through every command in the memory it needs without
the pause (docs/robustness.md, A 10-minute pause).

A real EDAT24 sample, and the same with every event after its middle moved 600 s later: each
command (tests/pause_rss.py) runs on both in its own process under a 2 GiB address-space
limit. The contract: exit status 0 on both with a peak RSS with the pause at most
:data:`SLACK_MIB` above the one without it, or, for a batch call that asks for the whole dense
span past its ``--max-bytes``, status 1 and one ``LimitError`` line. Before the viewer and the
renderer streamed, ``view --save`` and ``live --view-save`` ended in "cannot allocate 864475200
bytes" and ``render`` in an internal error (a ``MemoryError`` at 1.4 GB).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from helpers import require
from pause_rss import COMMANDS, EDAT24, measure, paused

SAMPLE = "pick"
#: What the pause may cost (MiB): a batch classifier's per-step results over 20,000 steps and
#: the live path's batch of windows (64 MB at most), not a dense span's frames (864 MB).
SLACK_MIB = 96


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return EDAT24 / f"{SAMPLE}_example_events.npy", paused(SAMPLE, tmp_path_factory.mktemp("rec"))


@pytest.mark.parametrize("name", list(COMMANDS))
def test_a_10_minute_pause_costs_no_more_memory(
    name: str, recordings: tuple[Path, Path], tmp_path: Path
) -> None:
    require("onnxruntime", "dmt22[onnx]")
    if name.startswith(("view", "render", "live --view")):
        require("rerun", "dmt22[view]")
        require("imageio_ffmpeg", "dmt22[view]")
    plain, pause = recordings
    a = measure(name, plain, tmp_path / "a")
    b = measure(name, pause, tmp_path / "b")
    shutil.rmtree(tmp_path)  # the TBR frames of the pause are 864 MB on disk
    assert a.status == 0, a.stderr[-2000:]
    if "--max-bytes" in name:  # 20,000 frames (864 MB) past 64 MiB: refused before made
        lines = b.stderr.strip().splitlines()
        assert b.status == 1, b.stderr[-2000:]
        assert len(lines) == 1, lines
        assert "over the limit" in lines[0], lines
        assert "--max-bytes" in lines[0], lines
        return
    assert b.status == 0, b.stderr[-2000:]
    assert "Traceback" not in b.stderr
    assert b.rss_mib < a.rss_mib + SLACK_MIB, (name, a.rss_mib, b.rss_mib)
    if name == "render":  # the pause is about a second of video, said so
        assert "blank steps of pauses" in b.stdout, b.stdout
