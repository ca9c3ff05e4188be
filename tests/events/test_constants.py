"""One source for each default: stubs, bindings, Python API and CLI agree with the core.

The core's filter defaults are what a chain built with no options reports (``config()``);
``dmt22.filters.DEFAULTS`` must be that mapping, ``_core.pyi`` (read with ``ast``) and the
bindings' runtime signature must declare the same defaults, and the ``dmt22 filter`` options
must default to them and say so in their help. The step, bin and window defaults of the
features and the streaming classifier are checked the same way against the functions that use
them.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
from pathlib import Path
from typing import Any

import dmt22
import pytest
from dmt22 import _core, features
from dmt22.cli import build_parser
from dmt22.features import tonic as transforms
from dmt22.filters.chain import DEFAULTS, FILTER_NAMES, FilterChain, FilterConfig
from dmt22.run import infer, live

STUBS = Path(dmt22.__file__).with_name("_core.pyi")


def core_defaults() -> dict[str, Any]:
    """The core's defaults: the configuration of a chain given no options."""
    return dict(_core.FilterChain(240, 180).config())


def stub_functions() -> dict[str, ast.FunctionDef]:
    """Every function of the stubs by qualified name (``FilterChain.__new__``, ``roi``...)."""
    tree = ast.parse(STUBS.read_text(encoding="utf-8"))
    out: dict[str, ast.FunctionDef] = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = node
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    out[f"{node.name}.{item.name}"] = item
    return out


def stub_defaults(fn: ast.FunctionDef) -> dict[str, Any]:
    """Parameter name -> default (a literal) of one stub function."""
    args = fn.args
    positional = [*args.posonlyargs, *args.args]
    pairs = list(
        zip(positional[len(positional) - len(args.defaults) :], args.defaults, strict=True)
    )
    pairs += [
        (a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None
    ]
    return {a.arg: ast.literal_eval(d) for a, d in pairs}


def subcommand(name: str) -> argparse.ArgumentParser:
    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    parser: argparse.ArgumentParser = choices[name]
    return parser


def option(parser: argparse.ArgumentParser, dest: str) -> argparse.Action:
    found = [a for a in parser._actions if a.dest == dest]
    assert len(found) == 1, f"{parser.prog}: {len(found)} options write {dest!r}"
    return found[0]


def test_defaults_is_the_cores_read_only_mapping() -> None:
    assert dict(DEFAULTS) == core_defaults()
    assert set(DEFAULTS) == set(FilterConfig.__annotations__)
    assert set(FILTER_NAMES) <= set(DEFAULTS)
    with pytest.raises(TypeError):
        DEFAULTS["subsample"] = 2  # type: ignore[index]
    # the Python chain built with no options is the core's default chain
    assert FilterChain(240, 180).config == core_defaults()


def test_stubs_declare_the_cores_defaults() -> None:
    functions = stub_functions()
    chain = stub_defaults(functions["FilterChain.__new__"])
    missing = sorted(set(DEFAULTS) - set(chain))
    assert not missing, f"_core.pyi FilterChain.__new__ lacks {missing}"
    assert {k: chain[k] for k in DEFAULTS} == core_defaults()
    # every stub parameter named like a chain option has the core's default (None is "off":
    # a reader's step_us=None does not cut by time at all)
    for qualname, fn in functions.items():
        for name, value in stub_defaults(fn).items():
            if name in DEFAULTS and value is not None:
                assert value == DEFAULTS[name], f"_core.pyi {qualname}({name}={value!r})"


def test_bindings_signature_declares_the_cores_defaults() -> None:
    params = inspect.signature(_core.FilterChain).parameters
    runtime = {k: params[k].default for k in DEFAULTS if k in params}
    assert runtime == core_defaults()
    stub = stub_defaults(stub_functions()["FilterChain.__new__"])
    assert {k: p.default for k, p in params.items()} == stub


def test_filter_options_default_to_the_core() -> None:
    parser = subcommand("filter")
    for name, value in core_defaults().items():
        action = option(parser, name)
        assert action.default == value, f"dmt22 filter {action.option_strings}"
        shown = ("on" if value else "off") if isinstance(value, bool) else str(value)
        assert action.help is not None
        assert f"(default {shown})" in action.help, f"{action.option_strings}: {action.help}"
    # what the parser gives with no options is the core's chain, key for key
    from dmt22.cli.options import filter_config

    assert filter_config(parser.parse_args(["in.npz"])) == core_defaults()
    assert option(parser, "subsample").option_strings == ["--subsample", "-s"]


def test_filter_options_reach_the_chain() -> None:
    """Each option changes its key and no other (the option maps to the right keyword)."""
    from dmt22.cli.options import filter_config

    parser = subcommand("filter")
    argv = {
        "subsample": ["-s", "2"],
        "dt_ba_us": ["--dt-ba-us", "7"],
        "dt_refr_us": ["--dt-refr-us", "8"],
        "dt_pol_us": ["--dt-pol-us", "9"],
        "hot_pixel_rule": ["--hot-pixel-rule", "paper-literal"],
    }
    argv["step_us"] = ["--step-us", "11"]
    for name in FILTER_NAMES:
        flag = name.replace("_", "-")
        argv[name] = [f"--no-{flag}" if DEFAULTS[name] else f"--{flag}"]
    assert set(argv) == set(DEFAULTS)
    for name, extra in argv.items():
        config = filter_config(parser.parse_args(["in.npz", *extra]))
        changed = {k for k in config if config[k] != DEFAULTS[k]}
        assert changed == {name}, (extra, changed)
        FilterChain(240, 180, **config)  # the core takes it


def test_step_and_frame_defaults_agree() -> None:
    roi_step = list(inspect.signature(features.roi).parameters.values())[1]
    tbr = inspect.signature(features.tbr).parameters
    cli = subcommand("features")
    assert option(cli, "step_us").default == roi_step.default == 30_000
    assert option(cli, "dt_bin_us").default == tbr["dt_bin_us"].default
    assert option(cli, "bits").default == tbr["bits"].default
    fields = {f.name: f.default for f in dataclasses.fields(transforms.ToRoi)}
    assert fields["step_us"] == roi_step.default
    fields = {f.name: f.default for f in dataclasses.fields(transforms.ToTbr)}
    assert (fields["dt_bin_us"], fields["bits"]) == (tbr["dt_bin_us"].default, tbr["bits"].default)
    # the core's accumulators, as the stubs declare them
    stubs = stub_functions()
    roi_acc = stub_defaults(stubs["RoiAccumulator.__new__"])
    assert roi_acc[roi_step.name] == roi_step.default
    tbr_acc = stub_defaults(stubs["TbrAccumulator.__new__"])
    assert (tbr_acc["dt_bin_us"], tbr_acc["bits"]) == (
        tbr["dt_bin_us"].default,
        tbr["bits"].default,
    )


@pytest.mark.parametrize("command", ["classify", "live"])
def test_stream_window_defaults_agree(command: str) -> None:
    parser = subcommand(command)
    stream = inspect.signature(infer.Classifier.stream).parameters
    run = inspect.signature(live.run).parameters
    for name in ("context_steps", "lookahead_steps"):
        assert option(parser, name).default == stream[name].default == run[name].default
