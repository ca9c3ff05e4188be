"""Wall time of a grid through Ray (``dmt22 grid``) against the same runs one after another.

Runs ``dmt22 grid`` once and then ``dmt22 train --seed k`` for every run of the grid, back to
back, each side with a fresh feature cache (both make the features), and checks that every
fold's predictions are identical between the two. Prints the times and the speed-up; writes
them as JSON with ``--json``. Example (the README's figure)::

    python benches/bench_grid.py /tmp/corpus --out /tmp/bench-grid --methods rn-roi \\
        --protocols s5-left,s5-right --repeats 1 --epochs 3 --threads 1
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _timed(argv: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("corpus")
    p.add_argument("--out", required=True, help="scratch folder (emptied first)")
    p.add_argument("--methods", default="rn-roi")
    p.add_argument("--protocols", default="s5-left,s5-right")
    p.add_argument("--filters", default="on,off")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--patience", type=int, help="dmt22 train --patience (default its own)")
    p.add_argument("--window-steps", type=int, help="dmt22 train --window-steps (default its own)")
    p.add_argument("--repeats", type=int, help="random / s5-*: splits or seeds (default 5 / 3)")
    p.add_argument("--num-cpus", type=int, help="dmt22 grid --num-cpus (default all)")
    p.add_argument(
        "--threads", type=int, help="dmt22 train --threads of the sequential runs (default all)"
    )
    p.add_argument("--json", metavar="PATH", help="write the figures here")
    args = p.parse_args()
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    dmt22 = [sys.executable, "-m", "dmt22.cli"]
    common = ["--epochs", str(args.epochs)]
    for flag, value in (
        ("--repeats", args.repeats),
        ("--patience", args.patience),
        ("--window-steps", args.window_steps),
    ):
        if value:
            common += [flag, str(value)]
    grid = [*dmt22, "grid", args.corpus, "--out", str(out / "grid"), "--cache", str(out / "c1")]
    grid += ["--methods", args.methods, "--protocols", args.protocols, "--filters", args.filters]
    grid += ["--seeds", str(args.seeds), *common]
    if args.num_cpus:
        grid += ["--num-cpus", str(args.num_cpus)]
    t_grid = _timed(grid)
    runs = list(
        itertools.product(
            args.methods.split(","),
            args.protocols.split(","),
            args.filters.split(","),
            range(args.seeds),
        )
    )
    t_seq = 0.0
    for method, protocol, filters, seed in runs:
        name = f"{method}-{protocol}-{'filters' if filters == 'on' else 'no-filters'}-seed{seed}"
        argv = [*dmt22, "train", args.corpus, "--out", str(out / "seq" / name)]
        argv += ["--method", method, "--protocol", protocol, "--seed", str(seed), *common]
        argv += ["--filters" if filters == "on" else "--no-filters", "--cache", str(out / "c2")]
        if args.threads:
            argv += ["--threads", str(args.threads)]
        t_seq += _timed(argv)
    folds = 0
    for fold in sorted((out / "grid").glob("*/*/predictions.npz")):
        other = out / "seq" / fold.relative_to(out / "grid")
        with np.load(fold) as a, np.load(other) as b:
            for k in a.files:
                if not np.array_equal(a[k], b[k]):
                    raise SystemExit(f"{fold}: {k} differs from the sequential run's")
        folds += 1
    figures = {
        "runs": len(runs),
        "cells": folds,
        "grid_s": round(t_grid, 1),
        "sequential_s": round(t_seq, 1),
        "speedup": round(t_seq / t_grid, 2),
        "sequential_threads": args.threads,
        "cores": os.cpu_count(),
        "load_1min": os.getloadavg()[0],
    }
    print(
        f"{len(runs)} runs, {folds} cells (predictions identical): dmt22 grid {t_grid:.1f} s, "
        f"sequential dmt22 train (--threads {args.threads or 'default'}) {t_seq:.1f} s, "
        f"speed-up {t_seq / t_grid:.2f}x "
        f"({os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
