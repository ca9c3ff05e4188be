"""A seeded 25 s DAVIS-like benchmark stream: Poisson background, hot pixels, a moving hand disc.

Used by the Python benchmark harness; numpy only. ``make_stream(width, height, ...)`` returns
columns (x, y uint16, t int64 us sorted, p bool). About 20 M events at the defaults for 240 x 180.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Columns = tuple[
    npt.NDArray[np.uint16], npt.NDArray[np.uint16], npt.NDArray[np.int64], npt.NDArray[np.bool_]
]


def make_stream(
    width: int = 240,
    height: int = 180,
    *,
    duration_s: float = 25.0,
    noise_hz: float = 3.0,
    hot_pixels: int = 8,
    hot_hz: float = 1000.0,
    rim_rate: float = 1.2,
    seed: int = 1,
) -> Columns:
    """Make the stream; `rim_rate` scales the hand's event rate (1.2 gives ~20 M at 240 x 180)."""
    rng = np.random.default_rng(seed)
    dur_us = int(duration_s * 1e6)
    parts: list[tuple[np.ndarray, ...]] = []

    # (a) background: every pixel Poisson at noise_hz, random polarity
    n_bg = rng.poisson(noise_hz * duration_s * width * height)
    parts.append(
        (
            rng.integers(0, width, n_bg),
            rng.integers(0, height, n_bg),
            rng.integers(0, dur_us, n_bg),
            rng.random(n_bg) < 0.5,
        )
    )

    # (b) hot pixels: periodic with 5 % jitter, fixed polarity each
    for _ in range(hot_pixels):
        period = 1e6 / hot_hz
        k = int(duration_s * hot_hz)
        t = np.clip(np.arange(k) * period + rng.normal(0, 0.05 * period, k), 0, dur_us - 1)
        parts.append(
            (
                np.full(k, rng.integers(0, width)),
                np.full(k, rng.integers(0, height)),
                t.astype(np.int64),
                np.full(k, rng.random() < 0.5),
            )
        )

    # (c) a disc of radius ~25 px on a Lissajous path; every 1 ms its rim fires bursts in
    # proportion to the normal speed, ON on the leading edge and OFF on the trailing one
    steps = int(duration_s * 1000)
    tt = np.arange(steps) / 1000.0
    cx = width * (0.5 + 0.3 * np.sin(2 * np.pi * 0.13 * tt))
    cy = height * (0.5 + 0.3 * np.sin(2 * np.pi * 0.21 * tt + 0.7))
    vx, vy = np.gradient(cx, tt), np.gradient(cy, tt)
    angles = np.linspace(0, 2 * np.pi, 480, endpoint=False)
    nx, ny = np.cos(angles), np.sin(angles)
    radius = 25 + 3 * np.sin(2 * np.pi * 0.05 * tt)
    speed_n = vx[:, None] * nx[None, :] + vy[:, None] * ny[None, :]  # (steps, angles)
    fire = rng.random(speed_n.shape) < np.clip(np.abs(speed_n) * rim_rate / 100.0, 0, 1)
    si, ai = np.nonzero(fire)
    bursts = 1 + rng.poisson(2.0, len(si))
    si, ai = np.repeat(si, bursts), np.repeat(ai, bursts)
    jitter = rng.uniform(-1.5, 1.5, len(si))
    x = np.round(cx[si] + (radius[si] + jitter) * nx[ai])
    y = np.round(cy[si] + (radius[si] + jitter) * ny[ai])
    t = si * 1000 + np.minimum(rng.exponential(20.0, len(si)).cumsum() % 1000, 999)
    p = speed_n[si, ai] > 0
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    parts.append((x[inside], y[inside], t[inside].astype(np.int64), p[inside]))

    xs = np.concatenate([q[0] for q in parts]).astype(np.uint16)
    ys = np.concatenate([q[1] for q in parts]).astype(np.uint16)
    ts = np.concatenate([q[2] for q in parts]).astype(np.int64)
    ps = np.concatenate([q[3] for q in parts]).astype(bool)
    order = np.argsort(ts, kind="stable")
    return xs[order], ys[order], ts[order], ps[order]
