"""Train the paper's whole grid (methods x protocols x filters x seeds) on Ray.

Train every (method, protocol, filters, seed, fold) cell of the paper's grid as a Ray task,
after a first stage that makes every recording's features (one task per recording and pipeline)
into the feature cache. Each run is written to
DIR/<method>-<protocol>-<filters|no-filters>-seed<k>/ exactly as dmt22 train --seed k writes it;
then dmt22 evaluate DIR/* writes the paper's results table. Started again on the same DIR, it
skips finished cells and resumes the others from their checkpoints. A Ray of its own starts on
this machine (never joining one that runs here already) unless --ray-address or the
RAY_ADDRESS environment variable names a cluster. Needs dmt22[train,cluster].
"""

from __future__ import annotations

import argparse
import time
from typing import Any, TextIO

from dmt22.cli.numeric import THREADS, integer
from dmt22.cli.options import (
    add_command,
    add_keyword_options,
    add_training_options,
    comma_list,
    keyword_values,
    require,
    training_options,
)
from dmt22.learn.config import METHODS
from dmt22.learn.corpus import PROTOCOLS
from dmt22.learn.grid import run_grid

# The Ray options that are numeric keywords of dmt22.learn.grid.run_grid, with their help and
# their range.
_RAY_KEYWORDS = {
    "cpus_per_cell": "cores (and torch threads) per cell",
    "max_retries": "retries of a cell whose worker dies",
}
_RAY_TYPES = {"cpus_per_cell": THREADS, "max_retries": integer(0, 100)}
#: Most seeds of one method: 0 to 999.
_SEED_COUNT = integer(1, 1000)


def _seeds(text: str) -> int | dict[str, int]:
    """``--seeds``: N, or METHOD=N,... (each method of METHODS at most once; N in 1..1000)."""
    try:
        if "=" not in text:
            return _SEED_COUNT(text)
        out = {}
        for item in text.split(","):
            method, n = item.split("=")
            if method.strip() not in METHODS or method.strip() in out:
                raise ValueError(method)
            out[method.strip()] = _SEED_COUNT(n)
        return out
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(
            f"expected N or METHOD=N,... with N in 1..{_SEED_COUNT.hi} and METHOD in "
            f"{', '.join(METHODS)}, got {text!r:.60}"
        ) from None


_seeds.item = _SEED_COUNT  # type: ignore[attr-defined]  # its numbers: checked (tests/cli)


def add_parser(sub: Any) -> None:
    """Add ``grid`` to the ``dmt22`` subparsers."""
    g = add_command(sub, "grid", __doc__)
    g.add_argument("corpus", metavar="CORPUS", help="corpus folder (dmt22 synth writes one)")
    g.add_argument("--out", "-o", required=True, metavar="DIR", help="grid folder (one run each)")
    g.add_argument(
        "--methods",
        type=comma_list(str, "--methods", tuple(METHODS)),
        default=list(METHODS),
        help=f"comma-separated (default {','.join(METHODS)})",
    )
    g.add_argument(
        "--protocols",
        type=comma_list(str, "--protocols", PROTOCOLS),
        default=list(PROTOCOLS),
        help=f"comma-separated (default {','.join(PROTOCOLS)})",
    )
    g.add_argument(
        "--filters",
        type=comma_list(str, "--filters", ("on", "off")),
        default=["on", "off"],
        help="the paper's filter chain: on, off or on,off (default on,off)",
    )
    g.add_argument(
        "--seeds",
        type=_seeds,
        default=1,
        metavar="N|METHOD=N,...",
        help="seeds 0 to N-1 of every method, or per method: rn-roi=3,lrcn-tbr=2 (default 1)",
    )
    add_training_options(g, "training (as dmt22 train)")
    r = g.add_argument_group("Ray")
    r.add_argument(
        "--ray-address",
        metavar="auto|HOST:PORT",
        help="join a running Ray cluster (default: RAY_ADDRESS if set, else start a Ray of its "
        "own on this machine, even where another runs here)",
    )
    r.add_argument("--num-cpus", type=THREADS, help="local Ray: cores to use (default all)")
    add_keyword_options(r, run_grid, _RAY_KEYWORDS, _RAY_TYPES)
    r.add_argument(
        "--cache",
        metavar="DIR",
        help="feature cache (default ~/.cache/dmt22/features; on a cluster: shared storage)",
    )
    g.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Run the grid; status 1 when a cell failed (start it again to retry)."""
    require("dmt22 grid", "train,cluster", "torch", "ray")

    options = training_options(args, lrcn="lrcn-tbr" in args.methods)
    start = time.perf_counter()
    result = run_grid(
        args.corpus,
        args.out,
        methods=args.methods,
        protocols=args.protocols,
        filters=[f == "on" for f in args.filters],
        seeds=args.seeds,
        options=options,
        cache=args.cache,
        address=args.ray_address,
        num_cpus=args.num_cpus,
        **keyword_values(args, _RAY_KEYWORDS),
    )
    wall = time.perf_counter() - start
    out.write(
        f"{len(result.runs)} runs, {result.cells} cells: {len(result.trained)} trained, "
        f"{len(result.skipped)} already done, {len(result.failed)} failed; features "
        f"({result.features} tasks) {result.features_s:.1f} s, cells {result.cells_s:.1f} s, "
        f"wall {wall:.1f} s\n"
    )
    for name, error in sorted(result.failed.items()):
        out.write(f"failed {name}: {error}\n")
    if result.failed:
        out.write("start the same command again to retry the failed cells\n")
        return 1
    out.write(f"grid written to {args.out}; next: dmt22 evaluate {args.out}/*\n")
    return 0
