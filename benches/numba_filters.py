"""A numba implementation of the paper's chain (docs/design.md, Filters; polarity filter off), the
reference the Python benchmark measures dmt22 against. Bench-only: needs numba."""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
import numpy.typing as npt


@numba.njit(cache=True, nogil=True)
def _mask(x, y, t, width, height, shift, dt_ba, dt_refr, out):  # type: ignore[no-untyped-def]
    cw = (width + (1 << shift) - 1) >> shift
    ch = (height + (1 << shift) - 1) >> shift
    last_t = np.zeros(cw * ch, np.int64)
    last_xy = np.full(cw * ch, -1, np.int64)
    seen = np.zeros(cw * ch, np.bool_)
    kept = 0
    for i in range(len(t)):
        c = (np.int64(y[i]) >> shift) * cw + (np.int64(x[i]) >> shift)
        xy = (np.int64(x[i]) << 16) | np.int64(y[i])
        gap = t[i] - last_t[c]
        s = seen[c]
        keep = s and gap < dt_ba and last_xy[c] != xy and gap > dt_refr
        last_t[c] = t[i]
        last_xy[c] = xy
        seen[c] = True
        out[i] = keep
        kept += keep
    return kept


@numba.njit(cache=True, nogil=True)
def _compact(x, y, t, p, mask, kept, ox, oy, ot, op):  # type: ignore[no-untyped-def]
    k = 0
    for i in range(len(t)):
        if mask[i]:
            ox[k] = x[i]
            oy[k] = y[i]
            ot[k] = t[i]
            op[k] = p[i]
            k += 1


def keep_mask(
    x: npt.NDArray[np.uint16],
    y: npt.NDArray[np.uint16],
    t: npt.NDArray[np.int64],
    width: int = 240,
    height: int = 180,
    subsample: int = 4,
    dt_ba_us: int = 1500,
    dt_refr_us: int = 10,
) -> npt.NDArray[np.bool_]:
    """One bool per event, True = kept (First Event + BA + Hot Pixel + Refractory)."""
    out = np.empty(len(t), np.bool_)
    _mask(x, y, t, width, height, int(subsample).bit_length() - 1, dt_ba_us, dt_refr_us, out)
    return out


def apply_indexing(x, y, t, p, **config):  # type: ignore[no-untyped-def]
    """Mask in numba, kept columns by numpy boolean indexing (the usual way)."""
    m = keep_mask(x, y, t, **config)
    return x[m], y[m], t[m], p[m]


def apply_fused(x, y, t, p, **config):  # type: ignore[no-untyped-def]
    """Mask and a numba gather loop into exact-size columns (the fastest numba way we found)."""
    m = np.empty(len(t), np.bool_)
    cfg = {
        "width": 240,
        "height": 180,
        "subsample": 4,
        "dt_ba_us": 1500,
        "dt_refr_us": 10,
        **config,
    }
    kept = _mask(
        x,
        y,
        t,
        cfg["width"],
        cfg["height"],
        int(cfg["subsample"]).bit_length() - 1,
        cfg["dt_ba_us"],
        cfg["dt_refr_us"],
        m,
    )
    ox, oy = np.empty(kept, np.uint16), np.empty(kept, np.uint16)
    ot, op = np.empty(kept, np.int64), np.empty(kept, np.bool_)
    _compact(x, y, t, p, m, kept, ox, oy, ot, op)
    return ox, oy, ot, op


@numba.njit(cache=True, nogil=True)
def _stream_pass(x, y, t, out):  # type: ignore[no-untyped-def]
    for i in range(len(t)):
        out[i] = ((np.int64(x[i]) ^ np.int64(y[i]) ^ t[i]) & 1) == 1


def stream_pass(x, y, t, threads=1):  # type: ignore[no-untyped-def]
    """keep_mask's memory traffic without its work: read x, y, t and write one bool per event
    into a fresh array, the events cut into `threads` equal stretches, one per thread. Its
    2-thread speed-up is what this machine's memory gives a pass like keep_mask's."""
    out = np.empty(len(t), np.bool_)
    cuts = np.linspace(0, len(t), threads + 1).astype(np.int64)
    parts = [slice(a, b) for a, b in itertools.pairwise(cuts)]
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda s: _stream_pass(x[s], y[s], t[s], out[s]), parts))
    return out


@numba.njit(cache=True, nogil=True)
def _compute_pass(n, seed):  # type: ignore[no-untyped-def]
    a, b = seed, 1
    for _ in range(n):
        a = (a * 6364136223846793005 + 1442695040888963407) & 0xFFFFFFFFFFFF
        b ^= a >> 7
    return b


def compute_pass(n, threads=1):  # type: ignore[no-untyped-def]
    """Integer work without memory traffic: `n` steps of a random-number recurrence, cut into
    `threads` equal runs, one per thread. Its 2-thread speed-up is what the cores give work
    that touches no memory (1.00x would mean the two "cores" share one)."""
    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(_compute_pass, [n // threads] * threads, range(threads)))
