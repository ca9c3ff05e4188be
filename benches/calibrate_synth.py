"""Compare the synthetic corpus with the real EDAT24 samples (the table in docs/corpus.md).

    python benches/calibrate_synth.py [--edat24 data/edat24] [--seed 0] [--benches N]

Idle = EDAT24's idle sample / the synthetic Idle segments (the first 200 ms skipped, which hold
the start burst); motion = EDAT24's pick, place and screw samples / synthetic PickUp and Place,
pooled over a recording and, as EDAT24's samples are one primitive each, one segment at a time
(the median over the recording's PickUp and Place segments). With ``--benches N``, also one
recording of each of N varied benches (``dmt22 synth --benches``), its object in turn.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import dmt22
import numpy as np
from dmt22 import synth

Row = tuple[str, dict[str, float], float, float]
NAN = float("nan")


def stats(events: dmt22.Events, windows: list[tuple[int, int]]) -> dict[str, float]:
    """Events/s, ON share, per-pixel rate median and 99th percentile, hottest pixels (Hz)."""
    sel = np.zeros(len(events), bool)
    span = 0
    for a, b in windows:
        lo, hi = np.searchsorted(events.t, [a, b])
        sel[lo:hi] = True
        span += b - a
    t = span / 1e6
    x, y, p = events.x[sel], events.y[sel], events.p[sel]
    per_pixel = (
        np.bincount(y.astype(np.int64) * events.width + x, minlength=events.width * events.height)
        / t
    )
    top = np.sort(per_pixel)[::-1]
    return {
        "rate": len(x) / t,
        "on": float(p.mean()) if len(p) else NAN,
        "pix_median": float(np.median(per_pixel)),
        "pix_p99": float(np.percentile(per_pixel, 99)),
        "hot1": float(top[0]),
        "hot3": float(top[2]),
    }


def per_segment(events: dmt22.Events, windows: list[tuple[int, int]]) -> dict[str, float]:
    """The median over `windows` of each one's :func:`stats`."""
    each = [stats(events, [w]) for w in windows]
    return {k: float(np.median([s[k] for s in each])) for k in each[0]}


def removed(events: dmt22.Events, s: int) -> float:
    return 100 * (1 - dmt22.filters.keep_mask(events, subsample=s).mean())


def synthetic_rows(name: str, rec: synth.Recording) -> list[Row]:
    idle_w = [
        (s.start_us + (200_000 if s.start_us == 0 else 0), s.end_us)
        for s in rec.labels
        if s.label == "Idle"
    ]
    motion_w = [(s.start_us, s.end_us) for s in rec.labels if s.label in ("PickUp", "Place")]
    return [
        (f"{name} idle", stats(rec.events, idle_w), NAN, NAN),
        (
            f"{name} motion",
            stats(rec.events, motion_w),
            removed(rec.events, 2),
            removed(rec.events, 4),
        ),
        (f"{name} motion, per segment", per_segment(rec.events, motion_w), NAN, NAN),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--edat24", default=str(Path(__file__).resolve().parents[1] / "data" / "edat24")
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--benches", type=int, default=0, help="varied benches to measure too")
    args = ap.parse_args()
    root = Path(args.edat24)
    real = {
        k: dmt22.io.read(root / f"{k}_example_events.npy")
        for k in ("idle", "pick", "place", "screw")
    }
    rows: list[Row] = []
    for k, e in real.items():
        rows.append(
            (f"EDAT24 {k}", stats(e, [(0, int(e.t[-1]) + 1)]), removed(e, 2), removed(e, 4))
        )
    subject = synth.Subject.make(1, np.random.default_rng([args.seed, 99]))
    for obj in synth.OBJECTS:
        rec = synth.make_recording(subject, "right", obj, 1, seed=args.seed)
        rows += synthetic_rows(f"synthetic {obj}", rec)
    for b in range(1, args.benches + 1):
        # bench b's first subject, drawn as write_corpus(benches=...) draws it
        bench = synth.Bench.draw(b, args.seed)
        person = synth.Subject.make(1, np.random.default_rng([args.seed, 99, b]))
        obj = synth.OBJECTS[(b - 1) % len(synth.OBJECTS)]
        rec = synth.make_recording(person, "right", obj, 1, seed=args.seed, bench=bench)
        rows += synthetic_rows(f"bench {b} {obj}", rec)
    print(
        "| stream | events/s | ON fraction | per-pixel rate median / 99th pct (Hz) | "
        "hottest, 3rd hottest pixel (Hz) | % removed s = 2 | % removed s = 4 |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, st, r2, r4 in rows:
        rem = "-" if np.isnan(r2) else f"{r2:.1f}"
        rem4 = "-" if np.isnan(r4) else f"{r4:.1f}"
        print(
            f"| {name} | {st['rate']:,.0f} | {st['on']:.2f} | {st['pix_median']:.2f} / "
            f"{st['pix_p99']:.1f} | {st['hot1']:.0f}, {st['hot3']:.0f} | {rem} | {rem4} |"
        )
    print("\n(% removed for synthetic rows: the whole 25 s recording, idle included)")


if __name__ == "__main__":
    main()
