"""Write the synthetic DMT22-like corpus.

Write the synthetic corpus in the DMT22 layout (subject<k>/<setup>/<object>_<take>.npz with a
per-event origin column, _labels.csv, corpus.json): 5 subjects, subject 5 also with the mirrored
left-sided setup, 3 objects, 4 takes = 72 recordings. Deterministic for a seed. With
--benches N: N varied benches of --subjects subjects each (bench of each recording in corpus.json).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, TextIO

import numpy as np

from dmt22 import io
from dmt22.cli.options import add_command, add_keyword_options, keyword_values
from dmt22.synth.scene import write_corpus

# The options that are keywords of dmt22.synth.write_corpus, with their help.
_CORPUS = {
    "subjects": "subjects",
    "takes": "takes per object",
    "seed": "seed",
    "duration_s": "recording length in s",
    "benches": "varied benches to draw, each with its own layout, camera, light, sensor, noise "
    "and a detailed hand, and --subjects subjects (0: the paper's one bench, the default "
    "corpus; see docs/corpus.md)",
}


def add_parser(sub: Any) -> None:
    """Add ``synth`` to the ``dmt22`` subparsers."""
    y = add_command(sub, "synth", __doc__)
    y.add_argument("output", metavar="OUT", nargs="?", help="folder to write (created)")
    y.add_argument(
        "--preview",
        metavar="FIG.png",
        help="draw frames of one recording (the first of the corpus) with their labels",
    )
    add_keyword_options(y, write_corpus, _CORPUS)
    y.add_argument("--threads", type=int, default=None, help="threads (default: all cores)")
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
        raise ValueError("--subjects and --takes must be >= 1, --duration-s > 0 and --benches >= 0")
    if args.output is None and args.preview is None:
        raise ValueError("give a folder to write the corpus to, or --preview FIG.png")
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
    manifest = json.loads((root / "corpus.json").read_text())
    n = sum(r["events"] for r in manifest["recordings"])
    out.write(
        f"wrote {len(manifest['recordings'])} recordings, {n:,} events, to {root} "
        f"in {time.perf_counter() - start:.1f} s\n"
    )
    if args.preview is not None:
        from dmt22 import labels
        from dmt22.view import plots

        first = manifest["recordings"][0]
        origin = np.load(root / first.get("origin", first["path"]))
        origin = origin["origin"] if isinstance(origin, np.lib.npyio.NpzFile) else origin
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
