"""A second, independent DMT22-like generator, for measuring how well a model transfers.

    python benches/othergen/othergen.py OUT [--benches 4] [--takes 3] [--seed 0]
        [--duration-s 25] [--jobs N]

Not part of the package and sharing no code with ``dmt22.synth``: its own benches (objects in a
row along the far edge or in a ring, the hand entering from the near edge or a side), its own
hand (a palm of soft discs, fingers as chains of discs that curl when gripping, freckled skin,
a sleeve), its own motion (Hann velocity profiles with overshoot, idle drift) and its own event
model (frames at 250 Hz, log intensity interpolated between frames as v2e does, per-pixel
thresholds, a leak that drifts each pixel's reference, Poisson shot noise, hot pixels), in
numpy only. Its five primitives are the paper's, so a model trained on ``dmt22 synth`` output
can be scored on it; a model should never be tuned on it.

Writes the DMT22 layout that ``dmt22`` reads: ``subject<k>/<setup>/<object>_<take>.npz``
(x, y, t, p), ``..._labels.csv`` and ``corpus.json`` (each recording with its ``bench``).
Bench b has one subject, numbered b; three objects with scripts of their own.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import sys
import time
from pathlib import Path

import dmt22
import numpy as np
from dmt22.labels import Segment, write_labels

W, H = 240, 180
FRAME_US = 4000
CLASSES = ("PickUp", "Place", "Screw", "Hold", "Idle")

# Scripts of this generator's own objects: (primitive, spot), spot an index into the bench's
# parts (-1: the assembly spot).
SCRIPTS: dict[str, list[tuple[str, int]]] = {
    "gearbox": [
        ("Idle", -1),
        ("PickUp", 0),
        ("Place", -1),
        ("PickUp", 1),
        ("Place", -1),
        ("Hold", -1),
        ("Screw", -1),
        ("Screw", -1),
        ("PickUp", -1),
        ("Place", 2),
        ("Idle", -1),
    ],
    "lamp": [
        ("Idle", -1),
        ("Hold", -1),
        ("PickUp", 3),
        ("Place", -1),
        ("Screw", -1),
        ("PickUp", 1),
        ("Place", -1),
        ("Hold", -1),
        ("Idle", -1),
    ],
    "circuit_board": [
        ("Idle", -1),
        ("PickUp", 2),
        ("Place", -1),
        ("Screw", -1),
        ("Hold", -1),
        ("PickUp", 0),
        ("Place", -1),
        ("PickUp", 3),
        ("Place", -1),
        ("Screw", -1),
        ("Idle", -1),
    ],
}
NOMINAL_S = {"Idle": 1.8, "PickUp": 1.5, "Place": 1.6, "Screw": 2.6, "Hold": 1.9}


class Bench:
    """Layout, looks and sensor of one bench, drawn from (seed, index)."""

    def __init__(self, index: int, seed: int) -> None:
        rng = np.random.default_rng([seed, 2024, index])
        self.index = index
        self.side = ("near", "left", "right")[index % 3]
        ring = index % 2 == 0
        cx, cy = rng.uniform(95, 145), rng.uniform(70, 100)
        if ring:
            angles = rng.uniform(0, 2 * math.pi) + np.arange(4) * math.pi / 2.2
            r = rng.uniform(48, 62)
            self.parts = np.stack([cx + r * np.cos(angles), cy + 0.7 * r * np.sin(angles)], 1)
        else:
            xs = np.linspace(40, 200, 4) + rng.uniform(-10, 10, 4)
            self.parts = np.stack([xs, rng.uniform(22, 40, 4)], 1)
        self.assembly = np.array([cx, cy])
        # where the arm comes from and where the hand rests
        entry = {"near": (cx, H + 60), "left": (-60, cy + 40), "right": (W + 60, cy + 40)}
        self.shoulder = np.array(entry[self.side], float)
        self.rest = self.assembly + 0.55 * (self.shoulder - self.assembly)
        self.rest = np.clip(self.rest, [15, 15], [W - 15, H - 15])
        self.palm_r = rng.uniform(9, 14)
        self.skin = rng.uniform(150, 230)
        self.sleeve = rng.uniform(30, 200)
        self.table = rng.uniform(40, 120)
        self.part_level = rng.uniform(0.3, 2.2) * self.table
        self.threshold = rng.uniform(0.13, 0.25)
        self.leak_hz = math.exp(rng.uniform(math.log(0.03), math.log(0.3)))
        self.shot_hz = rng.uniform(500, 4000)
        self.pace = rng.uniform(0.8, 1.25)
        # the bench top: a wood-like grain (stretched noise) and a few taped marks
        grain = rng.normal(0, 1, (H // 6 + 2, W // 2 + 2))
        grain = np.kron(grain, np.ones((6, 2)))[:H, :W]
        k = np.ones(5) / 5
        grain = np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 1, grain)
        top = self.table * (1 + 0.12 * grain)
        yy, xx = np.mgrid[0:H, 0:W]
        for _ in range(int(rng.integers(2, 6))):
            x0, y0 = rng.uniform(0, W), rng.uniform(0, H)
            mark = (np.abs(xx - x0) < rng.uniform(3, 20)) & (np.abs(yy - y0) < rng.uniform(1, 3))
            top[mark] *= rng.uniform(1.3, 1.8)
        self.background = np.maximum(top, 1.0)
        self.freckles = rng.uniform(-1, 1, (64, 64))
        self.thresholds = self.threshold * np.clip(1 + 0.1 * rng.normal(size=(H, W)), 0.5, 1.5)

    def describe(self) -> dict[str, object]:
        return {
            "side": self.side,
            "parts": self.parts.round(1).tolist(),
            "assembly": self.assembly.round(1).tolist(),
            "palm_radius_px": round(self.palm_r, 2),
            "skin": round(self.skin, 1),
            "sleeve": round(self.sleeve, 1),
            "table": round(self.table, 1),
            "threshold": round(self.threshold, 4),
            "leak_hz": round(self.leak_hz, 4),
            "shot_hz": round(self.shot_hz, 1),
            "pace": round(self.pace, 3),
        }


def plan_motion(
    bench: Bench, obj: str, duration_s: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Segment]]:
    """Per frame: hand centre (x, y), wrist angle (rad), grip 0..1; and the labels."""
    script = SCRIPTS[obj]
    raw = np.array([NOMINAL_S[p] * rng.uniform(0.8, 1.2) / bench.pace for p, _ in script])
    bounds = np.round(np.cumsum(raw) / raw.sum() * duration_s * 1e6 / FRAME_US).astype(int)
    frames = int(bounds[-1])
    pos = np.zeros((frames, 2))
    angle = np.zeros(frames)
    grip = np.zeros(frames)
    here = bench.rest.copy()
    held = 0.0
    labels = []
    start = 0
    for (prim, spot), end in zip(script, bounds, strict=True):
        n = end - start
        s = np.linspace(0, 1, n, endpoint=False)
        spot_xy = bench.assembly if spot < 0 else bench.parts[spot]
        base = math.atan2(here[1] - bench.shoulder[1], here[0] - bench.shoulder[0])
        if prim in ("PickUp", "Place"):
            goal = spot_xy + rng.normal(0, 2.5, 2)
            if prim == "Place" and spot < 0:
                goal = bench.assembly + rng.normal(0, 2.5, 2)
            # Hann velocity profile over the first 70 %, with a small overshoot that settles
            u = np.clip(s / 0.7, 0, 1)
            travel = u - np.sin(2 * math.pi * u) / (2 * math.pi)
            over = 0.06 * np.sin(math.pi * np.clip((s - 0.55) / 0.35, 0, 1))
            pos[start:end] = here + (goal - here) * (travel + over)[:, None]
            closing = np.clip((s - 0.7) / 0.2, 0, 1)
            grip[start:end] = closing if prim == "PickUp" else held * (1 - closing)
            held = 1.0 if prim == "PickUp" else 0.0
            here = goal
        else:
            wobble = {"Idle": 0.15, "Hold": 0.5, "Screw": 0.3}[prim]
            drift = rng.normal(0, wobble, (n, 2)).cumsum(0) * 0.05
            pos[start:end] = here + drift
            grip[start:end] = 1.0 if prim in ("Hold", "Screw") else held
        ang = np.full(n, base)
        if prim == "Screw":
            f = rng.uniform(1.3, 2.2) * bench.pace
            ang += 0.7 * np.sin(2 * math.pi * f * s * n * FRAME_US / 1e6)
        angle[start:end] = ang
        labels.append(Segment(prim, start * FRAME_US, end * FRAME_US))
        start = end
    return pos, angle, grip, labels


def draw_hand(
    bench: Bench, frame: np.ndarray, xy: np.ndarray, angle: float, grip: float
) -> tuple[slice, slice]:
    """Paint the sleeve, palm and fingers onto `frame`; return the box painted (rows, cols)."""
    r = bench.palm_r
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    # discs: (centre, radius, is_skin)
    discs = [(xy, r, True)]
    for k in range(4):
        across = (k - 1.5) * 0.5 * r
        length = r * (1.5 - 0.2 * abs(k - 1.4)) * (1 - 0.55 * grip)
        for j in range(1, 4):
            c = xy + d * (0.7 * r + j / 3 * length) + n * across * (1 + 0.1 * j)
            discs.append((c, 0.28 * r, True))
    for j in range(1, 3):
        c = xy + d * (0.2 * r + 0.3 * j * r * (1 - 0.4 * grip)) + n * (0.9 + 0.35 * j) * r
        discs.append((c, 0.32 * r, True))
    lo = np.floor(xy - 2.9 * r).astype(int)
    hi = np.ceil(xy + 2.9 * r).astype(int)
    # the sleeve: from the wrist back to the shoulder, drawn first (the hand covers it)
    wrist = xy - d * 0.8 * r
    seg = bench.shoulder - wrist
    box_lo = np.clip(np.minimum(lo, np.floor(np.minimum(wrist, bench.shoulder) - r)), 0, [W, H])
    box_hi = np.clip(np.maximum(hi, np.ceil(np.maximum(wrist, bench.shoulder) + r)), 0, [W, H])
    (x0, y0), (x1, y1) = box_lo.astype(int), box_hi.astype(int)
    if x1 <= x0 or y1 <= y0:
        return slice(0, 0), slice(0, 0)
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(float)
    px, py = xx + 0.5, yy + 0.5
    h = np.clip(((px - wrist[0]) * seg[0] + (py - wrist[1]) * seg[1]) / (seg @ seg), 0, 1)
    dist = np.hypot(px - wrist[0] - h * seg[0], py - wrist[1] - h * seg[1])
    sleeve_cov = np.clip(0.9 * r - dist + 0.5, 0, 1)
    region = frame[y0:y1, x0:x1]
    region += (bench.sleeve * (0.8 + 0.2 * np.cos(dist / r * 2.0)) - region) * sleeve_cov
    # the skin only where the hand can be
    (hx0, hy0), (hx1, hy1) = np.clip(lo, 0, [W, H]), np.clip(hi, 0, [W, H])
    if hx1 <= hx0 or hy1 <= hy0:
        return slice(y0, y1), slice(x0, x1)
    yy, xx = np.mgrid[hy0:hy1, hx0:hx1].astype(float)
    px, py = xx + 0.5, yy + 0.5
    region = frame[hy0:hy1, hx0:hx1]
    skin_cov = np.zeros_like(px)
    for c, rad, _ in discs:
        skin_cov = np.maximum(skin_cov, np.clip(rad - np.hypot(px - c[0], py - c[1]) + 0.5, 0, 1))
    # freckles in the hand's own frame, and a darker rim (the palm is rounder at its edge)
    u = ((px - xy[0]) * d[0] + (py - xy[1]) * d[1]).astype(int) % 64
    v = ((px - xy[0]) * n[0] + (py - xy[1]) * n[1]).astype(int) % 64
    rim = np.clip(np.hypot(px - xy[0], py - xy[1]) / (2.5 * r), 0, 1)
    skin = bench.skin * (1 + 0.3 * bench.freckles[v, u]) * (1 - 0.35 * rim)
    region += (skin - region) * skin_cov
    return slice(y0, y1), slice(x0, x1)


def events_between(
    bench: Bench,
    ref: np.ndarray,
    prev: np.ndarray,
    cur: np.ndarray,
    box: tuple[slice, slice],
    t0: int,
    out: list[tuple[np.ndarray, ...]],
) -> None:
    """Threshold crossings of log intensity from `prev` to `cur` inside `box`, linearly timed."""
    ys, xs = box
    lp, lc, rf = prev[ys, xs], cur[ys, xs], ref[ys, xs]
    c = bench.thresholds[ys, xs]
    diff = lc - rf
    n = np.minimum(np.floor(np.abs(diff) / c), 10).astype(int)
    if not n.any():
        return
    sign = np.sign(diff)
    step = lc - lp
    yy, xx = np.mgrid[ys, xs]
    for k in range(1, int(n.max()) + 1):
        m = n >= k
        level = rf[m] + sign[m] * k * c[m]
        frac = np.where(
            np.abs(step[m]) > 1e-9, (level - lp[m]) / np.where(step[m] == 0, 1, step[m]), 1.0
        )
        t = t0 + (np.clip(frac, 0, 1) * (FRAME_US - 1)).astype(np.int64) + 1
        out.append((xx[m].astype(np.uint16), yy[m].astype(np.uint16), t, sign[m] > 0))
    ref[ys, xs] = rf + sign * n * c


def recording(bench: Bench, obj: str, take: int, seed: int, duration_s: float):
    rng = np.random.default_rng([seed, 77, bench.index, sorted(SCRIPTS).index(obj), take])
    pos, angle, grip, labels = plan_motion(bench, obj, duration_s, rng)
    log_bg = np.log(bench.background)
    ref = log_bg.copy()
    prev = log_bg.copy()
    chunks: list[tuple[np.ndarray, ...]] = []
    last_box = (slice(0, 0), slice(0, 0))
    for f in range(len(pos)):
        frame = bench.background.copy()
        box = draw_hand(bench, frame, pos[f], angle[f], grip[f])
        cur = log_bg.copy()
        both = _union(box, last_box)
        cur[both] = np.log(np.maximum(frame[both], 1e-3))
        if f > 0:
            events_between(bench, ref, prev, cur, both, (f - 1) * FRAME_US, chunks)
        prev[both] = cur[both]
        last_box = box
    dur = len(pos) * FRAME_US
    # leak: each pixel's reference drifts down, firing ON events at its own rate; shot noise
    rates = bench.leak_hz * np.exp(rng.normal(0, 1.2, (H, W)))
    counts = rng.poisson(rates * dur / 1e6)
    ly, lx = np.nonzero(counts)
    reps = counts[ly, lx]
    lx, ly = np.repeat(lx, reps), np.repeat(ly, reps)
    chunks.append(
        (
            lx.astype(np.uint16),
            ly.astype(np.uint16),
            rng.integers(0, dur, len(lx)),
            rng.random(len(lx)) < 0.8,
        )
    )
    ns = rng.poisson(bench.shot_hz * dur / 1e6)
    chunks.append(
        (
            rng.integers(0, W, ns).astype(np.uint16),
            rng.integers(0, H, ns).astype(np.uint16),
            rng.integers(0, dur, ns),
            rng.random(ns) < 0.5,
        )
    )
    for _ in range(int(rng.integers(1, 8))):
        hz = rng.uniform(30, 250)
        k = int(hz * dur / 1e6)
        chunks.append(
            (
                np.full(k, rng.integers(0, W), np.uint16),
                np.full(k, rng.integers(0, H), np.uint16),
                np.sort(rng.integers(0, dur, k)),
                np.full(k, True),
            )
        )
    x, y, t, p = (np.concatenate([c[i] for c in chunks]) for i in range(4))
    order = np.argsort(t, kind="stable")
    return dmt22.Events(x[order], y[order], t[order], p[order], W, H), labels


def _union(a: tuple[slice, slice], b: tuple[slice, slice]) -> tuple[slice, slice]:
    def join(s: slice, r: slice) -> slice:
        if s.stop <= s.start:
            return r
        if r.stop <= r.start:
            return s
        return slice(min(s.start, r.start), max(s.stop, r.stop))

    return join(a[0], b[0]), join(a[1], b[1])


def write_one(item: tuple[int, str, int, int, float, str]) -> dict[str, object]:
    """Make and write one recording; return its manifest entry."""
    b, obj, take, seed, duration_s, out = item
    bench = Bench(b, seed)
    setup = "left" if bench.side == "left" else "right"
    events, labels = recording(bench, obj, take, seed, duration_s)
    base = f"subject{b}/{setup}/{obj}_{take}"
    root = Path(out)
    (root / base).parent.mkdir(parents=True, exist_ok=True)
    dmt22.io.write(root / f"{base}.npz", events)
    write_labels(root / f"{base}_labels.csv", labels)
    return {
        "subject": b,
        "setup": setup,
        "object": obj,
        "take": take,
        "bench": b,
        "path": f"{base}.npz",
        "labels": f"{base}_labels.csv",
        "events": len(events),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("out", help="folder to write (created)")
    ap.add_argument("--benches", type=int, default=4, help="benches, one subject each")
    ap.add_argument("--takes", type=int, default=3, help="takes per object")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration-s", type=float, default=25.0, help="recording length in s")
    ap.add_argument("--jobs", type=int, default=None, help="processes (default: all cores)")
    args = ap.parse_args()
    if args.benches < 1 or args.takes < 1 or args.duration_s <= 0:
        ap.error("--benches and --takes must be >= 1, --duration-s > 0")
    root = Path(args.out)
    root.mkdir(parents=True, exist_ok=True)
    todo = [
        (b, o, k, args.seed, args.duration_s, str(root))
        for b in range(1, args.benches + 1)
        for o in SCRIPTS
        for k in range(1, args.takes + 1)
    ]
    benches = {str(b): Bench(b, args.seed).describe() for b in range(1, args.benches + 1)}
    entries = []
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.jobs) as pool:
        for i, entry in enumerate(pool.map(write_one, todo)):
            entries.append(entry)
            left = (time.perf_counter() - start) / (i + 1) * (len(todo) - i - 1)
            sys.stderr.write(f"\r{i + 1}/{len(todo)} {entry['path']:<40} ETA {left:5.0f} s")
            sys.stderr.flush()
    sys.stderr.write("\n")
    manifest = {
        "generator": "benches/othergen",
        "seed": args.seed,
        "sensor": [W, H],
        "classes": list(CLASSES),
        "benches": benches,
        "recordings": entries,
    }
    (root / "corpus.json").write_text(json.dumps(manifest, indent=1))
    print(f"wrote {len(entries)} recordings to {root} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
