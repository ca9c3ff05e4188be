"""Options and helpers that several subcommands share, each declared once.

The filter options take their defaults from :data:`dmt22.filters.DEFAULTS` (the core's values),
the training options are the same for ``dmt22 train`` and ``dmt22 grid``, and the streaming
classifier options the same for ``dmt22 classify --stream`` and ``dmt22 live``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import inspect
import json
import math
import os
import stat
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TextIO, TypeVar

from dmt22 import _args
from dmt22.cli import numeric
from dmt22.cli.numeric import SPAN_US, STEP_US, Checked, integer, real
from dmt22.errors import Dmt22Error
from dmt22.filters.chain import DEFAULTS, FILTER_NAMES
from dmt22.io.reader import ReadOptions

T = TypeVar("T")

STREAM_HELP = (
    "AEDAT 4: the event stream to read, by id or originalOutputName (default: the first EVTS)"
)

_SWITCH_HELP = {
    "first_event": "First Event filter (removes a cell's first event)",
    "background_activity": "Background Activity filter (needs support within dt_ba)",
    "hot_pixel": "Hot Pixel filter (removes a repeat of the cell's last pixel)",
    "refractory": "Refractory filter (removes events within dt_refr of the cell's last)",
    "polarity": "Polarity filter (needs an opposite-polarity neighbour within dt_pol)",
}

# (flag, metavar, help, type) of the chain's valued options; the switches are FILTER_NAMES.
# subsample: the core takes powers of two up to 1024 (and says so for 3); times up to 2^40 us.
_VALUE_HELP = {
    "subsample": ("--subsample", "S", "cell side in pixels, a power of two", integer(1, 1024)),
    "dt_ba_us": ("--dt-ba-us", "US", "Background Activity support time in us", SPAN_US),
    "dt_refr_us": ("--dt-refr-us", "US", "refractory period in us", SPAN_US),
    "dt_pol_us": ("--dt-pol-us", "US", "polarity support time in us", SPAN_US),
    "step_us": ("--step-us", "US", "statistics packet length in us", STEP_US),
}

# The checked type of every numeric TrainConfig field the command line offers (add_training_options
# refuses a numeric field missing here). Steps are 30 ms each; the augmentation ranges are
# TrainConfig's own.
_TRAINING_TYPES: dict[str, Checked] = {
    "epochs": integer(1, 100_000),
    "batch_size": integer(1, 65_536),
    "window_steps": integer(1, 100_000),
    "windows_per_recording": integer(1, 100_000),
    "lr": real(0, 10, above=True),
    "hidden": integer(1, 4096),
    "patience": integer(1, 100_000),
    "repeats": integer(1, 1000),
    "shift_px": real(0, float(numeric.SENSOR_SIDE.hi), " pixels"),
    "scale": real(1, 100),
    "rotation": real(0, 1, " rad"),
    "pace": real(1, 4),
    "activity": real(1, 4),
}


def add_command(sub: Any, name: str, doc: str | None, *more: str) -> argparse.ArgumentParser:
    """Add subcommand `name`, its help and description taken from its module's docstring.

    The docstring's first line (less its full stop) is the one-line help of ``dmt22 --help``;
    the rest, followed by the sentences `more`, is the description of ``dmt22 NAME --help``.
    """
    summary, _, rest = (doc or "").strip().partition("\n")
    summary = summary.rstrip(".")
    if summary[1:2].islower():
        summary = summary[0].lower() + summary[1:]
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=summary, description=" ".join([*rest.split(), *more])
    )
    return parser


def add_keyword_options(
    parser: Any,
    func: Callable[..., Any],
    helps: Mapping[str, str],
    types: Mapping[str, Checked] | None = None,
) -> None:
    """Add ``--a-name`` for each keyword ``a_name`` of `func` in `helps` (keyword -> help).

    The option's default is that of `func`'s signature (a number), so the command and the
    function it calls cannot disagree; each help ends with "(default ...)". Its type is the
    checked type in `types` (:mod:`dmt22.cli.numeric`, the option's range); a keyword missing
    there gets a finite float, or an int of at most 2^62 in size, as its default is.
    :func:`keyword_values` reads the options back. `parser` may be an argument group.
    """
    params = inspect.signature(func).parameters
    for name, text in helps.items():
        default = params[name].default
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError(f"{func.__name__}({name}=...) has no numeric default: {default!r}")
        kind = (types or {}).get(name) or _any_number(default)
        parser.add_argument(
            f"--{name.replace('_', '-')}",
            type=kind,
            default=default,
            help=f"{text} (default {default})",
        )


def _any_number(default: float) -> Checked:
    """Return the widest checked type of a number like `default` (int within 2^62, finite float)."""
    if isinstance(default, int):
        return integer(-(1 << 62), 1 << 62)
    return real(-math.inf, math.inf)


def keyword_values(args: argparse.Namespace, helps: Mapping[str, str]) -> dict[str, Any]:
    """Return the values of the options :func:`add_keyword_options` added, by keyword."""
    return {name: getattr(args, name) for name in helps}


def add_filter_options(parser: argparse.ArgumentParser) -> None:
    """Add the filter chain's options, defaults from :data:`dmt22.filters.DEFAULTS`."""
    g = parser.add_argument_group("filter options (defaults: the paper's chain)")
    for name, default in DEFAULTS.items():
        if name in FILTER_NAMES or name not in (*_VALUE_HELP, "hot_pixel_rule"):
            continue  # tests/test_constants.py checks that every key has its option
        if name == "hot_pixel_rule":
            g.add_argument(
                "--hot-pixel-rule",
                choices=["same-pixel", "paper-literal"],
                default=default,
                help=f"hot pixel test (default {default})",
            )
            continue
        flag, metavar, text, kind = _VALUE_HELP[name]
        extra = ("-s",) if name == "subsample" else ()
        g.add_argument(
            flag,
            *extra,
            dest=name,
            type=kind,
            default=default,
            metavar=metavar,
            help=f"{text} (default {default})",
        )
    for name in FILTER_NAMES:
        on = bool(DEFAULTS[name])
        g.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            action=argparse.BooleanOptionalAction,
            default=on,
            help=f"{_SWITCH_HELP[name]} (default {'on' if on else 'off'})",
        )


