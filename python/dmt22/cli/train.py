"""Train RN-ROI or LRCN-TBR on a corpus under a protocol (needs dmt22[train]).

Train a classifier on every fold of a protocol: features are made (and cached) per recording,
each fold trains on random windows of its training recordings and their mirrors with a
class-weighted loss, stops early on its validation recordings, checkpoints every epoch and
predicts its test recordings. Seeded.
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22.cli.numeric import SEED, THREADS
from dmt22.cli.options import add_command, add_training_options, require, training_options
from dmt22.learn.config import METHODS, TrainConfig
from dmt22.learn.corpus import EXTRA_PROTOCOLS, PROTOCOLS


def add_parser(sub: Any) -> None:
    """Add ``train`` to the ``dmt22`` subparsers."""
    t = add_command(sub, "train", __doc__)
    t.add_argument("corpus", metavar="CORPUS", help="corpus folder (dmt22 synth writes one)")
    t.add_argument("--out", "-o", required=True, metavar="RUN", help="run folder to write")
    d = TrainConfig()
    t.add_argument("--method", choices=list(METHODS), default=d.method)
    t.add_argument(
        "--protocol",
        choices=PROTOCOLS + EXTRA_PROTOCOLS,
        default=d.protocol,
        help="the paper's protocols, or all: train on every recording (default loso)",
    )
    t.add_argument(
        "--filters",
        action=argparse.BooleanOptionalAction,
        default=d.filters,
        help="apply the paper's filter chain before the features (default on)",
    )
    t.add_argument("--seed", type=SEED, default=d.seed, help=f"seed (default {d.seed})")
    t.add_argument("--resume", action="store_true", help="continue the run in RUN")
    t.add_argument("--cache", metavar="DIR", help="feature cache (default ~/.cache/dmt22)")
    t.add_argument("--no-cache", action="store_true", help="do not cache features")
    t.add_argument("--threads", type=THREADS, help="torch threads (default: all cores)")
    add_training_options(t)
    t.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Train every fold and print each fold's result."""
    require("training", "train", "torch")
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.corpus import default_cache
    from dmt22.learn.train import Trainer

    config = TrainConfig(
        method=args.method,
        protocol=args.protocol,
        filters=args.filters,
        seed=args.seed,
        **training_options(args, lrcn=args.method == "lrcn-tbr"),
    )
    cache = None if args.no_cache else (args.cache or default_cache())
    trainer = Trainer(
        args.corpus, args.out, config, resume=args.resume, cache=cache, threads=args.threads
    )
    for r in trainer.run():
        status = "already done" if r.get("skipped") else f"best val loss {r['best_val_loss']:.4f}"
        out.write(f"fold {r['fold']}: {r['epochs']} epochs, {status}\n")
    out.write(f"run written to {args.out}; next: dmt22 evaluate {args.out}\n")
    return 0
