"""Varied benches for the synthetic corpus: each its own layout, camera, light, sensor and noise.

Design notes: docs/design.md, The synthetic corpus; the ranges and why: docs/corpus.md.

The default corpus is the paper's one bench. ``write_corpus(benches=N)`` draws N benches with
:meth:`Bench.draw`; each moves the object spots and the hand's home, views the scene through a
camera translated, scaled, slightly rotated and perhaps mirrored (:func:`view`), and has its own
bench texture, intensities, contrast thresholds, noise rates, subjects' speed and a detailed
hand (fingers, skin texture, shading) so motion fires across the hand, not only on its outline.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

#: Where a bench's draws come from: the corpus seed with this tag (the default corpus uses 99).
BENCH_TAG = 7
#: The places of the layout (see ``scene._locations``); each bench moves each of them.
PLACES = (
    "home",
    "assembly",
    "screwdriver",
    "battery",
    "battery2",
    "back_cover",
    "top_cover",
    "battery_pack",
    "bit",
)

#: Calibration against EDAT24 (docs/corpus.md, the table of `benches/calibrate_synth.py`): a
#: bench's contrast threshold is set so that the 99th percentile of its per-pixel rates in
#: PickUp/Place segments is drawn in BUSIEST_HZ (Hz; EDAT24's motion samples: 19.5-29.4),
#: through the relation measured on twelve bench recordings (log-linear least squares, rms
#: error 3 %): p99 = exp(c0) * skin_texture**c1 * scale**c2 * speed**c3 / threshold**c4,
#: clipped to THRESHOLD (log intensity). Screwdriver recordings fire about 0.77 x the others.
BUSIEST_HZ = (27.4, 28.0)
FIRING = (1.36, 0.79, 0.84, 0.58, 1.09)
THRESHOLD = (0.06, 0.3)


@dataclass(frozen=True)
class Bench:
    """One bench: layout offsets (px), camera, looks, sensor and noise.

    Lengths are in pixels of the 240 x 180 sensor, angles in radians, intensities linear
    (arbitrary units, as ``_core.synth_render``), rates in Hz.
    """

    index: int
    #: Offset (dx, dy) of each place of the layout, before the camera.
    moves: dict[str, tuple[float, float]]
    #: Camera: translation (px), scale about the sensor's centre, rotation (rad), mirrored.
    shift: tuple[float, float]
    scale: float
    rotation: float
    mirror: bool
    #: Looks: bench intensity and texture amplitude, hand, forearm and object intensities,
    #: texture amplitudes of the hand and forearm, their shading (see ``_core.synth_render``).
    bench: float
    bench_texture: float
    hand: float
    arm: float
    object: float
    skin_texture: float
    arm_texture: float
    shading: float
    #: Sensor: mean contrast threshold (log intensity), its pixel spread, refractory period.
    threshold: float
    threshold_sigma: float
    refractory_us: int
    #: Subjects move this much faster (> 1) or slower than their own speed.
    speed: float
    #: Hands and forearms look this much larger than on the paper's bench (a closer camera
    #: over the hands than over the layout, or larger hands).
    hand_size: float
    #: Noise rates (keywords of ``NoiseRates``).
    noise: dict[str, Any]

    @classmethod
    def draw(cls, index: int, seed: int) -> Bench:
        """Draw bench `index` (1-based) of a corpus seeded `seed`; the same pair, the same bench."""
        rng = np.random.default_rng([seed, BENCH_TAG, index])
        u = rng.uniform
        moves = {k: (float(u(-18, 18)), float(u(-14, 14))) for k in PLACES}
        # the hand rests lower and to the side; keep its home below the work area
        moves["home"] = (float(u(-25, 10)), float(u(-20, 8)))
        noise = {
            # per-pixel leak median 0.02-0.15 Hz: idle rates of 0.4-2x EDAT24's (15.7 k events/s)
            "leak_hz": float(math.exp(u(math.log(0.02), math.log(0.15)))),
            "leak_sigma": float(u(1.3, 1.9)),
            "leak_on_fraction": float(u(0.6, 0.85)),
            "shot_hz": float(math.exp(u(math.log(300.0), math.log(5000.0)))),
            "hot_pixels": int(rng.integers(0, 16)),
            "hot_hz_min": 30.0,
            "hot_hz_max": float(u(120, 300)),
            "burst_events": int(rng.integers(5_000, 40_000)),
            "burst_us": int(rng.integers(80_000, 250_000)),
            "flicker_hz": float(u(50, 300)),
        }
        bench = float(u(45, 110))
        shift = (float(u(-22, 22)), float(u(-16, 16)))
        scale = float(math.exp(u(math.log(0.8), math.log(1.25))))
        rotation = float(u(-0.14, 0.14))
        mirror = bool(rng.integers(0, 2))
        looks = {
            "bench_texture": float(u(0.15, 0.5)),
            "hand": float(u(1.6, 2.8) * bench),
            "arm": float(u(0.6, 2.2) * bench),
            "object": float(u(0.25, 0.6) * bench),
            "skin_texture": float(u(0.45, 0.75)),
            "arm_texture": float(u(0.03, 0.15)),
            "shading": float(u(0.2, 0.5)),
        }
        busiest_hz = float(u(BUSIEST_HZ[0], BUSIEST_HZ[1]))
        threshold_sigma = float(u(0.06, 0.16))
        refractory_us = int(rng.integers(100, 400))
        speed = float(u(0.9, 1.3))
        hand_size = float(u(0.85, 1.15))
        # the threshold that makes the hand's busiest pixels fire at busiest_hz in motion: they
        # fire more with more skin texture, a nearer camera and a faster pace, and less with a
        # higher threshold
        c0, c1, c2, c3, c4 = FIRING
        firing = c0 + c1 * math.log(looks["skin_texture"]) + c2 * math.log(scale)
        threshold = math.exp((firing + c3 * math.log(speed) - math.log(busiest_hz)) / c4)
        return cls(
            index=index,
            moves=moves,
            shift=shift,
            scale=scale,
            rotation=rotation,
            mirror=mirror,
            bench=bench,
            **looks,
            threshold=float(np.clip(threshold, *THRESHOLD)),
            threshold_sigma=threshold_sigma,
            refractory_us=refractory_us,
            speed=speed,
            hand_size=hand_size,
            noise=noise,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (the manifest's ``benches`` entry)."""
        d = asdict(self)
        d["moves"] = {k: list(v) for k, v in self.moves.items()}
        d["shift"] = list(self.shift)
        return d

    def render_options(self) -> dict[str, Any]:
        """Keywords of ``_core.synth_render`` for this bench (all but the shapes and seed)."""
        return {
            "threshold": self.threshold,
            "threshold_sigma": self.threshold_sigma,
            "refractory_us": self.refractory_us,
            "bench": self.bench,
            "hand": self.hand,
            "object": self.object,
            "bench_texture": self.bench_texture,
            "fingers": True,
            "skin_texture": self.skin_texture,
            "arm_texture": self.arm_texture,
            "shading": self.shading,
            "arm": self.arm,
        }


