"""Slow, obvious Python versions of the TBR frames and ROI features, for tests."""

from __future__ import annotations

import numpy as np


def reference_tbr(x, y, t, width, height, dt_bin_us=3750, bits=8, t0_us=None):
    if len(t) == 0:
        return [], np.zeros((0, height, width), np.uint8)
    t0 = int(t[0]) if t0_us is None else t0_us
    span = dt_bin_us * bits
    n = (int(t[-1]) - t0) // span + 1
    frames = np.zeros((n, height, width), np.uint8)
    for xi, yi, ti in zip(x, y, t, strict=True):
        f, rest = divmod(int(ti) - t0, span)
        frames[f, yi, xi] |= 1 << (rest // dt_bin_us)
    return [t0 + k * span for k in range(n)], frames


def _edges(counts, edge):
    mean = sum(counts) / len(counts)
    above = [c > mean for c in counts]
    starts = [i for i in range(len(counts) - edge + 1) if all(above[i : i + edge])]
    if not starts:
        return None
    return starts[0], starts[-1] + edge - 1


def _densest(counts, lo, hi, length):
    best, at = -1, lo
    for s in range(lo, hi - length + 2):
        total = sum(counts[s : s + length])
        if total > best:
            best, at = total, s
    return at


def reference_roi(x, y, t, width, height, dt_us=30000, t0_us=None, edge=2, min_events=50):
    if len(t) == 0:
        return [], np.zeros((0, 4), np.float32)
    t0 = int(t[0]) if t0_us is None else t0_us
    n = (int(t[-1]) - t0) // dt_us + 1
    centre = ((width - 1) / 2, (height - 1) / 2)
    out = []
    windows: dict[int, list[tuple[int, int]]] = {}
    for a, b, c in zip(x, y, t, strict=True):
        windows.setdefault((int(c) - t0) // dt_us, []).append((int(a), int(b)))
    for k in range(n):
        sel = windows.get(k, [])
        cols = [0] * width
        rows = [0] * height
        for a, b in sel:
            cols[a] += 1
            rows[b] += 1
        ex = _edges(cols, edge) if len(sel) >= max(min_events, 1) else None
        ey = _edges(rows, edge) if len(sel) >= max(min_events, 1) else None
        if ex is None or ey is None:
            out.append([centre[0], centre[1], 0.0, 0.0])
            continue
        (x0, x1), (y0, y1) = ex, ey
        wx, wy = x1 - x0 + 1, y1 - y0 + 1
        if wx > wy:
            x0 = _densest(cols, x0, x1, wy)
            x1 = x0 + wy - 1
        elif wy > wx:
            y0 = _densest(rows, y0, y1, wx)
            y1 = y0 + wx - 1
        side = x1 - x0 + 1
        active = {(a, b) for a, b in sel if x0 <= a <= x1 and y0 <= b <= y1}
        centre = ((x0 + x1) / 2, (y0 + y1) / 2)
        out.append([centre[0], centre[1], float(side), 100 * len(active) / side**2])
    return [t0 + k * dt_us for k in range(n)], np.array(out, np.float32)
