"""One way to give a sensor size: ``width=``, ``height=``, ``chip=`` on every read path and the
``--width``/``--height``/``--chip`` group of every command that reads.

The end-to-end case is a Prophesee RAW EVT 2.0 file whose header gives no size (written by
faery, its geometry line taken out), filtered from the command line with the size given, and
the output opened by dv-processing (a reader dmt22 did not write).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import build_parser, main

from tests.helpers import require

faery = require("faery", "dmt22[dev]")
dv = require("dv_processing", "dmt22[dev]")

#: The commands that read an event file.
READERS = ("filter", "info", "features", "view", "render", "classify", "denoise-bench")


def sizeless_evt2(path: Path, n: int = 20_000, seed: int = 3) -> np.ndarray:
    """Write a faery EVT 2.0 file of `n` events on 640 x 480 whose header names no size."""
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, faery.EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 2_000_000, n)) + 1_000
    ev["x"] = rng.integers(0, 640, n)
    ev["y"] = rng.integers(0, 480, n)
    ev["on"] = rng.integers(0, 2, n).astype(bool)
    full = path.with_suffix(".full.raw")
    faery.events_stream_from_array(ev, (640, 480)).to_file(str(full), version="evt2")
    data = full.read_bytes()
    lines, pos = [], 0
    while data[pos : pos + 1] == b"%":
        end = data.index(b"\n", pos) + 1
        lines.append(data[pos:end])
        pos = end
    kept = [
        line
        for line in lines
        if not any(k in line.lower() for k in (b"geometry", b"width", b"height"))
    ]
    assert len(kept) < len(lines), lines  # faery's header named the size: now it does not
    path.write_bytes(b"".join(kept) + data[pos:])
    return ev


def test_filter_of_a_sizeless_evt2_file_with_a_size_opens_in_dv_processing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "gen3.raw"
    ev = sizeless_evt2(raw)
    with pytest.raises(ValueError, match="give width and height"):
        dmt22.io.read(raw)
    out = tmp_path / "filtered.aedat4"
    assert main(["filter", str(raw), "--width", "640", "--height", "480", "-o", str(out)]) == 0
    assert "640 x 480" in capsys.readouterr().out
    rec = dv.io.MonoCameraRecording(str(out))
    assert tuple(rec.getEventResolution()) == (640, 480)
    parts = []
    while (batch := rec.getNextEventBatch()) is not None:
        parts.append(batch.numpy())
    got = np.concatenate(parts)
    events = dmt22.io.read(raw, width=640, height=480)
    assert len(events) == len(ev)
    kept = dmt22.filters.apply(events)
    assert 0 < len(got) == len(kept) < len(ev)
    assert np.array_equal(got["timestamp"], kept.t)
    assert np.array_equal(got["x"], kept.x)
    assert np.array_equal(got["y"], kept.y)


def test_every_read_path_takes_the_size(tmp_path: Path) -> None:
    raw = tmp_path / "gen3.raw"
    sizeless_evt2(raw, n=2_000)
    size = {"width": 640, "height": 480}
    assert dmt22.io.sensor_of(raw, **size) == (640, 480, "Prophesee EVT 2.0")
    assert dmt22.io.info(raw, **size)["sensor"] == (640, 480)
    assert dmt22.io.read(raw, **size).sensor == (640, 480)
    chunks = list(dmt22.io.iter_chunks(raw, chunk_events=500, **size))
    assert [c.sensor for c in chunks] == [(640, 480)] * 4
    with dmt22.io.open(raw, **size) as reader:
        assert reader.sensor == (640, 480)
    with pytest.raises(ValueError, match="give width and height"):
        dmt22.io.sensor_of(raw)
    # a file that has a size: the one given replaces it on every path alike, AEDAT included
    npy = tmp_path / "e.npy"
    dmt22.io.write(npy, dmt22.Events([1, 2], [3, 4], [10, 20], [True, False], 240, 180))
    aedat = tmp_path / "e.aedat"
    dmt22.io.write(aedat, dmt22.io.read(npy))
    for path in (npy, aedat):
        wider = {"width": 300, "height": 200}
        assert dmt22.io.sensor_of(path, **wider)[:2] == (300, 200)
        assert dmt22.io.info(path, **wider)["sensor"] == (300, 200)
        assert {c.sensor for c in dmt22.io.iter_chunks(path, **wider)} == {(300, 200)}
        with pytest.raises(ValueError, match="outside"):
            dmt22.io.read(path, width=2, height=2)


def _sub(name: str) -> argparse.ArgumentParser:
    parser = build_parser()
    for action in parser._subparsers._group_actions:  # type: ignore[union-attr]
        if isinstance(action, argparse._SubParsersAction):
            sub: argparse.ArgumentParser = action.choices[name]
            return sub
    raise AssertionError("no subcommands")


@pytest.mark.parametrize("command", READERS)
def test_every_reading_command_has_the_one_option_group(command: str) -> None:
    sub = _sub(command)
    groups = {g.title: g for g in sub._action_groups}
    group = groups["reading the input"]
    flags = {f for a in group._group_actions for f in a.option_strings}
    assert {"--chip", "--width", "--height"} <= flags
    assert "--stream" in flags or command == "classify"  # classify's --stream is its live path
    helps = sub.format_help()
    assert "sensor width in pixels" in helps
