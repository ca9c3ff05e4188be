"""Every numeric option is a checked type: out-of-range, NaN or infinite values end in one line.

The walk over every subcommand's parser keeps a new option from bypassing
:mod:`dmt22.cli.numeric`; the cases are those an independent review found ending in an internal
error (exit 70: OverflowError, ValueError, MemoryError) or in a run that never stops.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dmt22 import io
from dmt22.cli import build_parser, main
from dmt22.cli.numeric import Checked, integer, is_checked, real
from dmt22.errors import LimitError
from helpers import edat24_path

FILE = str(edat24_path("pick"))


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def test_no_option_is_a_bare_int_or_float() -> None:
    commands = _subparsers()
    assert len(commands) >= 16
    seen = 0
    for name, parser in commands.items():
        for action in parser._actions:
            where = f"dmt22 {name} {'/'.join(action.option_strings) or action.dest}"
            kind = action.type
            assert kind not in (int, float), f"{where}: type={kind} (use dmt22.cli.numeric)"
            assert getattr(kind, "item", None) not in (int, float), f"{where}: a list of {kind}"
            if kind is not None:
                # every type is a checked one, or a list of names (grid --methods ...)
                assert is_checked(kind) or getattr(kind, "item", None) is str, where
            if _is_number(action.default) and action.nargs != 0:
                assert is_checked(kind), f"{where}: a numeric default with type {kind}"
            seen += is_checked(kind)
    assert seen >= 40


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run `argv`; return its exit status and its one error line."""
    try:
        status = main(argv)
    except SystemExit as e:
        status = int(e.code or 0)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"dmt22 {argv[0]}: error: "), err
    assert err.rstrip("\n").splitlines()[-1] == lines[0], err
    return status, lines[0]


BIG = "1" + "0" * 5000

CASES = [
    ["filter", FILE, "--subsample", "1099511627776"],
    ["filter", FILE, "--subsample", "0"],
    ["filter", FILE, "--dt-ba-us", "99999999999999999999"],
    ["filter", FILE, "--dt-refr-us", "-1"],
    ["filter", FILE, "--step-us", "0"],
    ["filter", FILE, "--threads", "0"],
    ["filter", FILE, "--chunk-events", BIG],
    ["filter", FILE, "--width", "100000"],
    ["info", FILE, "--height", "nan"],
    ["features", FILE, "--kind", "tbr", "--max-bytes", "-1"],
    ["features", FILE, "--kind", "tbr", "--max-bytes", "0"],
    ["features", FILE, "--kind", "tbr", "--bits", "1099511627776"],
    ["features", FILE, "--kind", "roi", "--step-us", "1e3"],
    ["synth", "s", "--duration-s", "nan"],
    ["synth", "s", "--duration-s", "inf"],
    ["synth", "s", "--duration-s", "-inf"],
    ["synth", "s", "--duration-s", "1e12", "--subjects", "1", "--takes", "1"],
    ["synth", "s", "--duration-s", "601"],
    ["synth", "s", "--subjects", "0"],
    ["synth", "s", "--seed", "-1"],
    ["synth", "s", "--threads", BIG],
    ["render", FILE, "-o", "r.gif", "--fps", "nan"],
    ["render", FILE, "-o", "r.gif", "--fps", "0"],
    ["render", FILE, "-o", "r.gif", "--scale", "-2"],
    ["render", FILE, "-o", "r.gif", "--scale", "100000"],
    ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "nan", "--idle-timeout", "1"],
    ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--idle-timeout", "nan"],
    ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "inf"],
    ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--context-steps", "0"],
    ["classify", "builtin:rn-roi", FILE, "--lookahead-steps", "-1"],
    ["replay", FILE, "--udp", "9", "--speed", "nan"],
    ["replay", FILE, "--udp", "9", "--speed", "1e-300"],
    ["replay", FILE, "--udp", "9", "--repeat", BIG],
    ["replay", FILE, "--udp", "9", "--events-per-datagram", "7875"],
    ["bench", "--runs", "1e9"],
    ["demo", "--seed", "nan"],
    ["train", "c", "-o", "r", "--lr", "nan"],
    ["train", "c", "-o", "r", "--epochs", BIG],
    ["train", "c", "-o", "r", "--shift-px", "inf"],
    ["grid", "c", "-o", "g", "--seeds", BIG],
    ["grid", "c", "-o", "g", "--seeds", "rn-roi=-1"],
    ["grid", "c", "-o", "g", "--max-retries", "-1"],
    ["grid", "c", "-o", "g", "--batch-size", "0"],
    ["denoise-bench", FILE, "-o", "d", "--leak-hz", "nan"],
    ["denoise-bench", FILE, "-o", "d", "--shot-hz", "1,inf"],
    ["denoise-bench", FILE, "-o", "d", "--subsample", "2,1099511627776"],
    ["denoise-bench", FILE, "-o", "d", "--packet-events", "-5"],
]