def filter_config(args: argparse.Namespace) -> dict[str, Any]:
    """Return the chain's keyword configuration from the options of :func:`add_filter_options`."""
    return {name: getattr(args, name) for name in DEFAULTS if hasattr(args, name)}


def add_training_options(parser: argparse.ArgumentParser, title: str = "training") -> None:
    """Add the options of one training run (``dmt22 train``; ``dmt22 grid`` for every cell).

    One option per field of :class:`dmt22.learn.config.TrainConfig` that carries a help text,
    its type, default and choices taken from the field, so the command line and the config
    cannot disagree (``tests/cli`` checks it). A bool field is ``--name/--no-name``.
    """
    from dmt22.learn.config import TrainConfig, cli_fields

    t = parser.add_argument_group(title)
    defaults = TrainConfig()
    for f in cli_fields():
        flag = f"--{f.name.replace('_', '-')}"
        default = getattr(defaults, f.name)
        text = f.metadata["help"]
        if isinstance(default, bool):
            t.add_argument(
                flag,
                dest=f.name,
                action=argparse.BooleanOptionalAction,
                default=default,
                help=f"{text} (default {'on' if default else 'off'})",
            )
            continue
        extra: dict[str, Any] = {}
        if "choices" in f.metadata:
            extra["choices"] = list(f.metadata["choices"])
        if "metavar" in f.metadata:
            extra["metavar"] = f.metadata["metavar"]
        kind: Any = None
        if f.metadata.get("type") in (int, float) or type(default) in (int, float):
            if f.name not in _TRAINING_TYPES:
                raise TypeError(f"TrainConfig.{f.name} needs its range in _TRAINING_TYPES")
            kind = _TRAINING_TYPES[f.name]
        shown = "" if default is None or "(default" in text else f" (default {default})"
        t.add_argument(flag, dest=f.name, type=kind, default=default, help=text + shown, **extra)


