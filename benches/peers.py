"""dmt22 side by side with the libraries a user would pick instead.

Design notes: docs/design.md, Performance targets.

    pip install '.[bench]'      # numba, tonic, dv-processing, faery, h5py (bench-only)
    python benches/peers.py [--quick] [--runs 5] [--model rn_roi.onnx] [--json results.json]

Every case runs in a fresh process on the same seeded streams (a 240 x 180 one of ~20 M events
and a DAVIS346-size 346 x 260 one, ``benches/stream.py``), each peer in its documented, fastest
realistic use, timed `runs` times after one warm-up run (numba compiles there). Reported per
case: median and best events/s, the one-off cost of converting numpy columns into the peer's
input (dv-processing's EventStore is filled with push_back, its only way from Python; tonic takes
a structured array), and the peak extra memory of the timed runs over what the process held
before them (VmHWM, reset before the runs). Ratios are to dmt22's case of the same group and stream.

Peers too slow for the whole stream (tonic's numpy functions) run on its first 1 M events.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

STEP_US = 30_000
SLOW_PREFIX = 1_000_000

# (group, case, description); the first case of a group is its reference
CASES: list[tuple[str, str, str]] = [
    ("filter", "dmt22-apply-1t", "dmt22.filters.apply, 1 thread -> filtered columns"),
    ("filter", "dmt22-apply-all", "dmt22.filters.apply, all cores"),
    ("filter", "dmt22-keep-mask-1t", "dmt22.filters.keep_mask, 1 thread"),
    ("filter", "numba-apply", "numba chain: mask + gather loop"),
    ("filter", "numba-mask", "numba chain: mask only"),
    ("filter", "dv-ba-one-call", "dv-processing BackgroundActivityNoiseFilter, one call"),
    ("filter", "dv-ba-packets", "dv-processing BackgroundActivityNoiseFilter, 30 ms packets"),
    ("filter", "tonic-denoise", "tonic.functional.denoise_numpy (first 1 M events)"),
    ("filter", "tonic-refractory", "tonic.functional.refractory_period_numpy (first 1 M)"),
    ("frames", "dmt22-tbr", "dmt22.features.tbr, 8 bins of 3.75 ms, 1 thread"),
    ("frames", "dmt22-tbr-all", "dmt22.features.tbr, all cores"),
    ("frames", "numba-tbr", "numba TBR, same frames"),
    ("frames", "dv-accumulator", "dv-processing Accumulator, a frame per 30 ms"),
    ("frames", "tonic-toframe", "tonic to_frame_numpy, 30 ms windows (first 1 M)"),
    ("frames", "tonic-binarep", "tonic to_bina_rep_numpy, 8 bits (first 1 M)"),
    ("read", "dmt22-aedat2", "dmt22.io.read, AEDAT 2.0"),
    ("read", "tonic-aedat2", "tonic raw AEDAT 2.0 reader + DAVIS address decode"),
    ("read", "dmt22-aedat4", "dmt22.io.read, AEDAT 4 (LZ4, written by dv-processing)"),
    ("read", "dv-aedat4", "dv-processing MonoCameraRecording, same file"),
    ("evt", "dmt22-evt3", "dmt22.io.read, Prophesee EVT 3.0 (written by faery)"),
    ("evt", "faery-evt3", "faery events_stream_from_file(...).to_array(), same file"),
    ("hdf5", "dmt22-hdf5", "dmt22.io.read, HDF5 events/x,y,t,p + t_offset (DSEC layout)"),
    ("hdf5", "h5py-numpy", "h5py: each dataset [:], t + t_offset as int64, p > 0"),
    ("e2e", "dmt22-e2e", "read AEDAT 2.0 + filter + ROI + ONNX BiLSTM (Classifier.predict)"),
    ("e2e", "peers-e2e", "dv read AEDAT 4 + dv BA filter + numba ROI + onnxruntime"),
]


# ---------------------------------------------------------------------------------------------
# data


def _files_for(only: set[str] | None) -> set[str]:
    """The files (by extension) the selected cases read; all of them by default."""
    if only is None:
        return {"aedat", "aedat4", "raw", "h5"}
    need = set()
    for case in only:
        if "aedat2" in case or case == "dmt22-e2e":
            need.add("aedat")
        if "aedat4" in case or case == "peers-e2e":
            need.add("aedat4")
        if "evt3" in case:
            need.add("raw")
        if "hdf5" in case or "h5py" in case:
            need.add("h5")
    return need


def write_data(folder: Path, scale: float, only: set[str] | None = None) -> dict[str, Any]:
    """Write the streams (npz) and the files the cases read (AEDAT 2.0 and 4, EVT 3.0, HDF5);
    return a description."""
    import dmt22
    from stream import make_stream

    out: dict[str, Any] = {}
    for name, (w, h) in {"240x180": (240, 180), "346x260": (346, 260)}.items():
        # a lower hand rate on the larger sensor (more background) keeps both near 20 M events
        rim = 1.2 if w == 240 else 0.6
        x, y, t, p = make_stream(w, h, rim_rate=rim, duration_s=25.0 * scale)
        np.savez(folder / f"{name}.npz", x=x, y=y, t=t, p=p, width=w, height=h)
        ev = dmt22.Events(x, y, t, p, w, h)
        chip = "DAVIS240C" if w == 240 else "DAVIS346"
        need = _files_for(only)
        if "aedat" in need:
            dmt22.io.write(folder / f"{name}.aedat", ev, chip=chip)
        if "aedat4" in need:
            _write_aedat4(folder / f"{name}.aedat4", ev)
        if "raw" in need:
            _write_evt3(folder / f"{name}.raw", ev)
        if "h5" in need:
            _write_hdf5(folder / f"{name}.h5", ev)
        out[name] = {"events": len(t), "width": w, "height": h}
    return out


def _store(x: Any, y: Any, t: Any, p: Any) -> Any:
    import dv_processing as dv

    s = dv.EventStore()
    for xi, yi, ti, pi in zip(x.tolist(), y.tolist(), t.tolist(), p.tolist(), strict=True):
        s.push_back(ti, xi, yi, pi)
    return s


def _write_aedat4(path: Path, ev: Any) -> None:
    import dv_processing as dv

    cfg = dv.io.MonoCameraWriter.EventOnlyConfig(
        "DAVIS", (ev.width, ev.height), dv.CompressionType.LZ4
    )
    writer = dv.io.MonoCameraWriter(str(path), cfg)
    for a in range(0, len(ev), 100_000):
        b = min(a + 100_000, len(ev))
        writer.writeEvents(_store(ev.x[a:b], ev.y[a:b], ev.t[a:b], ev.p[a:b]))
    del writer


def _write_evt3(path: Path, ev: Any) -> None:
    try:
        import faery
    except ImportError:
        return  # its cases report themselves skipped
    arr = np.zeros(len(ev), faery.EVENTS_DTYPE)
    arr["t"], arr["x"], arr["y"], arr["on"] = ev.t, ev.x, ev.y, ev.p
    faery.events_stream_from_array(arr, (ev.width, ev.height)).to_file(str(path), version="evt3")


def _write_hdf5(path: Path, ev: Any) -> None:
    """The DSEC layout: events/x, y (u16), t (u32, us after t_offset), p (u8), chunked, no
    compression (DSEC's Blosc needs hdf5plugin); t_offset; the sensor size as attributes."""
    try:
        import h5py
    except ImportError:
        return
    t_offset = int(ev.t[0])
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        g.create_dataset("x", data=ev.x, chunks=True)
        g.create_dataset("y", data=ev.y, chunks=True)
        g.create_dataset("t", data=(ev.t - t_offset).astype(np.uint32), chunks=True)
        g.create_dataset("p", data=ev.p.astype(np.uint8), chunks=True)
        f.create_dataset("t_offset", data=np.int64(t_offset))
        f.attrs["width"], f.attrs["height"] = ev.width, ev.height


def _load(folder: Path, stream: str) -> tuple[Any, ...]:
    with np.load(folder / f"{stream}.npz") as d:
        return d["x"], d["y"], d["t"], d["p"], int(d["width"]), int(d["height"])


def _structured(x: Any, y: Any, t: Any, p: Any) -> Any:
    arr = np.empty(len(t), dtype=[("x", "<i2"), ("y", "<i2"), ("t", "<i8"), ("p", "<i1")])
    arr["x"], arr["y"], arr["t"], arr["p"] = x, y, t, p
    return arr


def _slices(t: Any) -> list[tuple[int, int]]:
    edges = [*np.searchsorted(t, np.arange(t[0], t[-1] + STEP_US, STEP_US)).tolist(), len(t)]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


# ---------------------------------------------------------------------------------------------
# cases: each returns (run function, events per run, conversion seconds)


def prepare(
    case: str, folder: Path, stream: str, model: str | None
) -> tuple[Callable[[], Any], int, float]:
    import dmt22

    x, y, t, p, w, h = _load(folder, stream)
    n = len(t)
    ev = dmt22.Events(x, y, t, p, w, h)
    start = time.perf_counter()
    conv = 0.0

    if case == "dmt22-apply-1t":
        return lambda: dmt22.filters.apply(ev, threads=1), n, 0.0
    if case == "dmt22-apply-all":
        return lambda: dmt22.filters.apply(ev), n, 0.0
    if case == "dmt22-keep-mask-1t":
        return lambda: dmt22.filters.keep_mask(ev, threads=1), n, 0.0
    if case in ("numba-apply", "numba-mask"):
        import numba_filters

        cfg = {"width": w, "height": h}
        if case == "numba-mask":
            return lambda: numba_filters.keep_mask(x, y, t, w, h), n, 0.0
        return lambda: numba_filters.apply_fused(x, y, t, p, **cfg), n, 0.0
    if case in ("dv-ba-one-call", "dv-ba-packets"):
        import dv_processing as dv

        dt = datetime.timedelta(microseconds=1500)
        if case == "dv-ba-one-call":
            store = _store(x, y, t, p)
            conv = time.perf_counter() - start

            def one() -> Any:
                f = dv.noise.BackgroundActivityNoiseFilter((w, h), backgroundActivityDuration=dt)
                f.accept(store)
                return f.generateEvents()

            return one, n, conv
        stores = [_store(x[a:b], y[a:b], t[a:b], p[a:b]) for a, b in _slices(t)]
        conv = time.perf_counter() - start

        def packets() -> Any:
            f = dv.noise.BackgroundActivityNoiseFilter((w, h), backgroundActivityDuration=dt)
            kept = 0
            for s in stores:
                f.accept(s)
                kept += len(f.generateEvents())
            return kept

        return packets, n, conv
    if case in ("tonic-denoise", "tonic-refractory", "tonic-toframe", "tonic-binarep"):
        import tonic.functional as tf

        m = min(n, SLOW_PREFIX)
        arr = _structured(x[:m], y[:m], t[:m], p[:m])
        conv = (time.perf_counter() - start) * n / m  # scaled to the whole stream
        size = (w, h, 2)
        if case == "tonic-denoise":
            return lambda: tf.denoise_numpy(arr, filter_time=1500), m, conv
        if case == "tonic-refractory":
            return lambda: tf.refractory_period_numpy(arr, refractory_period=10), m, conv
        if case == "tonic-toframe":
            return lambda: tf.to_frame_numpy(arr, size, time_window=STEP_US), m, conv
        frames_n = int((t[m - 1] - t[0]) // STEP_US) + 1

        def bina() -> Any:
            frames = tf.to_frame_numpy(arr, size, n_time_bins=frames_n * 8)
            return tf.to_bina_rep_numpy(frames[: frames_n * 8], n_frames=frames_n, n_bits=8)

        return bina, m, conv
    if case == "dmt22-tbr":
        return lambda: dmt22.features.tbr(ev, threads=1), n, 0.0
    if case == "dmt22-tbr-all":
        return lambda: dmt22.features.tbr(ev), n, 0.0
    if case == "numba-tbr":
        from bench_features import numba_tbr

        return lambda: numba_tbr(x, y, t, w, h, 3750, 8), n, 0.0
    if case == "dv-accumulator":
        import dv_processing as dv

        stores = [_store(x[a:b], y[a:b], t[a:b], p[a:b]) for a, b in _slices(t)]
        conv = time.perf_counter() - start

        def accumulate() -> Any:
            acc = dv.Accumulator((w, h))
            frames = 0
            for s in stores:
                acc.accept(s)
                acc.generateFrame()
                frames += 1
            return frames

        return accumulate, n, conv
    if case in ("dmt22-aedat2", "dmt22-aedat4"):
        path = folder / f"{stream}.{'aedat' if case.endswith('2') else 'aedat4'}"
        return lambda: dmt22.io.read(path), n, 0.0
    if case == "tonic-aedat2":
        from tonic.io import get_aer_events_from_file, read_aedat_header_from_file

        path = folder / f"{stream}.aedat"

        def tonic_read() -> Any:
            header = read_aedat_header_from_file(str(path))
            raw = get_aer_events_from_file(str(path), header[0], header[1])
            a = raw["address"].astype(np.uint32)
            keep = (a & 0x80000400) == 0
            a = a[keep]
            return ((a >> 12) & 0x3FF, (a >> 22) & 0x1FF, raw["timeStamp"][keep], (a >> 11) & 1)

        return tonic_read, n, 0.0
    if case == "dv-aedat4":
        import dv_processing as dv

        path = folder / f"{stream}.aedat4"

        def dv_read() -> Any:
            reader = dv.io.MonoCameraRecording(str(path))
            parts = []
            while reader.isRunning():
                batch = reader.getNextEventBatch()
                if batch is not None:
                    parts.append(batch.numpy())
            return np.concatenate(parts)

        return dv_read, n, 0.0
    if case in ("dmt22-evt3", "dmt22-hdf5"):
        path = folder / f"{stream}.{'raw' if case == 'dmt22-evt3' else 'h5'}"
        if not path.exists():
            raise LookupError(f"no {path.name}: needs faery / h5py to write it")
        return lambda: dmt22.io.read(path), n, 0.0
    if case == "faery-evt3":
        import faery

        path = folder / f"{stream}.raw"
        return lambda: faery.events_stream_from_file(str(path)).to_array(), n, 0.0
    if case == "h5py-numpy":
        import h5py

        path = folder / f"{stream}.h5"

        def h5py_read() -> Any:
            with h5py.File(path, "r") as f:
                g = f["events"]
                t = g["t"][:].astype(np.int64) + int(f["t_offset"][()])
                return g["x"][:], g["y"][:], t, g["p"][:] > 0

        return h5py_read, n, 0.0
    if case in ("dmt22-e2e", "peers-e2e"):
        if model is None:
            raise LookupError("needs --model")
        from dmt22.run.infer import Classifier

        clf = Classifier(model, threads=1)
        if case == "dmt22-e2e":
            path = folder / f"{stream}.aedat"
            return lambda: clf.predict(dmt22.io.read(path)), n, 0.0
        return _peers_e2e(clf, folder / f"{stream}.aedat4", w, h), n, 0.0
    raise ValueError(f"unknown case {case}")


def _peers_e2e(clf: Any, path: Path, w: int, h: int) -> Callable[[], Any]:
    """What a user would assemble from the peers: dv-processing reads and filters, a numba ROI,
    onnxruntime runs the same network with the same normalisation."""
    import dv_processing as dv
    from bench_features import numba_roi

    def run() -> Any:
        reader = dv.io.MonoCameraRecording(str(path))
        f = dv.noise.BackgroundActivityNoiseFilter(
            (w, h), backgroundActivityDuration=datetime.timedelta(microseconds=1500)
        )
        parts = []
        while reader.isRunning():
            batch = reader.getNextEventBatch()
            if batch is not None:
                f.accept(batch)
                parts.append(f.generateEvents().numpy())
        e = np.concatenate(parts)
        feats = numba_roi(
            e["x"].astype(np.int64), e["y"].astype(np.int64), e["timestamp"], w, h, STEP_US, 2, 50
        )
        return clf.logits(feats)

    return run


def run_case(case: str, folder: Path, stream: str, runs: int, model: str | None) -> dict[str, Any]:
    from dmt22.run.bench import summary

    fn, n, conv = prepare(case, folder, stream, model)
    fn()  # warm up (numba compiles here)
    before_kb = _rss_kb()
    _reset_peak()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        del out
    peak_kb = _peak_kb()
    return {
        "case": case,
        "stream": stream,
        "events": n,
        **summary(n, times),
        "convert_s": conv,
        "peak_extra_mb": max(peak_kb - before_kb, 0) / 1024,
        "runs": runs,
    }


def _reset_peak() -> None:
    """Reset the process's peak RSS (VmHWM) to its current RSS (Linux >= 4.0)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def _peak_kb() -> int:
    with open("/proc/self/status") as f:
        line = next(ln for ln in f if ln.startswith("VmHWM:"))
    return int(line.split()[1])


def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


# ---------------------------------------------------------------------------------------------
# driver


def versions() -> dict[str, str]:
    import dmt22

    out = {"dmt22": dmt22.__version__, "numpy": np.__version__, "python": platform.python_version()}
    for mod in ("numba", "tonic", "dv_processing", "onnxruntime", "faery", "h5py"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:  # a peer that is missing or broken is reported as such
            out[mod] = "missing"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="streams of ~5 M events, 3 runs")
    ap.add_argument("--model", help="an RN-ROI model for the end-to-end cases")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--only", help="comma-separated case names")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--data", help=argparse.SUPPRESS)
    ap.add_argument("--stream", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:  # a worker: one case, one stream, in this fresh process
        try:
            result = run_case(args.case, Path(args.data), args.stream, args.runs, args.model)
        except (ImportError, LookupError) as e:
            result = {"case": args.case, "stream": args.stream, "skipped": str(e)}
        print("RESULT " + json.dumps(result))
        return
    runs = 3 if args.quick else args.runs
    only = set(args.only.split(",")) if args.only else None
    with tempfile.TemporaryDirectory(prefix="dmt22-peers-") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        data = write_data(folder, 0.25 if args.quick else 1.0, only)
        print(f"data: {data} ({time.perf_counter() - t0:.0f} s to write)", flush=True)
        results = []
        for stream in data:
            for group, case, _ in CASES:
                if only and case not in only:
                    continue
                if group == "e2e" and stream != "240x180":
                    continue  # the models are for the DAVIS240C
                cmd = [
                    sys.executable,
                    __file__,
                    "--case",
                    case,
                    "--data",
                    tmp,
                    "--stream",
                    stream,
                    "--runs",
                    str(runs),
                ] + (["--model", args.model] if args.model else [])
                proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
                if proc.returncode != 0 or not line:
                    r = {"case": case, "stream": stream, "skipped": proc.stderr.strip()[-300:]}
                else:
                    r = json.loads(line[0][7:])
                r["group"] = group
                results.append(r)
                shown = r.get("skipped") or f"{r['median_mev_s']:.1f} Mev/s"
                print(f"  {stream} {case}: {shown}", flush=True)
    table = markdown(results)
    print(table)
    info = {"versions": versions(), "machine": machine(), "runs": runs, "results": results}
    print(json.dumps(info["versions"]), info["machine"])
    if args.json:
        Path(args.json).write_text(json.dumps(info, indent=1))


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
        cpu = model
    except (OSError, StopIteration):
        pass
    from dmt22.run.bench import filter_kernel_line

    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; "
        f"{filter_kernel_line()}"
    )


def markdown(results: list[dict[str, Any]]) -> str:
    desc = {c: d for _, c, d in CASES}
    refs: dict[tuple[str, str], float] = {}
    for r in results:
        if "skipped" in r:
            continue
        key = (r["group"], r["stream"])
        first = next(c for g, c, _ in CASES if g == r["group"])
        if r["group"] == "read":
            first = "dmt22-aedat4" if "aedat4" in r["case"] else "dmt22-aedat2"
            key = (r["group"] + first, r["stream"])
        if r["case"] == first:
            refs[key] = r["median_mev_s"]
    lines = [
        "| stream | case | median Mev/s | best Mev/s | dmt22 / this | convert s | peak extra MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if "skipped" in r:
            lines.append(
                f"| {r['stream']} | {desc[r['case']]} | skipped: {r['skipped'][:60]} | | | | |"
            )
            continue
        key = (r["group"], r["stream"])
        if r["group"] == "read":
            key = (
                r["group"] + ("dmt22-aedat4" if "aedat4" in r["case"] else "dmt22-aedat2"),
                r["stream"],
            )
        ref = refs.get(key)
        ratio = f"{ref / r['median_mev_s']:.2f}x" if ref else ""
        lines.append(
            f"| {r['stream']} | {desc[r['case']]} | {r['median_mev_s']:.2f} "
            f"| {r['best_mev_s']:.2f} | {ratio} | {r['convert_s']:.2f} | {r['peak_extra_mb']:.0f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
