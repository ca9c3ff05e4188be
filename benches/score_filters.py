"""Score the filters on a synthetic corpus (the README's table): signal kept, noise removed.

    dmt22 synth /tmp/corpus && python benches/score_filters.py /tmp/corpus

For each configuration, the events of every recording are pooled: TPR = signal events kept,
TNR = noise events removed, and the removed share of each noise kind.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import dmt22
import numpy as np
from dmt22.denoise.scoring import ORIGINS, score_mask

ALONE = {
    f: {g: g == f for g in ("first_event", "background_activity", "hot_pixel", "refractory")}
    for f in ("first_event", "background_activity", "hot_pixel", "refractory")
}


def configs() -> list[tuple[str, dict[str, object]]]:
    out: list[tuple[str, dict[str, object]]] = []
    for s in (2, 4):
        for rule in ("same-pixel", "paper-literal"):
            out.append((f"chain, s = {s}, {rule}", {"subsample": s, "hot_pixel_rule": rule}))
        for f, switches in ALONE.items():
            if f == "hot_pixel":
                for rule in ("same-pixel", "paper-literal"):
                    out.append(
                        (
                            f"{f} alone, s = {s}, {rule}",
                            {"subsample": s, "hot_pixel_rule": rule, **switches},
                        )
                    )
            else:
                out.append((f"{f} alone, s = {s}", {"subsample": s, **switches}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("corpus", help="a folder written by dmt22 synth")
    args = ap.parse_args()
    root = Path(args.corpus)
    manifest = json.loads((root / "corpus.json").read_text())
    recordings = []
    for r in manifest["recordings"]:
        with np.load(root / r["path"]) as data:
            recordings.append((dmt22.io.read(root / r["path"]), data["origin"]))
    n = sum(len(e) for e, _ in recordings)
    print(f"{len(recordings)} recordings, {n:,} events")
    print(
        "| configuration | signal kept (TPR) % | noise removed (TNR) % | "
        + " | ".join(f"{k} removed %" for k in ORIGINS[1:])
        + " |"
    )
    print("|---|---|---|" + "---|" * (len(ORIGINS) - 1))
    for name, cfg in configs():
        masks = [dmt22.filters.keep_mask(e, **cfg) for e, _ in recordings]
        s = score_mask(np.concatenate(masks), np.concatenate([o for _, o in recordings]), cfg)
        kinds = " | ".join(f"{100 * s.per_origin[k]:.1f}" for k in ORIGINS[1:])
        print(f"| {name} | {100 * s.tpr:.1f} | {100 * s.tnr:.1f} | {kinds} |")


if __name__ == "__main__":
    main()
