"""The command line, run in-process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import dmt22
import pytest
from dmt22.cli import main
from helpers import edat24_path


def test_help_and_version(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--help"], ["filter", "--help"]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 0
    assert "--dt-ba-us" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--version"])
    assert dmt22.__version__ in capsys.readouterr().out


def test_every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    from dmt22.cli import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert set(commands) >= {
        "filter",
        "synth",
        "features",
        "info",
        "train",
        "evaluate",
        "export",
        "classify",
        "live",
        "replay",
        "demo",
        "bench",
    }
    for name in commands:
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        assert exit_info.value.code == 0, name
        assert "usage: dmt22 " + name in capsys.readouterr().out


def test_console_script_is_installed() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "dmt22.cli", "--version"], check=True, capture_output=True, text=True
    ).stdout
    assert out.strip() == f"dmt22 {dmt22.__version__}"


def test_filter_prints_a_table_and_writes_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "kept.npz"
    assert main(["filter", str(edat24_path("place")), "-o", str(out), "-s", "2"]) == 0
    text = capsys.readouterr().out
    assert "background_activity" in text
    assert "kept" in text
    kept = dmt22.io.read(out)
    expected = dmt22.filters.apply(dmt22.io.read(edat24_path("place")), subsample=2)
    assert kept.equals(expected)
    assert f"{len(kept):,}" in text


def test_filter_json_adds_up(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["filter", str(edat24_path("idle")), "--json", "--no-hot-pixel", "--polarity"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["config"]["hot_pixel"] is False
    assert stats["config"]["polarity"] is True
    assert stats["events_in"] == 42_177
    assert stats["events_kept"] + sum(stats["first_removed"].values()) == stats["events_in"]
    assert sum(stats["packets"]["events_in"]) == stats["events_in"]
    assert stats["alone_removed"]["hot_pixel"] == 0


def test_filter_plot(tmp_path: Path) -> None:
    fig = tmp_path / "curves.png"
    assert main(["filter", str(edat24_path("screw")), "--plot", str(fig)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.stat().st_size > 10_000


def test_bad_input_exits_1_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["filter", str(tmp_path / "missing.npz")]) == 1
    err = capsys.readouterr().err
    assert "missing.npz" in err
    assert err.startswith("dmt22 filter: error: "), err
    assert err.count("\n") == 1, err
    assert main(["filter", str(edat24_path("idle")), "-s", "3"]) == 1
    assert "power of two" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):
        main(["--debug", "filter", str(tmp_path / "missing.npz")])


def test_bench_quick(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    names = [r["case"] for r in rows]
    assert names[0] == "read AEDAT 2.0"
    assert "features.roi (30 ms steps)" in names
    assert all(r["events"] > 3_000_000 and r["median_mev_s"] > 0 for r in rows)
    assert main(["bench", "--runs", "0"]) == 1


def test_bench_names_the_cpu_and_the_filter_kernel(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from dmt22.run import bench

    assert bench.cpu_model()
    assert bench.filter_kernel() in ("AVX-512", "AVX2", "portable")
    monkeypatch.setenv("DMT22_KERNEL", "portable")
    assert bench.filter_kernel() == "portable"
    assert bench.filter_kernel_line().startswith("filter kernel portable (this CPU runs portable")
    monkeypatch.setenv("DMT22_KERNEL", "avx9")
    assert "names no loop" in bench.filter_kernel_line()


def test_python_dash_m_dmt22_is_the_command() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "dmt22", "--version"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith(dmt22.__version__)


def test_live_on_udp_port_0_says_the_port_it_bound(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "0.2"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("listening on"))
    port = int(line.split()[2].rsplit(":", 1)[1])
    assert 0 < port < 65536
