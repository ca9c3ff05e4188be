"""Make the built-in models shipped in the wheel (python/dmt22/run/models/).

    python benches/train_builtin.py [--work /tmp/builtin] [--threads 2]

For each recipe of dmt22.learn.builtin (the corpus and the training configuration, both
written into the model's metadata): synthesise the corpus, train, export the ONNX file into
the package. tests/learn/test_builtin.py checks that the shipped file is what its recipe
describes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dmt22.learn.builtin import RECIPES, make
from dmt22.run.builtin import BUILTIN

MODELS = Path(__file__).resolve().parents[1] / "python" / "dmt22" / "run" / "models"


def main(argv: list[str] | None = None) -> int:
    """Make every built-in model, or those named."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"of {', '.join(RECIPES)} (all)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/dmt22-builtin"), metavar="DIR")
    ap.add_argument("--threads", type=int, help="threads (default: all cores)")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.names) - set(RECIPES))
    if unknown:
        ap.error(f"no recipe {', '.join(unknown)}; there are {', '.join(RECIPES)}")
    for name in args.names or list(RECIPES):
        summary = make(name, args.work / name, MODELS / BUILTIN[name], threads=args.threads)
        print(f"builtin:{name}: {summary['bytes']:,} bytes to {summary['path']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
