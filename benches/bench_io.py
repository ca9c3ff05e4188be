"""Benchmark of reading AEDAT 2.0: dmt22 beside a plain numpy decoder, and the peak memory of
streaming a large file with ``dmt22.io.iter_chunks``.

    python benches/bench_io.py [--runs 5] [--big-gb 1.0] [--dir /tmp]

The numpy decoder is what a user would write without a reader library (and what tonic's
``read_dvs_ibm``-style helpers do): ``np.fromfile`` of big-endian (u32, u32) records, then
vectorised masks and shifts.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import dmt22
from stream import make_stream


def numpy_read_aedat2(path: Path) -> tuple[np.ndarray, ...]:
    data = path.read_bytes()
    marker = b"#End Of ASCII Header\r\n"
    start = data.index(marker) + len(marker)
    rec = np.frombuffer(data, dtype=">u4", offset=start).reshape(-1, 2)
    a, ts = rec[:, 0], rec[:, 1]
    keep = (a & 0x80000400) == 0
    a, ts = a[keep], ts[keep]
    x = ((a >> 12) & 0x3FF).astype(np.uint16)
    y = ((a >> 22) & 0x1FF).astype(np.uint16)
    p = ((a >> 11) & 1).astype(bool)
    wraps = np.concatenate([[0], np.cumsum(np.diff(ts.astype(np.int64)) < -(1 << 31))])
    return x, y, ts.astype(np.int64) + (wraps << 32), p


def _time_cases(
    cases: dict[str, Callable[[], object]], runs: int
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Run every case `runs` times, in turn; return the wall and the CPU times (s) by case."""
    times: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(runs):
        for name, fn in cases.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return times, cpu


def _ratio(times: dict[str, list[float]], slow: str, fast: str) -> float:
    """Median time of case `slow` over the median time of case `fast`."""
    return statistics.median(times[slow]) / statistics.median(times[fast])


def _compare(
    cases: dict[str, Callable[[], object]],
    runs: int,
    n: int,
    size: int,
    pairs: list[tuple[str, str, str]],
) -> None:
    """Time `cases` (each reads `n` events from `size` bytes), print their rates, then for each
    (slow, fast, label) the ratio of their median wall times and of their CPU times."""
    times, cpu = _time_cases(cases, runs)
    for name, ts in times.items():
        med = statistics.median(ts)
        print(
            f"{name:<16} median {n / med / 1e6:7.1f} Mev/s  ({size / med / 1e9:.2f} GB/s), "
            f"best {n / min(ts) / 1e6:.1f} Mev/s"
        )
    for slow, fast, label in pairs:
        wall, on_cpu = _ratio(times, slow, fast), _ratio(cpu, slow, fast)
        print(f"{label}: {wall:.2f}x (on CPU time, steadier on a shared machine: {on_cpu:.2f}x)")


def aedat4_vs_dv(events: dmt22.Events, folder: Path, runs: int) -> None:
    """dmt22's AEDAT 4 reader beside dv-processing's own, on one LZ4 file dv-processing wrote."""
    try:
        import dv_processing as dv
    except ImportError:
        print("aedat4: dv-processing is not installed (pip install dv-processing); skipped")
        return
    n = min(len(events), 5_000_000)
    path = folder / "dmt22-bench.aedat4"
    cfg = dv.io.MonoCameraWriter.EventOnlyConfig("DAVIS240C", (240, 180), dv.CompressionType.LZ4)
    writer = dv.io.MonoCameraWriter(str(path), cfg)
    for a in range(0, n, 10_000):
        store = dv.EventStore()
        sl = slice(a, min(a + 10_000, n))
        for x, y, t, p in zip(
            events.x[sl].tolist(),
            events.y[sl].tolist(),
            events.t[sl].tolist(),
            events.p[sl].tolist(),
            strict=True,
        ):
            store.push_back(t, x, y, p)
        writer.writeEvents(store)
    del writer

    def with_dv() -> int:
        reader = dv.io.MonoCameraRecording(str(path))
        total = 0
        while reader.isRunning():
            batch = reader.getNextEventBatch()
            if batch is not None:
                total += len(batch.numpy())
        return total

    cases = {"dmt22.io.read": lambda: len(dmt22.io.read(path)), "dv-processing": with_dv}
    assert with_dv() == len(dmt22.io.read(path)) == n
    size = path.stat().st_size
    print(
        f"aedat4 (LZ4, written by dv-processing {dv.__version__}): {n:,} events, "
        f"{size / 1e6:.0f} MB"
    )
    pairs = [("dv-processing", "dmt22.io.read", "dmt22 speed / dv-processing (target >= 2)")]
    _compare(cases, runs, n, size, pairs)
    path.unlink()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--big-gb", type=float, default=1.0, help="size of the streamed file (0: skip)")
    ap.add_argument("--dir", default="/tmp", help="where the test files go")
    args = ap.parse_args()
    folder = Path(args.dir)
    x, y, t, p = make_stream()
    events = dmt22.Events(x, y, t, p)
    path = folder / "dmt22-bench.aedat"
    dmt22.io.write(path, events)
    size = path.stat().st_size
    print(
        f"file: {len(events):,} events, {size / 1e6:.0f} MB; dmt22 {dmt22.__version__}, "
        f"numpy {np.__version__}; {args.runs} runs each, in turn; "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    cases = {
        "dmt22.io.read": lambda: dmt22.io.read(path),
        "numpy decoder": lambda: numpy_read_aedat2(path),
        # the floor: the same bytes read into one array, nothing decoded (target: <= 2x this)
        "np.fromfile": lambda: np.fromfile(path, dtype=np.uint8),
    }
    check = numpy_read_aedat2(path)
    assert dmt22.io.read(path).equals(dmt22.Events(*check))
    pairs = [
        ("numpy decoder", "dmt22.io.read", "dmt22 speed / numpy decoder"),
        ("dmt22.io.read", "np.fromfile", "dmt22.io.read time / np.fromfile time (target <= 2)"),
    ]
    _compare(cases, args.runs, len(events), size, pairs)
    path.unlink()
    aedat4_vs_dv(events, folder, args.runs)
    if args.big_gb > 0:
        big = folder / "dmt22-big.aedat"
        repeats = max(1, round(args.big_gb * 1e9 / size))
        span = int(t[-1]) + 1
        with dmt22.io.EventWriter(big) as w:
            for k in range(repeats):
                for a in range(0, len(t), 2_000_000):
                    sl = slice(a, a + 2_000_000)
                    w.write(dmt22.Events(x[sl], y[sl], (t[sl] + k * span) % (1 << 32), p[sl]))
        # VmHWM, not ru_maxrss: the latter counts the parent's pages the child had before exec.
        code = (
            "import dmt22, sys\n"
            "n = sum(len(c) for c in dmt22.io.iter_chunks(sys.argv[1], step_us=30_000))\n"
            "hwm = [line for line in open('/proc/self/status') if line.startswith('VmHWM')]\n"
            "print(n, hwm[0].split()[1])"
        )
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", code, str(big)], check=True, capture_output=True, text=True
        ).stdout.split()
        wall = time.perf_counter() - t0
        print(
            f"iter_chunks(step_us=30000) over {big.stat().st_size / 1e9:.2f} GB "
            f"({int(out[0]):,} events): peak RSS {int(out[1]) / 1024:.0f} MB, {wall:.1f} s"
        )
        big.unlink()


if __name__ == "__main__":
    main()