def training_options(args: argparse.Namespace, *, lrcn: bool) -> dict[str, Any]:
    """Return the :class:`dmt22.learn.config.TrainConfig` fields of :func:`add_training_options`.

    `lrcn` says whether an LRCN-TBR model is trained: then ``--cnn alexnet`` needs
    ``--alexnet-weights`` (a file, or ``none``), else ValueError.
    """
    from dmt22.learn.config import cli_fields

    if lrcn and args.cnn == "alexnet" and args.alexnet_weights is None:
        raise Dmt22Error(
            "--cnn alexnet needs --alexnet-weights PATH (torchvision's ImageNet file) or "
            "--alexnet-weights none to train it from scratch"
        )
    out = {f.name: getattr(args, f.name) for f in cli_fields()}
    if out["alexnet_weights"] == "none":
        out["alexnet_weights"] = None
    return out


def add_stream_options(parser: argparse.ArgumentParser) -> None:
    """Add the streaming classifier's window (``classify --stream``, ``live``).

    Both in 30 ms steps, at most 100,000 (50 minutes); the classifier checks that the look-ahead
    is shorter than the window.
    """
    parser.add_argument(
        "--context-steps",
        type=integer(1, 100_000),
        default=100,
        help="BiLSTM window in steps (default 100)",
    )
    parser.add_argument(
        "--lookahead-steps",
        type=integer(0, 100_000),
        default=5,
        help="steps after a step before it is decided (latency; default 5 = 150 ms)",
    )


def add_read_options(parser: argparse.ArgumentParser, stream_flag: str = "--stream") -> None:
    """Add the options of how an input is read, one group for every command that reads.

    ``--chip``, ``--width``, ``--height``, ``--stream``, ``--topic`` and ``--flip-x``: the
    keywords of :class:`dmt22.io.ReadOptions`, which :func:`read_options` gives back for
    ``dmt22.io.open``. A command whose ``--stream`` means something else names the AEDAT 4
    stream option `stream_flag`.
    """
    g = parser.add_argument_group("reading the input")
    g.add_argument(
        "--chip",
        help="the chip when the header names none or an unknown one (AEDAT: DAVIS240C, "
        "DAVIS346, DVS128...); also the chip written where the output names one",
    )
    g.add_argument(
        "--width",
        type=numeric.SENSOR_SIDE,
        metavar="PX",
        help="sensor width in pixels, in place of the file's (needed by files with no size: "
        "header-less Prophesee RAW, HDF5 without attributes, v2e HDF5, DAT without a size, "
        "Event Stream 1 DVS)",
    )
    g.add_argument(
        "--height",
        type=numeric.SENSOR_SIDE,
        metavar="PX",
        help="sensor height in pixels, as --width",
    )
    g.add_argument(stream_flag, dest="input_stream", metavar="STREAM", help=STREAM_HELP)
    g.add_argument(
        "--topic", help="ROS bags: the topic of event arrays to read (default: the only one)"
    )
    g.add_argument(
        "--flip-x",
        action="store_true",
        help="read x as width - 1 - x (jAER's view: its DVS128 and DAVIS extractors flip x); "
        "by default x is as the file stores it",
    )


def read_options(args: argparse.Namespace) -> ReadOptions:
    """Return the :class:`dmt22.io.ReadOptions` of the options :func:`add_read_options` added."""
    return ReadOptions(
        chip=args.chip,
        width=args.width,
        height=args.height,
        stream=stream_arg(args.input_stream),
        topic=args.topic,
        flip_x=args.flip_x,
    )