@pytest.mark.parametrize("argv", CASES, ids=lambda a: " ".join(a[:1] + a[2:])[:60])
def test_out_of_range_values_are_a_usage_error(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    status, line = _refused(argv, capsys)
    assert status == 2, line
    assert "argument --" in line, line
    assert "expected" in line, line
    assert len(line) < 300, line
    assert list(tmp_path.iterdir()) == []  # refused before anything was made


def test_bounds_themselves_are_taken() -> None:
    parse = build_parser().parse_args
    args = parse(["filter", FILE, "-s", "1024", "--dt-ba-us", str(1 << 40), "--threads", "1"])
    assert (args.subsample, args.dt_ba_us, args.threads) == (1024, 1 << 40, 1)
    args = parse(["render", FILE, "-o", "r.gif", "--fps", "0.1", "--scale", "16"])
    assert (args.fps, args.scale) == (0.1, 16)
    args = parse(["synth", "s", "--duration-s", "600", "--seed", str(1 << 62)])
    assert (args.duration_s, args.seed) == (600.0, 1 << 62)
    args = parse(["replay", FILE, "--udp", "9", "--speed", "0"])
    assert args.speed == 0.0
    args = parse(["live", "m", "--udp", "9", "--duration", "0.5", "--idle-timeout", "1e9"])
    assert (args.duration, args.idle_timeout) == (0.5, 1e9)
    args = parse(["features", FILE, "--kind", "tbr", "--max-bytes", "1", "--bits", "8"])
    assert (args.max_bytes, args.bits) == (1, 8)
    assert parse(["denoise-bench", FILE, "-o", "d", "--shot-hz", "0,5"]).shot_hz == [0.0, 5.0]


def test_checked_types_refuse_what_is_not_in_range() -> None:
    count = integer(1, 8)
    assert count(" 3 ") == 3
    for bad in ("0", "9", "1.5", "nan", "", "x", "9" * 5000):
        with pytest.raises(argparse.ArgumentTypeError, match=r"1\.\.8"):
            count(bad)
    rate = real(0, 10, " Hz", above=True)
    assert rate("1e1") == 10.0
    for bad in ("0", "-1", "nan", "inf", "-inf", "10.5", "1e400", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="finite number > 0"):
            rate(bad)
    assert isinstance(count, Checked)
    assert is_checked(rate)
    assert not is_checked(int)
    assert not is_checked(float)


@pytest.mark.parametrize(
    "argv",
    [
        ["filter", FILE, "--plot", "o.xyz"],
        ["filter", FILE, "--plot", "o"],
        ["filter", FILE, "--roc", "o.pdf"],
        ["features", FILE, "--kind", "roi", "--plot", "o.jpg"],
        ["classify", "builtin:rn-roi", FILE, "--plot", "timeline.xyz"],
        ["synth", "--preview", "p.gif"],
    ],
)
def test_an_unknown_figure_extension_is_refused_first(
    argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    status, line = _refused(argv, capsys)
    assert status == 2
    assert ".png" in line, line
    if argv[2:4] == ["--plot", "o.xyz"]:  # filter --plot writes what its extension names
        assert ".pdf" in line, line
        assert ".svg" in line, line
    assert list(tmp_path.iterdir()) == []


def test_filter_plot_writes_the_format_it_names(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    fig = tmp_path / "curves.SVG"
    assert main(["filter", FILE, "--plot", str(fig)]) == 0
    assert b"<svg" in fig.read_bytes()[:500]


def test_a_stream_id_of_too_many_digits_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    status, line = _refused(["info", FILE, "--stream", "7" * 5000], capsys)
    assert status == 1, line
    assert "at most 10 digits" in line, line


def test_render_refuses_a_frame_too_large_to_draw(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("PIL")
    rec = tmp_path / "big.npz"
    side = 4096
    x = np.array([0, side - 1], np.uint16)
    io.write(rec, io.Events(x, x, np.array([0, 60_000], np.int64), np.array([1, 0]), side, side))
    out = tmp_path / "v.gif"
    status, line = _refused(["render", str(rec), "-o", str(out), "--scale", "4"], capsys)
    assert status == 1, line
    assert "smaller --scale" in line, line
    assert not out.exists()


def test_render_frame_bound() -> None:
    from dmt22.cli.render import MAX_FRAME_BYTES, _check_frame

    args = argparse.Namespace(scale=16, output="v.mp4", recording="r.npz")
    _check_frame(args, 240, 180)  # 11,544 x 3,000 pixels: 104 MB
    with pytest.raises(LimitError) as e:
        _check_frame(args, 8192, 8192)
    assert e.value.limit == MAX_FRAME_BYTES
    assert e.value.size > MAX_FRAME_BYTES


def test_as_a_command_nan_options_end_at_once(tmp_path: Path) -> None:
    """The review's cases through the installed command: status 2, no traceback, no hang."""
    cli = [sys.executable, "-m", "dmt22.cli"]
    for argv in (
        ["render", FILE, "-o", str(tmp_path / "r.gif"), "--fps", "nan"],
        ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "nan"],
    ):
        p = subprocess.run([*cli, *argv], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr
        assert "Traceback" not in p.stderr
        assert p.stderr.strip().splitlines()[-1].startswith(f"dmt22 {argv[0]}: error: argument")
