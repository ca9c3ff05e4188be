"""The CLI options made by ``add_keyword_options`` take their defaults from the function called."""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable
from typing import Any

import pytest
from dmt22 import features, synth
from dmt22.cli import build_parser
from dmt22.cli.options import add_keyword_options, keyword_values
from dmt22.learn.grid import run_grid


def _defaults(func: Callable[..., Any], *names: str) -> dict[str, Any]:
    params = inspect.signature(func).parameters
    return {n: params[n].default for n in names}


@pytest.mark.parametrize(
    ("argv", "func", "names"),
    [
        (["synth", "out"], synth.write_corpus, ("subjects", "takes", "seed", "duration_s")),
        (["features", "in.aedat", "--kind", "roi"], features.roi, ("step_us",)),
        (["features", "in.aedat", "--kind", "tbr"], features.tbr, ("dt_bin_us", "bits")),
        (["grid", "corpus", "-o", "out"], run_grid, ("cpus_per_cell", "max_retries")),
    ],
)
def test_cli_defaults_are_the_functions(
    argv: list[str], func: Callable[..., Any], names: tuple[str, ...]
) -> None:
    args = build_parser().parse_args(argv)
    expected = _defaults(func, *names)
    assert {n: getattr(args, n) for n in names} == expected
    assert all(type(getattr(args, n)) is type(v) for n, v in expected.items())


def test_keyword_options_parse_types_and_read_back() -> None:
    def f(*, count: int = 3, rate_hz: float = 0.5) -> None: ...

    p = argparse.ArgumentParser()
    helps = {"count": "how many", "rate_hz": "rate in Hz"}
    add_keyword_options(p, f, helps)
    assert "how many (default 3)" in p.format_help()
    args = p.parse_args(["--count", "7", "--rate-hz", "2"])
    assert keyword_values(args, helps) == {"count": 7, "rate_hz": 2.0}
    with pytest.raises(SystemExit):
        p.parse_args(["--count", "1.5"])


def test_keyword_options_need_a_numeric_default() -> None:
    def f(*, threads: int | None = None, on: bool = True) -> None: ...

    for name in ("threads", "on"):
        with pytest.raises(TypeError, match=name):
            add_keyword_options(argparse.ArgumentParser(), f, {name: "x"})