def add_publish_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--publish`` (``classify``, ``live``): where each decision is published."""
    parser.add_argument(
        "--publish",
        action="append",
        default=[],
        metavar="SINK",
        help="publish every decision (dmt22.decision/1 JSON) to jsonl:PATH (jsonl:- for stdout), "
        "udp://HOST:PORT, mqtt://HOST[:PORT]/TOPIC[?qos=0|1] or mcap:PATH (ROS 2 vision_msgs); "
        "repeat for several",
    )


def open_sinks(args: argparse.Namespace, out: TextIO) -> tuple[list[Any], TextIO]:
    """Make the sinks of ``--publish`` (each checked before anything runs); say where to print.

    With ``jsonl:-`` the decisions own stdout, so the command's report goes to stderr.
    """
    from dmt22.run.publish import open_sink

    sinks = [open_sink(spec) for spec in args.publish]
    return sinks, (sys.stderr if "jsonl:-" in args.publish else out)


def publish_files(specs: Sequence[str]) -> list[tuple[str, str]]:
    """Return (option, path) for each ``--publish`` spec that writes a file (``jsonl:``, ``mcap:``).

    ``jsonl:-`` (stdout) is no file. The pairs are for :func:`distinct_outputs`.
    """
    out = []
    for spec in specs:
        kind, _, path = spec.partition(":")
        if kind in ("jsonl", "mcap") and path and path != "-":
            out.append((f"--publish {kind}:", path))
    return out


def _output_key(path: str) -> tuple[str, ...] | None:
    """Where writing `path` lands: its real folder and its name (a link at the name is replaced).

    A character device (``/dev/null``) takes any number of writers: None. Two spellings of one
    file (``x``, ``./x``, ``d/../x``, a linked folder) give the same key.
    """
    p = os.path.abspath(path)
    with contextlib.suppress(OSError):
        if stat.S_ISCHR(os.stat(p).st_mode):
            return None
    folder, name = os.path.split(p)
    return (os.path.realpath(folder), name)


def distinct_outputs(*named: tuple[str, str | os.PathLike[str] | None]) -> None:
    """Refuse (Dmt22Error, one line) two outputs of one command that name the same file.

    `named`: (option, path or None) for every file the command writes (``-o``, ``--plot``,
    ``--save``, each ``--publish`` file sink: :func:`publish_files`). Checked before anything
    starts, so two writers never race on one file (each would report all it sent, and the file
    would hold neither copy whole).
    """
    seen: dict[tuple[str, ...], str] = {}
    for option, path in named:
        if path is None:
            continue
        key = _output_key(os.fspath(path))
        if key is None:
            continue
        shown = option + os.fspath(path) if option.endswith(":") else f"{option} {path}"
        if key in seen:
            raise Dmt22Error(
                f"{shown} and {seen[key]} name the same file: give each output its own file"
            )
        seen[key] = shown


def stream_arg(text: str | None) -> int | str | None:
    """``--stream``: an AEDAT 4 stream id (digits, at most 10) or its originalOutputName."""
    if text is None:
        return None
    if not text.lstrip("-").isdigit():
        return text
    if len(text) > 10:
        raise Dmt22Error(f"--stream: a stream id is at most 10 digits, got {text:.40}...")
    return int(text)


def comma_list(
    convert: Callable[[str], T], what: str, allowed: Sequence[T] | None = None
) -> Callable[[str], list[T]]:
    """Make an argparse ``type``: comma-separated values, each converted (and in `allowed`).

    A value given twice is refused (it would be run and counted twice). With `allowed` the
    list must not be empty. `convert`
    is a checked type of :mod:`dmt22.cli.numeric` for numbers (the parser's ``item``, which the
    tests look at); its refusal is the list's.
    """

    def parse(text: str) -> list[T]:
        try:
            items = [convert(v.strip()) for v in text.split(",") if v.strip()]
        except argparse.ArgumentTypeError as e:
            raise argparse.ArgumentTypeError(f"comma-separated {what}: {e}") from None
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated {what}, got {text!r:.80}"
            ) from None
        try:
            _args.distinct(items, f"comma-separated {what}")
        except Dmt22Error as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        if allowed is not None and (not items or any(v not in allowed for v in items)):
            raise argparse.ArgumentTypeError(
                f"{what}: comma-separated list of {', '.join(map(str, allowed))}, got {text!r}"
            )
        return items

    parse.item = convert  # type: ignore[attr-defined]
    return parse


def require(what: str, extra: str, *modules: str) -> None:
    """Import each of `modules`, or raise ImportError: what needs them and which extra has them."""
    names = " and ".join([", ".join(modules[:-1]), modules[-1]] if modules[:-1] else modules)
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as e:
            raise ImportError(f"{what} needs {names}: pip install 'dmt22[{extra}]' ({e})") from None


def write_json(obj: Any, out: TextIO, *, indent: int | None = None) -> int:
    """Print `obj` as one JSON document and return 0 (the exit status)."""
    out.write(json.dumps(obj, indent=indent) + "\n")
    return 0
