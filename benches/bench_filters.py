"""Python benchmark of the filter chain: dmt22 beside a numba implementation, same run, same data.

    pip install numba            # bench-only dependency
    python benches/bench_filters.py [--runs 7] [--duration-s 25] [--rim-rate 1.2]

Prints median and best events/s over the runs and each case's ratio to the numba references,
after checking that every case keeps exactly the same events. `push_into` writes into arrays
reused from run to run, so it pays no fresh pages. The header names the CPU model and the
kernel the other cases ran (AVX-512, AVX2 or portable: the fastest the CPU has, or the one an
outer DMT22_KERNEL forces); the `... loop` cases run each other kernel the CPU has, forced by
DMT22_KERNEL (`portable loop`: what ARM and x86-64 CPUs without AVX2 run), and the summary
gives each kernel's 1-thread ratios to numba on CPU time. Three bounds show what this machine gives
a second thread: `bound: stream pass` reads and writes what keep_mask does, with no work (the
memory); `bound: compute only` does integer work that touches no memory (the cores); `bound:
two halves at once` runs the two halves of the stream as two independent 1-thread calls on two
threads, no fix-ups and no moves, the most any split of one call across two threads could give.

Each run is timed by the wall clock and by the CPU time of the process: on a shared machine the
CPU time of a 1-thread case is the steadier figure (time-slicing by other users does not
count), so the 1-thread ratios are given on both clocks. The 2-thread ratios are medians over
the runs of each run's own ratio (the cases of a run are timed one after the other), which
follows a shared host whose speed changes from second to second better than a ratio of medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import dmt22
import numba_filters
from dmt22.run.bench import cpu_model, filter_kernel_line
from stream import make_stream

#: The cases that time keep_mask's memory traffic alone (`numba_filters.stream_pass`).
BOUND = "bound: stream pass, "
#: The cases that time work without memory traffic (`numba_filters.compute_pass`).
COMPUTE = "bound: compute only, "
#: The cases that run the two halves of the stream as independent calls at once.
HALVES = "bound: two halves at once, "


def round_robin(
    cases: dict[str, Callable[[], Any]], runs: int
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Time every case `runs` times, one run of each case in turn, so that a slow spell of this
    shared machine falls on all cases alike. Returns wall and process CPU seconds per run."""
    wall: dict[str, list[float]] = {name: [] for name in cases}
    cpu: dict[str, list[float]] = {name: [] for name in cases}
    for run in range(runs):
        # Every other run in reverse order, so no case always follows the same neighbour.
        order = list(cases.items())
        for name, fn in order[::-1] if run % 2 else order:
            c0, t0 = time.process_time(), time.perf_counter()
            out = fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
            del out
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--rim-rate", type=float, default=1.2, help="hand event rate (1.2: ~20 M)")
    ap.add_argument("--duration-s", type=float, default=25.0)
    args = ap.parse_args()

    x, y, t, p = make_stream(duration_s=args.duration_s, rim_rate=args.rim_rate)
    n = len(t)
    events = dmt22.Events(x, y, t, p)
    print(
        f"stream: {n:,} events, 240 x 180, {args.duration_s:g} s; dmt22 {dmt22.__version__}, "
        f"numba {numba_filters.numba.__version__}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores; {args.runs} runs each"
    )

    # What the cases run unless told otherwise (an outer DMT22_KERNEL included).
    print(f"CPU {cpu_model()}; {filter_kernel_line()}")
    chosen = dmt22._core.filter_kernel()
    # The other kernels this CPU has, by name and the DMT22_KERNEL value that forces each.
    keys = {"portable": "portable", "AVX2": "avx2", "AVX-512": "avx512"}
    others = [k for k in dmt22._core.filter_kernels() if k != chosen]

    def forced(kernel: str, fn: Callable[[], Any]) -> Callable[[], Any]:
        """`fn` on the lean loop `kernel`: the chain reads DMT22_KERNEL when it is made."""

        def run() -> Any:
            before = os.environ.get("DMT22_KERNEL")
            os.environ["DMT22_KERNEL"] = keys[kernel]
            try:
                return fn()
            finally:
                if before is None:
                    del os.environ["DMT22_KERNEL"]
                else:
                    os.environ["DMT22_KERNEL"] = before

        return run

    half = n // 2
    halves = [dmt22.Events(x[a:b], y[a:b], t[a:b], p[a:b]) for a, b in ((0, half), (half, n))]
    pool = ThreadPoolExecutor(2)

    def at_once(fn: Callable[[dmt22.Events], Any]) -> Callable[[], Any]:
        """`fn` on each half on its own thread (dmt22's calls release the GIL)."""
        return lambda: list(pool.map(fn, halves))

    dtypes = (np.uint16, np.uint16, np.int64, np.bool_)
    reused = tuple(np.zeros(n, d) for d in dtypes)  # touched once, before the runs

    def push_into() -> Any:
        """A fresh chain without statistics (as `apply`) into the same arrays every run."""
        chain = dmt22._core.FilterChain(240, 180, stats=False)
        k = chain.push_into(events, *reused, threads=1)
        return dmt22.Events(*(a[:k] for a in reused), 240, 180)

    cases: dict[str, Callable[[], Any]] = {
        "dmt22 apply, 1 thread": lambda: dmt22.filters.apply(events, threads=1),
        "dmt22 push_into, 1t, reused": push_into,
        "dmt22 apply, 2 threads": lambda: dmt22.filters.apply(events, threads=2),
        "dmt22 keep_mask, 1 thread": lambda: dmt22.filters.keep_mask(events, threads=1),
        "dmt22 keep_mask, 2 threads": lambda: dmt22.filters.keep_mask(events, threads=2),
        **{
            f"dmt22 apply, 1t, {k} loop": forced(k, lambda: dmt22.filters.apply(events, threads=1))
            for k in others
        },
        **{
            f"dmt22 keep_mask, 1t, {k} loop": forced(
                k, lambda: dmt22.filters.keep_mask(events, threads=1)
            )
            for k in others
        },
        "numba mask": lambda: numba_filters.keep_mask(x, y, t),
        "numba mask + numpy indexing": lambda: numba_filters.apply_indexing(x, y, t, p),
        "numba mask + numba gather": lambda: numba_filters.apply_fused(x, y, t, p),
        HALVES + "keep_mask": at_once(lambda e: dmt22.filters.keep_mask(e, threads=1)),
        HALVES + "apply": at_once(lambda e: dmt22.filters.apply(e, threads=1)),
        BOUND + "1 thread": lambda: numba_filters.stream_pass(x, y, t, threads=1),
        BOUND + "2 threads": lambda: numba_filters.stream_pass(x, y, t, threads=2),
        COMPUTE + "1 thread": lambda: numba_filters.compute_pass(n, threads=1),
        COMPUTE + "2 threads": lambda: numba_filters.compute_pass(n, threads=2),
    }
    reference_mask = numba_filters.keep_mask(x, y, t)
    for name, fn in cases.items():  # warm up (numba compiles) and check every output
        out = fn()
        if name.startswith(HALVES):  # each half from a blank state, as its own call
            parts = [o.t if isinstance(o, dmt22.Events) else o for o in out]
            masks = [numba_filters.keep_mask(e.x, e.y, e.t) for e in halves]
            refs = [
                m if parts[0].dtype == np.bool_ else e.t[m]
                for e, m in zip(halves, masks, strict=True)
            ]
            assert all(np.array_equal(a, b) for a, b in zip(parts, refs, strict=True)), name
            continue
        if name.startswith((BOUND, COMPUTE)):
            continue
        kept_t = (
            out.t if isinstance(out, dmt22.Events) else out[2] if isinstance(out, tuple) else None
        )
        if kept_t is not None:
            assert np.array_equal(kept_t, t[reference_mask]), name
        else:
            assert np.array_equal(out, reference_mask), name
    results, cpu = round_robin(cases, args.runs)

    def mevs(name: str) -> float:
        return n / statistics.median(results[name]) / 1e6

    def cpu_mevs(name: str) -> float:
        return n / statistics.median(cpu[name]) / 1e6

    print(f"{'case':<34} {'median Mev/s':>13} {'best Mev/s':>11}  ratio to numba")
    for name, times in results.items():
        ref = (
            "numba mask" if "mask" in name and "apply" not in name and "numba" not in name else None
        )
        if "apply" in name or "push_into" in name:
            ratio = (
                f"{mevs(name) / mevs('numba mask + numpy indexing'):.2f}x (indexing), "
                f"{mevs(name) / mevs('numba mask + numba gather'):.2f}x (gather)"
            )
        elif ref:
            ratio = f"{mevs(name) / mevs(ref):.2f}x (mask)"
        else:
            ratio = ""
        print(f"{name:<34} {mevs(name):>13.1f} {n / min(times) / 1e6:>11.1f}  {ratio}")
    print(
        f"kept {int(reference_mask.sum()):,} of {n:,} events "
        f"({100 * reference_mask.mean():.1f} %); all cases identical"
    )

    def cpu_best(name: str) -> float:
        return n / min(cpu[name]) / 1e6

    print("1 thread on CPU time (process_time medians; best = fastest run, the least disturbed):")
    # Each kernel's own cases, the slowest kernel first.
    by_kernel = [
        (k, f"dmt22 {what}, 1 thread" if k == chosen else f"dmt22 {what}, 1t, {k} loop", ref)
        for k in dmt22._core.filter_kernels()
        for what, ref in (("keep_mask", "numba mask"), ("apply", "numba mask + numba gather"))
    ]
    for kernel, name, ref in by_kernel:
        print(
            f"  {kernel + ':':<9} {name:<32} {cpu_mevs(name):7.1f} Mev/s  "
            f"{ref} {cpu_mevs(ref):7.1f}  "
            f"ratio {cpu_mevs(name) / cpu_mevs(ref):.2f}x; best {cpu_best(name):.1f} vs "
            f"{cpu_best(ref):.1f}, ratio {cpu_best(name) / cpu_best(ref):.2f}x"
        )
    for name in ("dmt22 keep_mask, 2 threads", "dmt22 apply, 2 threads"):
        one_name = name.replace("2 threads", "1 thread")
        halves_name = HALVES + name.split()[1].rstrip(",")
        work = statistics.median(cpu[name]) / statistics.median(cpu[one_name])
        apart = statistics.median(cpu[halves_name]) / statistics.median(cpu[one_name])
        print(
            f"  {name}: CPU time {work:.2f}x its 1-thread CPU time (1.00 = no overhead from "
            f"splitting); two halves at once {apart:.2f}x (no split: what sharing costs)"
        )
    for name in ("dmt22 keep_mask, 1 thread", "dmt22 apply, 1 thread"):
        for k in others:
            loop = name.replace("1 thread", f"1t, {k} loop")
            ratio = cpu_mevs(name) / cpu_mevs(loop)
            print(f"  {name} ({chosen}): {ratio:.2f}x the {k} loop on CPU time")

    def paired(a: str, b: str) -> float:
        """Median over the runs of case `b`'s speed over case `a`'s in the same run."""
        return statistics.median(ta / tb for ta, tb in zip(results[a], results[b], strict=True))

    stream = paired(BOUND + "1 thread", BOUND + "2 threads")
    compute = paired(COMPUTE + "1 thread", COMPUTE + "2 threads")
    print(
        f"2 threads / 1 thread (medians of each run's ratio; the stream pass {stream:.2f}x, "
        f"compute only {compute:.2f}x):"
    )
    for what in ("keep_mask", "apply"):
        one, two, halves_at_once = (
            f"dmt22 {what}, 1 thread",
            f"dmt22 {what}, 2 threads",
            HALVES + what,
        )
        # The least a call's time can be on two threads if its work per event is compute that
        # halves plus the memory time of the stream pass, which shrinks only by `stream`.
        work_s = statistics.median(results[one])
        memory_s = statistics.median(results[BOUND + "1 thread"])
        model = work_s / ((work_s - memory_s) / 2 + memory_s / stream)
        print(
            f"  {what:<9}: 2 threads {paired(one, two):.2f}x; two halves at once "
            f"{paired(one, halves_at_once):.2f}x (2 threads are "
            f"{paired(halves_at_once, two):.2f}x of it); compute halving + the stream pass's "
            f"memory gives at most {model:.2f}x"
        )


if __name__ == "__main__":
    main()