#: Columns of the shape parameters (see ``_core.synth_render``) that are positions (x, y pairs),
#: lengths and angles.
_POINTS = ((0, 1), (5, 6), (7, 8), (10, 11))
_LENGTHS = (2, 3, 9, 12, 13)
_ANGLES = (4, 14)


def view(shapes: npt.NDArray[np.float32], bench: Bench, width: int, height: int) -> None:
    """Look at `shapes` (steps x 16) through the bench's camera, in place.

    Mirrored first (x -> width - 1 - x), then scaled by ``bench.scale`` and rotated by
    ``bench.rotation`` about the sensor's centre, then translated by ``bench.shift``.
    """
    cx, cy = (width - 1) / 2, (height - 1) / 2
    c, s = math.cos(bench.rotation), math.sin(bench.rotation)
    for ix, iy in _POINTS:
        x = shapes[:, ix].astype(np.float64)
        y = shapes[:, iy].astype(np.float64)
        if bench.mirror:
            x = width - 1 - x
        dx, dy = (x - cx) * bench.scale, (y - cy) * bench.scale
        shapes[:, ix] = cx + c * dx - s * dy + bench.shift[0]
        shapes[:, iy] = cy + s * dx + c * dy + bench.shift[1]
    for i in _LENGTHS:
        shapes[:, i] *= bench.scale
    for i in _ANGLES:
        a = shapes[:, i].astype(np.float64)
        shapes[:, i] = (math.pi - a if bench.mirror else a) + bench.rotation
