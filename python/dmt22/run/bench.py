"""``dmt22 bench``: how fast dmt22 runs on this machine (dmt22 only; peers: benches/peers.py).

A synthetic 25 s DAVIS240C recording (``dmt22.synth``) repeated back to back into one stream
(20 copies, ~18 M events; ``quick``: 4), then each case timed `runs` times in turn, one run of
each case after the other so a slow spell of a shared machine falls on all of them alike.
Reports median and best events/s.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmt22 import features, filters, io, synth
from dmt22.events import Events


def stream(copies: int, seed: int = 0) -> Events:
    """Make `copies` synthetic 25 s recordings back to back (each after the one before)."""
    subject = synth.Subject.make(1, np.random.default_rng([seed, 99]))
    rec = synth.make_recording(subject, "right", "wii_remote", 1, seed=seed, duration_s=25.0)
    ev = rec.events
    span = int(ev.t[-1] - ev.t[0]) + 1
    t = np.concatenate([ev.t + k * span for k in range(copies)])
    x, y, p = (np.tile(a, copies) for a in (ev.x, ev.y, ev.p))
    return Events(x, y, t, p, ev.width, ev.height)


def cases(events: Events, folder: Path, model: str | None) -> dict[str, Callable[[], Any]]:
    """Return the timed cases: name -> function."""
    path = folder / "bench.aedat"
    io.write(path, events)
    out: dict[str, Callable[[], Any]] = {
        "read AEDAT 2.0": lambda: io.read(path),
        "filters.apply, 1 thread": lambda: filters.apply(events, threads=1),
        f"filters.apply, {os.cpu_count()} threads": lambda: filters.apply(events),
        "filters.keep_mask, 1 thread": lambda: filters.keep_mask(events, threads=1),
        "features.tbr (30 ms frames)": lambda: features.tbr(events),
        "features.roi (30 ms steps)": lambda: features.roi(events),
    }
    if model is not None:
        from dmt22.run.infer import Classifier

        clf = Classifier(model)
        one = folder / "one.aedat"
        first = events[: int(np.searchsorted(events.t, events.t[0] + 25_000_000))]
        io.write(one, first)
        out["classify 25 s end to end (read + filter + features + ONNX)"] = lambda: clf.predict(
            io.read(one)
        )
    return out


def run(*, quick: bool = False, runs: int = 5, model: str | None = None) -> list[dict[str, Any]]:
    """Time every case; return rows (case, events, median_s, best_s, median / best events/s)."""
    events = stream(4 if quick else 20)
    with tempfile.TemporaryDirectory(prefix="dmt22-bench-") as tmp:
        todo = cases(events, Path(tmp), model)
        times: dict[str, list[float]] = {k: [] for k in todo}
        for fn in todo.values():
            fn()  # warm up: page cache, allocator
        for _ in range(3 if quick else runs):
            for name, fn in todo.items():
                t0 = time.perf_counter()
                out = fn()
                times[name].append(time.perf_counter() - t0)
                del out
    one_copy = len(events) // (4 if quick else 20)
    rows = []
    for name, ts in times.items():
        n = one_copy if name.startswith("classify") else len(events)
        rows.append({"case": name, "events": n, **summary(n, ts)})
    return rows


def cpu_model() -> str:
    """Return the CPU's model name (Linux: /proc/cpuinfo), else what `platform` knows."""
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def filter_kernel() -> str:
    """Name the filter chain's lean loop here: "AVX-512", "AVX2" or "portable".

    ``DMT22_KERNEL=portable|avx2|avx512`` forces one; one the CPU lacks falls back to the next
    one down (:func:`filter_kernel_line` says so).
    """
    from dmt22 import _core

    return _core.filter_kernel()


def filter_kernel_line() -> str:
    """Say which lean loop runs, which ones this CPU has, and why a forced one does not run."""
    from dmt22 import _core

    has = ", ".join(_core.filter_kernels())
    line = f"filter kernel {_core.filter_kernel()} (this CPU runs {has})"
    note = _core.filter_kernel_note()
    return f"{line}; {note}" if note else line


def summary(events: int, times: Sequence[float]) -> dict[str, float]:
    """Median and best of run times (s) and the rates they give (million events / s).

    Parameters
    ----------
    events : int
        Events handled by one run.
    times : sequence of float
        Wall time of each run (s); at least one.
    """
    median = statistics.median(times)
    best = min(times)
    return {
        "median_s": median,
        "best_s": best,
        "median_mev_s": events / median / 1e6,
        "best_mev_s": events / best / 1e6,
    }


def table(rows: list[dict[str, Any]]) -> str:
    """Format the rows as a plain-text table."""
    lines = [f"{'case':<62} {'events':>12} {'median':>12} {'best':>12}"]
    for r in rows:
        if r["case"].startswith("classify"):
            med, best = f"{1e3 * r['median_s']:.1f} ms", f"{1e3 * r['best_s']:.1f} ms"
        else:
            med, best = f"{r['median_mev_s']:.1f} Mev/s", f"{r['best_mev_s']:.1f} Mev/s"
        lines.append(f"{r['case']:<62} {r['events']:>12,} {med:>12} {best:>12}")
    return "\n".join(lines)
