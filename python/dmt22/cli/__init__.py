"""The ``dmt22`` command line: one module per subcommand, assembled here.

Each module of this package (``filter``, ``info``, ``train``, ...) has ``add_parser(sub)``,
which declares the subcommand, and ``run(args, out)``, which runs it and returns the exit
status; its docstring is the command's help (first line) and description (the rest). Options
that several commands share are declared once in :mod:`dmt22.cli.options`. A new command is a
new module and its name in ``COMMANDS``. ``main`` is testable in-process.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from dmt22 import __version__
from dmt22.errors import Dmt22Error

#: The subcommands' modules, in the order ``dmt22 --help`` lists them.
# fmt: off
COMMANDS: tuple[str, ...] = (
    "filter", "synth", "features", "info", "train", "evaluate", "export", "classify", "live",
    "demo", "bench", "replay", "grid", "view", "render", "denoise_bench",
)
# fmt: on


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``dmt22``."""
    parser = argparse.ArgumentParser(
        prog="dmt22",
        description="Recognise assembly primitives from event-camera data: filters, features, "
        "classifiers (Duarte & Neto).",
    )
    parser.add_argument("--version", action="version", version=f"dmt22 {__version__}")
    parser.add_argument("--debug", action="store_true", help="on an error, show the full traceback")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


#: Exit status for an error that is not the user's: a bug in dmt22 (or in a library it calls).
INTERNAL_ERROR = 70


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 on success; 2 for a bad command line (argparse); 1 for bad input: a :mod:`dmt22.errors`
    class (a bad file, a limit passed, a bad value), a file that cannot be opened (OSError) or a
    missing optional package (ImportError), as one line ``dmt22 CMD: error: ...`` on stderr.
    Anything else is a bug, never disguised as bad input: one line ``dmt22 CMD: internal
    error: ...`` and status 70 (``INTERNAL_ERROR``). ``--debug`` shows the traceback of either.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.run(args, sys.stdout)
    except (Dmt22Error, OSError, ImportError) as e:
        if args.debug:
            raise
        print(f"dmt22 {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"dmt22 {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if args.debug:
            raise
        print(
            f"dmt22 {args.command}: internal error: {type(e).__name__}: {_one_line(e)} "
            "(a bug in dmt22: please report it; --debug shows the traceback)",
            file=sys.stderr,
        )
        return INTERNAL_ERROR
    return status


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__
