"""A harness that looks for the next hostile inputs (docs/robustness.md): hypothesis generates them.

From a small valid file of every format (and a labels file, a corpus, a run folder, a model),
hypothesis derives hostile ones: cut short, bits flipped, bytes overwritten with garbage or
with huge integers (sizes, counts, times in headers), garbage appended; and special files (a
FIFO, a link to ``/dev/zero``, a folder, a link out of a corpus). Each goes to every reader,
every streaming object and every CLI command, run by tests/fuzz_worker.py in a child process
under a 2 GiB address-space limit, and must end as the contract says: a result, a
``dmt22.errors`` class, or for the CLI exit status 0-2 with one line on stderr. A signal, a
panic, a hang, any other exception or an exit 70 (internal error) fails, with the input kept.

Fast by default (CI: a few examples per target, about a minute in all); the long mode
``DMT22_FUZZ_EXAMPLES=500`` runs that many examples per target.
"""

from __future__ import annotations

import json
import os
import resource
import select
import shutil
import socket
import stat
import struct
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from helpers import require
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

HERE = Path(__file__).parent
LIMIT_AS = 2 << 30
#: Seconds one probe may take before it counts as a hang (the machine may be busy).
TIMEOUT_S = 60
EXAMPLES = int(os.environ.get("DMT22_FUZZ_EXAMPLES", "6"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    derandomize=EXAMPLES <= 6,  # CI: the same inputs every run; long mode: new ones
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

# ------------------------------------------------------------------ seed files, every format


def _events(n: int = 300, w: int = 240, h: int = 180) -> dmt22.Events:
    rng = np.random.default_rng(0)
    return dmt22.Events(
        rng.integers(0, w, n),
        rng.integers(0, h, n),
        np.sort(rng.integers(0, 2_000_000, n)),
        rng.integers(0, 2, n),
        w,
        h,
    )


def _evt3(path: Path, ev: dmt22.Events) -> None:
    words = []
    for x, y, t, p in zip(ev.x, ev.y, ev.t, ev.p, strict=True):
        t = int(t)
        words += [0x8000 | (t >> 12) & 0xFFF, 0x6000 | t & 0xFFF, int(y) & 0x7FF]
        words += [0x2000 | (int(p) << 11) | int(x)]
    head = b"% evt 3.0\n% geometry 240x180\n% end\n"
    path.write_bytes(head + struct.pack(f"<{len(words)}H", *words))


def _evt2(path: Path, ev: dmt22.Events) -> None:
    words = []
    for x, y, t, p in zip(ev.x, ev.y, ev.t, ev.p, strict=True):
        t = int(t)
        words += [0x8 << 28 | (t >> 6), (int(p) << 28) | (t & 63) << 22 | int(x) << 11 | int(y)]
    head = b"% evt 2.0\n% geometry 240x180\n% end\n"
    path.write_bytes(head + struct.pack(f"<{len(words)}I", *words))


def _aedat3(path: Path, ev: dmt22.Events) -> None:
    head = b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DAVIS240C\r\n#!END-HEADER\r\n"
    n = len(ev)
    packet = struct.pack("<hhiiiiii", 1, 1, 8, 4, 0, n, n, n)
    for x, y, t, p in zip(ev.x, ev.y, ev.t, ev.p, strict=True):
        packet += struct.pack("<Ii", int(x) << 17 | int(y) << 2 | int(p) << 1 | 1, int(t))
    path.write_bytes(head + packet)


def _h5(path: Path, ev: dmt22.Events) -> None:
    h5py = require("h5py", "dmt22[h5]")
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        for k in "xytp":
            g.create_dataset(k, data=getattr(ev, k), compression="gzip", chunks=(64,))
        f.create_dataset("t_offset", data=np.int64(5))
        ms = np.arange(int(ev.t[-1]) // 1000 + 2) * 1000
        f.create_dataset("ms_to_idx", data=np.searchsorted(ev.t, ms).astype(np.uint64))
        f.attrs["width"], f.attrs["height"] = ev.width, ev.height


def _faery(path: Path, ev: dmt22.Events, **options: Any) -> None:
    """Prophesee DAT, Event Stream or faery's CSV, written by faery (an independent writer)."""
    faery = require("faery", "dmt22[dev]")
    arr = np.zeros(len(ev), faery.EVENTS_DTYPE)
    arr["t"], arr["x"], arr["y"], arr["on"] = ev.t + 1_000, ev.x, ev.y, ev.p
    faery.events_stream_from_array(arr, (ev.width, ev.height)).to_file(str(path), **options)


def _v2e(path: Path, ev: dmt22.Events) -> None:
    """v2e's HDF5 layout: uint32 (t, x, y, p) rows appended to a growing ``events`` dataset
    (and the sensor as ``width`` / ``height`` attributes, which v2e leaves to the reader)."""
    h5py = require("h5py", "dmt22[h5]")
    with h5py.File(path, "w") as f:
        ds = f.create_dataset(
            "events", shape=(0, 4), maxshape=(None, 4), dtype="uint32", chunks=(64, 4)
        )
        rows = np.stack([ev.t, ev.x, ev.y, ev.p]).T.astype(np.uint32)
        for a in range(0, len(rows), 100):
            part = rows[a : a + 100]
            ds.resize(ds.shape[0] + len(part), axis=0)
            ds[-len(part) :] = part
        f.create_dataset("frame_ts", data=np.arange(3, dtype=np.uint32))
        f.attrs["width"], f.attrs["height"] = ev.width, ev.height


def _ros_messages(ts: Any, ev: dmt22.Events) -> list[tuple[int, Any]]:
    """(stamp ns, dvs_msgs/EventArray) of 100 events each, stamped on the sensor clock."""
    types, name = ts.types, "dvs_msgs/msg/EventArray"
    event, array = types["dvs_msgs/msg/Event"], types[name]
    header, stamp = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]

    def t(us: int) -> Any:
        return stamp(sec=us // 1_000_000, nanosec=us % 1_000_000 * 1000)

    out = []
    for a in range(0, len(ev), 100):
        part = ev[a : a + 100]
        evs = [
            event(x=int(x), y=int(y), ts=t(int(u)), polarity=bool(p))
            for x, y, u, p in zip(part.x, part.y, part.t, part.p, strict=True)
        ]
        fields = {"stamp": t(int(part.t[-1])), "frame_id": "camera"}
        if "seq" in header.__dataclass_fields__:
            fields["seq"] = a // 100
        msg = array(header=header(**fields), height=ev.height, width=ev.width, events=evs)
        out.append((int(part.t[-1]) * 1000, msg))
    return out


def _ros1(path: Path, ev: dmt22.Events) -> None:
    """A ROS 1 bag written by rosbags' writer."""
    from dmt22.io import ros

    writer = require("rosbags.rosbag1", "dmt22[ros]").Writer
    ts, name = ros.typestore("ros1_noetic"), "dvs_msgs/msg/EventArray"
    with writer(path) as w:
        conn = w.add_connection("/dvs/events", name, typestore=ts)
        for stamp, msg in _ros_messages(ts, ev):
            w.write(conn, stamp, ts.serialize_ros1(msg, name))


def _ros2(folder: Path, ev: dmt22.Events, plugin: str = "MCAP") -> None:
    """A ROS 2 bag folder (metadata.yaml and its storage file) written by rosbags' writer."""
    from dmt22.io import ros

    rosbag2 = require("rosbags.rosbag2", "dmt22[ros]")
    ts, name = ros.typestore(), "dvs_msgs/msg/EventArray"
    with rosbag2.Writer(folder, version=9, storage_plugin=rosbag2.StoragePlugin[plugin]) as w:
        conn = w.add_connection("/dvs/events", name, typestore=ts)
        for stamp, msg in _ros_messages(ts, ev):
            w.write(conn, stamp, ts.serialize_cdr(msg, name))


def _mcap(path: Path, ev: dmt22.Events) -> None:
    """A lone ROS 2 .mcap file (the storage file of a bag rosbags wrote)."""
    folder = Path(tempfile.mkdtemp())
    _ros2(folder / "bag", ev)
    shutil.move(next((folder / "bag").glob("*.mcap")), path)
    shutil.rmtree(folder)


#: The recording formats and how their seed is written (dmt22's writers where it has one).
FORMATS = {
    "aedat2": ("rec.aedat", lambda p, ev: dmt22.io.write(p, ev)),
    "aedat3": ("rec3.aedat", _aedat3),
    "aedat4": ("rec.aedat4", lambda p, ev: dmt22.io.write(p, ev)),
    "evt2": ("rec2.raw", _evt2),
    "evt3": ("rec3.raw", _evt3),
    "hdf5": ("rec.h5", _h5),
    "npz": ("rec.npz", lambda p, ev: dmt22.io.write(p, ev)),
    "npy": ("rec.npy", lambda p, ev: dmt22.io.write(p, ev)),
    "csv": ("rec.csv", lambda p, ev: dmt22.io.write(p, ev)),
    "dat": ("rec.dat", lambda p, ev: _faery(p, ev, version="dat2")),
    "es": ("rec.es", _faery),
    "v2e": ("v2e.h5", _v2e),
    "faery_csv": ("faery.csv", _faery),
    "ros1": ("rec.bag", _ros1),
    "mcap": ("rec.mcap", _mcap),
}


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("seeds")
    out = {}
    ev = _events()
    for fmt, (name, write) in FORMATS.items():
        write(d / name, ev)
        assert len(dmt22.io.read(d / name)) > 0, fmt  # the seed itself is valid
        out[fmt] = (d / name).read_bytes()
    dmt22.labels.write_labels(
        d / "l.csv",
        [dmt22.labels.Segment("PickUp", 0, 10_000), dmt22.labels.Segment("Place", 10_000, 90_000)],
    )
    assert len(dmt22.labels.read_labels(d / "l.csv")) == 2  # the seed itself is valid
    out["labels"] = (d / "l.csv").read_bytes()
    return out


# ------------------------------------------------------------------ the worker, one per test


class Worker:
    """tests/fuzz_worker.py under RLIMIT_AS, fed one job a line; restarted after a death."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None

    def _start(self) -> subprocess.Popen[str]:
        env = {**os.environ, "MALLOC_ARENA_MAX": "2", "RAYON_NUM_THREADS": "2"}
        return subprocess.Popen(
            [sys.executable, str(HERE / "fuzz_worker.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (LIMIT_AS, LIMIT_AS)),
        )

    def run(self, target: str, path: Path, out: Path) -> dict[str, Any]:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        proc = self.proc
        assert proc.stdin is not None
        assert proc.stdout is not None
        job = {"target": target, "path": str(path), "out": str(out)}
        proc.stdin.write(json.dumps(job) + "\n")
        proc.stdin.flush()
        ready, _, _ = select.select([proc.stdout], [], [], TIMEOUT_S)
        line = proc.stdout.readline() if ready else ""
        if not line:
            hung = proc.poll() is None
            proc.kill()
            proc.wait()
            err = proc.stderr.read()[-3000:] if proc.stderr else ""
            self._close_pipes(proc)
            self.proc = None
            what = f"hung (> {TIMEOUT_S} s)" if hung else f"died (status {proc.returncode})"
            return {"dead": what, "stderr": err}
        result: dict[str, Any] = json.loads(line)
        return result

    @staticmethod
    def _close_pipes(proc: subprocess.Popen[str]) -> None:
        for pipe in (proc.stdin, proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                assert self.proc.stdin is not None
                self.proc.stdin.close()
                self.proc.wait(timeout=30)
            self._close_pipes(self.proc)


@pytest.fixture
def worker() -> Iterator[Worker]:
    """A fresh worker for each test: what one test's libraries take is not held against the
    next one's address space."""
    w = Worker()
    yield w
    w.close()


def check(result: dict[str, Any], target: str, keep: Path) -> None:
    """Assert the contract on one probe's result; keep the input under `keep` when it fails."""
    if target.startswith("cli_") and "status" in result:
        # a progress bar redraws its line with "\r"; what is left is the message
        lines = [ln for ln in result["stderr"].split("\n") if ln and not ln.startswith("\r")]
        if result["status"] == 0:
            ok = not any("error" in ln for ln in lines)
        else:
            ok = result["status"] == 1 and len(lines) == 1 and ": error: " in lines[0]
        ok = ok and "Traceback" not in result["stderr"]
    elif "raised" in result:
        # a sink's missing folder is an OSError, as the CLI reports it (exit 1, one line)
        os_error = target == "publish" and "OSError" in result["mro"]
        ok = result["module"] == "dmt22.errors" or os_error
    else:
        ok = "ok" in result
    if not ok:
        kept = Path(tempfile.mkdtemp(prefix=f"dmt22-fuzz-{target}-"))
        for p in keep.iterdir():
            if p.is_file() and not p.is_symlink():
                shutil.copy(p, kept / p.name)
            elif p.is_dir() and not p.is_symlink():  # a bag folder
                shutil.copytree(p, kept / p.name, symlinks=True, ignore_dangling_symlinks=True)
        pytest.fail(f"{target}: {json.dumps(result)[:3000]} (input kept in {kept})")


# ------------------------------------------------------------------ hostile bytes


@st.composite
def mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    """`seed` cut, flipped, overwritten (garbage or huge integers), extended; or pure garbage."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["cut", "flip", "garbage", "huge", "append", "zero"]))
        n = len(data)
        at = draw(st.integers(0, max(n - 1, 0)))
        if kind == "cut":
            del data[at:]
        elif kind == "flip" and n:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "garbage":
            junk = draw(st.binary(min_size=1, max_size=64))
            data[at : at + len(junk)] = junk
        elif kind == "huge":
            width = draw(st.sampled_from([2, 4, 8]))
            value = draw(
                st.sampled_from(
                    [0, 1, 2**15, 2**16 - 1, 2**31 - 1, 2**31, 2**32 - 1, 2**63, 2**64 - 1]
                )
            ) % (1 << (8 * width))
            order = draw(st.sampled_from(["<", ">"]))
            code = {2: "H", 4: "I", 8: "Q"}[width]
            data[at : at + width] = struct.pack(order + code, value)
        elif kind == "append":
            data += draw(st.binary(min_size=1, max_size=256))
        elif kind == "zero":
            span = draw(st.integers(1, 256))
            data[at : at + span] = bytes(min(span, n - at))
    if draw(st.integers(0, 19)) == 0:
        return draw(st.binary(max_size=512))
    return bytes(data)


READERS = ["read", "info", "chunks", "time_chunks", "streaming"]
CLI = ["cli_info", "cli_filter", "cli_features_tbr", "cli_features_roi"]
SLOW_CLI = ["cli_view_save", "cli_render", "cli_denoise_bench"]


def _probe(worker: Worker, target: str, folder: Path, path: Path) -> None:
    out = folder / "out"
    out.mkdir(exist_ok=True)
    check(worker.run(target, path, out), target, folder)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_readers_and_streams_on_hostile_files(
    fmt: str, seeds: dict[str, bytes], worker: Worker, tmp_path: Path
) -> None:
    name = FORMATS[fmt][0]

    @FUZZ
    @given(data=mutated(seeds[fmt]), target=st.sampled_from(READERS + CLI))
    def probe(data: bytes, target: str) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        (folder / name).write_bytes(data)
        _probe(worker, target, folder, folder / name)
        shutil.rmtree(folder)

    probe()


@pytest.mark.parametrize("target", SLOW_CLI)
def test_slow_commands_on_hostile_files(
    target: str, seeds: dict[str, bytes], worker: Worker, tmp_path: Path
) -> None:
    require("rerun", "dmt22[view]")
    require("imageio_ffmpeg", "dmt22[view]")

    @FUZZ
    @given(fmt=st.sampled_from(["aedat2", "aedat4", "npz", "evt3"]), data=st.data())
    def probe(fmt: str, data: st.DataObject) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        path = folder / FORMATS[fmt][0]
        path.write_bytes(data.draw(mutated(seeds[fmt])))
        _probe(worker, target, folder, path)
        shutil.rmtree(folder)

    probe()


@pytest.mark.parametrize("target", ["labels"])
def test_labels_on_hostile_files(
    target: str, seeds: dict[str, bytes], worker: Worker, tmp_path: Path
) -> None:
    @FUZZ
    @given(data=mutated(seeds["labels"]))
    def probe(data: bytes) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        (folder / "l.csv").write_bytes(data)
        _probe(worker, target, folder, folder / "l.csv")
        shutil.rmtree(folder)

    probe()


def test_ros2_bag_folders_on_hostile_files(worker: Worker, tmp_path: Path) -> None:
    """A ROS 2 bag folder (sqlite3) rosbags wrote: its storage file or its metadata.yaml
    mutated, the folder given to the readers and commands."""
    seed = tmp_path / "seed"
    _ros2(seed, _events(), plugin="SQLITE3")
    store = next(seed.glob("*.db3"))
    files = {"db3": store.read_bytes(), "yaml": (seed / "metadata.yaml").read_bytes()}

    @FUZZ
    @given(
        which=st.sampled_from(["db3", "yaml"]),
        data=st.data(),
        target=st.sampled_from(READERS + CLI),
    )
    def probe(which: str, data: st.DataObject, target: str) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        bag = folder / "bag"
        shutil.copytree(seed, bag)
        victim = bag / (store.name if which == "db3" else "metadata.yaml")
        victim.write_bytes(data.draw(mutated(files[which])))
        _probe(worker, target, folder, bag)
        shutil.rmtree(folder)

    probe()


# ------------------------------------------------------------------ special files


def _special(kind: str, folder: Path, name: str) -> Path:
    path = folder / name
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    elif kind == "dev_null":
        path.symlink_to("/dev/null")
    elif kind == "folder":
        path.mkdir()
    elif kind == "empty":
        path.write_bytes(b"")
    return path


SPECIAL = ["fifo", "dev_zero", "dev_null", "folder", "empty"]


@pytest.mark.parametrize("kind", SPECIAL)
def test_special_files_everywhere(kind: str, worker: Worker, tmp_path: Path) -> None:
    for fmt, (name, _) in sorted(FORMATS.items()):
        for target in [*READERS, *CLI, "labels"]:
            folder = tmp_path / f"{fmt}-{target}"
            folder.mkdir()
            path = _special(kind, folder, name)
            _probe(worker, target, folder, path)


# ------------------------------------------------------------------ JSON files: corpus, run folder


def _json_values() -> st.SearchStrategy[Any]:
    leaves = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20)
    paths = st.sampled_from(
        ["../r.npz", "/etc/passwd", "out/r.npz", "r.npz", "", "a\\b", "r_labels.csv"]
    )
    return st.recursive(
        leaves | paths,
        lambda inner: (
            st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
        ),
        max_leaves=12,
    )


@st.composite
def manifests(draw: st.DrawFn) -> Any:
    """A corpus.json: mostly the right shape with hostile values, sometimes anything."""
    if draw(st.booleans()):
        return draw(_json_values())
    keys = ["subject", "take", "setup", "object", "path", "labels", "origin", "events"]
    entry = {k: draw(_json_values()) for k in keys if draw(st.booleans())}
    entry.setdefault(
        "path", draw(st.sampled_from(["r.npz", "../r.npz", "out/r.npz", "/etc/passwd"]))
    )
    return {"recordings": [entry], "sensor": draw(_json_values())}


def test_corpus_manifests(seeds: dict[str, bytes], worker: Worker, tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "r.npz").write_bytes(seeds["npz"])

    @FUZZ
    @given(manifest=manifests(), target=st.sampled_from(["corpus", "cli_denoise_bench"]))
    def probe(manifest: Any, target: str) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        root = folder / "corpus"
        root.mkdir()
        (root / "r.npz").write_bytes(seeds["npz"])
        (root / "r_labels.csv").write_bytes(seeds["labels"])
        (root / "out").symlink_to(outside)  # a link out of the corpus
        (root / "corpus.json").write_text(json.dumps(manifest))
        _probe(worker, target, folder, root)
        shutil.rmtree(folder)

    probe()


@st.composite
def run_infos(draw: st.DrawFn) -> Any:
    if draw(st.booleans()):
        return draw(_json_values())
    folds = draw(
        st.lists(st.dictionaries(st.sampled_from(["name", "test"]), _json_values()), max_size=3)
    )
    if draw(st.booleans()):
        folds = [{"name": "f0"}]
    config = draw(
        st.dictionaries(st.sampled_from(["method", "protocol", "filters", "seed"]), _json_values())
    )
    return {"folds": folds, "config": config}


def test_run_folders(worker: Worker, tmp_path: Path) -> None:
    @FUZZ
    @given(
        info=run_infos(),
        predictions=st.binary(max_size=300),
        target=st.sampled_from(["run_folder", "cli_evaluate"]),
    )
    def probe(info: Any, predictions: bytes, target: str) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        run = folder / "run"
        (run / "f0").mkdir(parents=True)
        (run / "run.json").write_text(json.dumps(info))
        (run / "f0" / "predictions.npz").write_bytes(predictions)
        _probe(worker, target, folder, run)
        shutil.rmtree(folder)

    probe()


# ------------------------------------------------------------------ model metadata


def test_model_metadata(worker: Worker, tmp_path: Path) -> None:
    require("onnx", "dmt22[onnx]")
    require("onnxruntime", "dmt22[onnx]")
    from hostile_cases import meta, onnx_model

    good = json.loads(meta())

    @st.composite
    def metadata(draw: st.DrawFn) -> str:
        info = json.loads(json.dumps(good))
        for _ in range(draw(st.integers(1, 3))):
            where = info if draw(st.booleans()) else info.setdefault("pipeline", {})
            if not isinstance(where, dict):
                break
            key = draw(st.sampled_from([*where.keys(), "extra"] if where else ["extra"]))
            where[key] = draw(_json_values() | st.integers(-(2**70), 2**70))
        return json.dumps(info)

    @FUZZ
    @given(text=metadata(), outputs=st.sampled_from([5, 1, 7]))
    def probe(text: str, outputs: int) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        onnx_model(folder / "m.onnx", text, outputs=outputs)
        _probe(worker, "model", folder, folder / "m.onnx")
        shutil.rmtree(folder)

    probe()


# ------------------------------------------------------------------ --publish specs and paths

#: What a --publish path may be ({out}: the probe's folder, where these are made).
_PLACES = [
    "{out}/d.jsonl",
    "{out}/link",  # a symlink to a file outside: replaced, never written through
    "{out}/fifo",  # a FIFO nobody reads
    "{out}/dir",
    "{out}/sock",
    "{out}/missing/d.jsonl",
    "/dev/null",
    "-",
    "",
]


@st.composite
def publish_specs(draw: st.DrawFn) -> str:
    """A --publish spec: a known scheme with a hostile place, host, port or query; or anything."""
    scheme = draw(st.sampled_from(["jsonl:", "mcap:", "udp://", "mqtt://", "", "http://"]))
    text = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)
    if scheme in ("jsonl:", "mcap:"):
        return scheme + draw(st.sampled_from(_PLACES) | text)
    host = draw(st.sampled_from(["127.0.0.1", "[::1]", "[::1", "[x]", "", "localhost"]) | text)
    port = draw(st.sampled_from(["", ":0", ":1", ":65535", ":65536", ":99999", ":-1", ":abc", ":"]))
    tail = draw(st.sampled_from(["", "/", "/t", "/t?qos=1", "/t?qos=2", "?x", "/a/b#f", "/%00"]))
    return scheme + host + port + tail


def _places(folder: Path, outside: Path) -> None:
    (folder / "link").symlink_to(outside)
    os.mkfifo(folder / "fifo")
    (folder / "dir").mkdir()
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(folder / "sock"))
    sock.close()


@pytest.mark.parametrize("target", ["publish", "cli_classify_publish", "cli_live_publish"])
def test_publish_specs(target: str, worker: Worker, tmp_path: Path) -> None:
    if target != "publish":
        require("onnxruntime", "dmt22[onnx]")
    outside = tmp_path / "outside.txt"
    outside.write_text("not yours")

    @FUZZ
    @given(spec=publish_specs())
    def probe(spec: str) -> None:
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        _places(folder, outside)
        (folder / "spec").write_text(spec, "utf-8", "surrogateescape")
        _probe(worker, target, folder, folder / "spec")
        assert outside.read_text() == "not yours", spec  # never written through the link
        assert stat.S_ISFIFO((folder / "fifo").lstat().st_mode), spec  # never replaced
        shutil.rmtree(folder)

    probe()
