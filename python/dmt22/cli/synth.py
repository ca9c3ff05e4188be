"""Write the synthetic DMT22-like corpus.

Write the synthetic corpus in the DMT22 layout (subject<k>/<setup>/<object>_<take>.npz with a
per-event origin column, _labels.csv, corpus.json): 5 subjects, subject 5 also with the mirrored
left-sided setup, 3 objects, 4 takes = 72 recordings. Deterministic for a seed. With
--benches N: N varied benches of --subjects subjects each (bench of each recording in corpus.json).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, TextIO

import numpy as np

from dmt22 import io
from dmt22._paths import load_npy, open_input
from dmt22._schema import read_json
from dmt22.cli.numeric import PNG_FIGURE, SEED, THREADS, integer, real
from dmt22.cli.options import add_command, add_keyword_options, keyword_values
from dmt22.errors import Dmt22Error
from dmt22.io.npz import read_npz
from dmt22.synth.scene import MIN_DURATION_S, write_corpus

#: Longest synthetic recording (s): 10 minutes, 24 times the paper's 25 s. A recording is made
#: whole in memory: 64 bytes of shapes per ms and some 76,000 events per s (about 3 MB per
#: second at the peak), so an hour would already want some 10 GB.
MAX_DURATION_S = 600.0

# The options that are keywords of dmt22.synth.write_corpus, with their help.
_CORPUS = {
    "subjects": "subjects",
    "takes": "takes per object",
    "seed": "seed",
    "duration_s": f"recording length in s ({MIN_DURATION_S:g}: 1 ms per scripted primitive, "
    f"to {MAX_DURATION_S:g})",
    "benches": "varied benches to draw, each with its own layout, camera, light, sensor, noise "
    "and a detailed hand, and --subjects subjects (0: the paper's one bench, the default "
    "corpus; see docs/corpus.md)",
}
# Their ranges. A negative --benches passes the type, so that the command says why (exit 1).
_CORPUS_TYPES = {
    "subjects": integer(1, 1000),
    "takes": integer(1, 1000),
    "seed": SEED,
    "duration_s": real(MIN_DURATION_S, MAX_DURATION_S, " s"),
    "benches": integer(-1000, 1000),
}


def add_parser(sub: Any) -> None:
    """Add ``synth`` to the ``dmt22`` subparsers."""
    y = add_command(sub, "synth", __doc__)
    y.add_argument("output", metavar="OUT", nargs="?", help="folder to write (created)")
    y.add_argument(
        "--preview",
        type=PNG_FIGURE,
        metavar="FIG.png",
        help="draw frames of one recording (the first of the corpus) with their labels",
    )
    add_keyword_options(y, write_corpus, _CORPUS, _CORPUS_TYPES)
    y.add_argument("--threads", type=THREADS, default=None, help="threads (default: all cores)")
    y.add_argument(
        "--format",
        choices=["npz", "aedat2"],
        default="npz",
        help="npz (with the origin column) or jAER AEDAT 2.0 (origins in _origin.npy)",
    )
    y.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Write the corpus (and its preview), or only the preview of one recording."""
    from dmt22 import synth

    if args.subjects < 1 or args.takes < 1 or args.duration_s <= 0 or args.benches < 0:
        raise Dmt22Error("--subjects and --takes must be >= 1, --duration-s > 0 and --benches >= 0")
    if args.output is None and args.preview is None:
        raise Dmt22Error("give a folder to write the corpus to, or --preview FIG.png")
    if args.output is None:
        return _preview_only(args, out)
    start = time.perf_counter()

    def progress(done: int, total: int, path: str) -> None:
        bar = "#" * (30 * done // total)
        sys.stderr.write(f"\r[{bar:<30}] {done}/{total} {path:<45}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    root = synth.write_corpus(
        args.output,
        **keyword_values(args, _CORPUS),
        threads=args.threads,
        format=args.format,
        progress=progress,
    )
    manifest = read_json(root / "corpus.json")
    n = sum(r["events"] for r in manifest["recordings"])
    out.write(
        f"wrote {len(manifest['recordings'])} recordings, {n:,} events, to {root} "
        f"in {time.perf_counter() - start:.1f} s\n"
    )
    if args.preview is not None:
        from dmt22 import labels
        from dmt22.view import plots

        first = manifest["recordings"][0]
        if "origin" in first:
            origin = load_npy(first["origin"], root=root)
        else:
            with open_input(root / first["path"]) as f:
                origin = read_npz(root / first["path"], file=f)["origin"]
        events = io.read(root / first["path"])
        segments = labels.read_labels(root / first["labels"])
        plots.preview(events, segments, args.preview, origin=origin, title=first["path"])
        out.write(f"wrote {args.preview}\n")
    return 0


def _preview_only(args: argparse.Namespace, out: TextIO) -> int:
    from dmt22 import synth
    from dmt22.view import plots

    bench = synth.Bench.draw(1, args.seed) if args.benches else None
    rng = np.random.default_rng([args.seed, 99] if bench is None else [args.seed, 99, 1])
    subject = synth.Subject.make(1, rng)
    rec = synth.make_recording(
        subject, "right", "wii_remote", 1, seed=args.seed, duration_s=args.duration_s, bench=bench
    )
    where = "" if bench is None else "bench 1, "
    plots.preview(
        rec.events,
        rec.labels,
        args.preview,
        origin=rec.origin,
        title=f"synthetic {where}subject 1, right setup, wii_remote take 1 (seed {args.seed}); "
        "grey = noise",
    )
    out.write(f"wrote {args.preview} ({len(rec.events):,} events)\n")
    return 0
