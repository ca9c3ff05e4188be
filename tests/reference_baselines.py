"""Slow, obvious references of the baseline denoisers and of ESR, written from their
definitions (docs/design.md, Denoising benchmark; jAER's DoubleWindowFilter), for hypothesis."""

from __future__ import annotations

import math

import numpy as np


def stcf(x, y, t, width, height, *, k, dt_us):
    """Keep when >= k of the 8 neighbours fired at or after t - dt_us; every event updates."""
    last = {}
    keep = []
    for xi, yi, ti in zip(x.tolist(), y.tolist(), t.tolist(), strict=True):
        support = 0
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if (dx, dy) == (0, 0):
                    continue
                nx, ny = xi + dx, yi + dy
                if 0 <= nx < width and 0 <= ny < height and (nx, ny) in last:
                    support += last[(nx, ny)] >= ti - dt_us
        keep.append(support >= k)
        last[(xi, yi)] = ti
    return np.array(keep, dtype=bool)


def dwf(x, y, *, window_len, dis_thr_px, k, double_window):
    """jAER's DoubleWindowFilter, shift-register windows; empty slots give no support."""
    half = max(window_len // 2, 1) if double_window else window_len
    signal, noise = [], []  # oldest first, at most `half` addresses each
    keep = []
    for i, (xi, yi) in enumerate(zip(x.tolist(), y.tolist(), strict=True)):
        if i < window_len:  # fill phase: removed, the first `half` seed the signal window
            if len(signal) < half:
                signal.append((xi, yi))
            keep.append(False)
            continue
        near = [abs(xi - a) + abs(yi - b) < dis_thr_px for a, b in signal]
        if double_window:
            near += [abs(xi - a) + abs(yi - b) < dis_thr_px for a, b in noise]
        kept = sum(near) >= k
        keep.append(kept)
        window = signal if kept or not double_window else noise
        window.append((xi, yi))
        if len(window) > half:
            window.pop(0)
    return np.array(keep, dtype=bool)


def esr(x, y, width, height):
    """E-MLB's ESR by the formula, over every pixel (numpy)."""
    n_events = len(x)
    if n_events < 2:
        return math.nan
    counts = np.bincount(
        np.asarray(y, np.int64) * width + np.asarray(x, np.int64), minlength=width * height
    ).astype(np.float64)
    m = (2 * n_events) // 3
    ntss = np.sum(counts * (counts - 1)) / (n_events * (n_events - 1))
    l_n = width * height - np.sum((1 - m / n_events) ** counts)
    return math.sqrt(ntss * l_n)


def mesr(x, y, width, height, packet_events=30_000):
    """Mean ESR over complete packets of `packet_events` events (NaN when there are none)."""
    n = len(x) // packet_events
    if n == 0:
        return math.nan
    return float(
        np.mean(
            [
                esr(
                    x[i * packet_events : (i + 1) * packet_events],
                    y[i * packet_events : (i + 1) * packet_events],
                    width,
                    height,
                )
                for i in range(n)
            ]
        )
    )
