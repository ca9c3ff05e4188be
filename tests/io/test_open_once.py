"""Every input is opened once (dmt22.io.open): the sensor, whole events, chunks, the
description and a writer of the same sensor all read through that one open.

Opens are counted by the kernel, whoever opens (Python, the Rust core, numpy, zipfile, h5py's
C library): with inotify in-process (Linux), and with strace around the ``dmt22`` command
where strace is installed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import struct
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from helpers import REQUIRE_ALL, random_stream, require

IN_ACCESS, IN_CLOSE_NOWRITE, IN_OPEN = 0x01, 0x10, 0x20


def _unavailable(why: str) -> None:
    """Skip a test this machine cannot run; under CI's DMT22_REQUIRE_ALL, fail it."""
    if REQUIRE_ALL:
        pytest.fail(why)
    pytest.skip(why)


class OpenCounter:
    """Count the opens of one file with inotify.

    The kernel merges an event into an identical one still unread at the tail of the queue,
    so reads and closes are watched too: two opens count as two unless nothing at all (no read,
    no close) happens to the file between them.
    """

    def __init__(self, path: Path) -> None:
        if not sys.platform.startswith("linux") and not REQUIRE_ALL:
            pytest.skip("inotify is Linux's")
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        self.fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if self.fd < 0:
            _unavailable(f"no inotify here (errno {ctypes.get_errno()})")
        mask = IN_OPEN | IN_ACCESS | IN_CLOSE_NOWRITE
        if libc.inotify_add_watch(self.fd, os.fsencode(path), mask) < 0:
            os.close(self.fd)
            _unavailable(f"cannot watch {path} (errno {ctypes.get_errno()})")

    def opens(self) -> int:
        """Opens since the last call."""
        n = 0
        while True:
            try:
                data = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                return n
            at = 0
            while at < len(data):
                _wd, mask, _cookie, length = struct.unpack_from("iIII", data, at)
                n += bool(mask & IN_OPEN)
                at += 16 + length

    def close(self) -> None:
        os.close(self.fd)


@pytest.fixture
def count_opens() -> Iterator[Callable[[Path], OpenCounter]]:
    counters: list[OpenCounter] = []

    def make(path: Path) -> OpenCounter:
        counters.append(OpenCounter(path))
        return counters[-1]

    yield make
    for c in counters:
        c.close()


def evt2(path: Path) -> Path:
    cd = lambda on, t, x, y: on << 28 | t << 22 | x << 11 | y  # noqa: E731
    words = [0x8000_0001, cd(1, 2, 5, 6), cd(0, 3, 7, 8), cd(1, 9, 600, 470)]
    path.write_bytes(b"% evt 2.0\n% geometry 640x480\n" + struct.pack("<4I", *words))
    return path


def inputs(tmp_path: Path) -> dict[str, Path]:
    e = random_stream(5_000, seed=3)
    files = {}
    for name in ("in.npy", "in.aedat", "in.aedat4", "in.npz", "in.csv"):
        dmt22.io.write(tmp_path / name, e)
        files[name] = tmp_path / name
    files["in.raw"] = evt2(tmp_path / "in.raw")
    try:
        import h5py
    except ImportError:
        return files
    with h5py.File(tmp_path / "in.h5", "w") as f:
        for k in "xytp":
            f[f"events/{k}"] = getattr(e, k).astype(np.int64)
        f["events"].attrs.update(width=e.width, height=e.height)
    files["in.h5"] = tmp_path / "in.h5"
    return files


def test_the_counter_counts(tmp_path: Path, count_opens: Callable[[Path], OpenCounter]) -> None:
    path = tmp_path / "f.bin"
    path.write_bytes(b"abc")
    c = count_opens(path)
    for _ in range(3):
        with open(path, "rb") as f:
            f.read()
    assert c.opens() == 3
    # what dmt22 0.1 did to find a file's format, then read it: three opens
    dmt22.io.write(tmp_path / "e.npy", random_stream(10))
    c = count_opens(tmp_path / "e.npy")
    with open(tmp_path / "e.npy", "rb") as f:
        f.read(64)
    with open(tmp_path / "e.npy", "rb") as f:
        f.read(8)
    np.load(tmp_path / "e.npy")
    assert c.opens() == 3


@pytest.mark.parametrize(
    "name", ["in.npy", "in.aedat", "in.aedat4", "in.npz", "in.csv", "in.raw", "in.h5"]
)
def test_one_open_serves_every_use(
    tmp_path: Path, count_opens: Callable[[Path], OpenCounter], name: str
) -> None:
    if name == "in.h5":
        require("h5py", "dmt22[h5]")
    files = inputs(tmp_path)
    path = files[name]
    whole = dmt22.io.read(path)
    c = count_opens(path)
    with dmt22.io.open(path) as reader:
        assert reader.format == dmt22.io.detect_format(path)
        assert c.opens() == 1 + 1  # the reader's, and detect_format's own
        assert reader.sensor == whole.sensor
        assert reader.chip == dmt22.io.sensor_of(path)[2]
        assert c.opens() == 1  # sensor_of's own: the reader's sensor and chip opened nothing
        read = reader.read()
        assert np.array_equal(read.t, whole.t)
        by_count = list(reader.chunks(chunk_events=1_000))
        by_time = list(reader.chunks(step_us=10_000))
        for chunks in (by_count, by_time):
            assert sum(len(ch) for ch in chunks) == len(whole)
        assert reader.info()["events"] == len(whole)
        with dmt22.io.EventWriter(tmp_path / "out.npz", like=reader) as out:
            for chunk in reader.chunks():
                out.write(chunk)
        assert c.opens() == 0
    assert dmt22.io.read(tmp_path / "out.npz").sensor == whole.sensor
    for wrapper in (dmt22.io.read, dmt22.io.info, dmt22.io.sensor_of, dmt22.io.detect_format):
        wrapper(path)
        assert c.opens() == 1, wrapper
    list(dmt22.io.iter_chunks(path, step_us=5_000))
    assert c.opens() == 1


@pytest.mark.parametrize("name", ["in.npy", "in.aedat", "in.aedat4", "in.raw"])
def test_commands_open_their_input_once(
    tmp_path: Path,
    count_opens: Callable[[Path], OpenCounter],
    capsys: pytest.CaptureFixture[str],
    name: str,
) -> None:
    path = inputs(tmp_path)[name]
    c = count_opens(path)
    assert main(["filter", str(path), "-o", str(tmp_path / "out.npz")]) == 0
    assert c.opens() == 1
    assert main(["filter", str(path), "-o", str(tmp_path / "o.aedat4"), "--chunk-events", "7"]) == 0
    assert c.opens() == 1
    assert main(["info", str(path)]) == 0
    assert c.opens() == 1
    capsys.readouterr()


@pytest.mark.parametrize("name", ["in.npy", "in.aedat", "in.aedat4", "in.raw"])
def test_filter_opens_its_input_once_under_strace(tmp_path: Path, name: str) -> None:
    if shutil.which("strace") is None:
        _unavailable("needs strace (.ci/run installs it)")
    path = inputs(tmp_path)[name]
    strace = ["strace", "-f", "-e", "trace=openat,open"]
    out = str(tmp_path / "o.npz")
    command = [sys.executable, "-m", "dmt22.cli", "filter", str(path), "-o", out]
    for extra in ([], ["--chunk-events", "100"]):
        proc = subprocess.run(
            [*strace, *command, *extra],
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0 and "ptrace" in proc.stderr:
            _unavailable(f"strace cannot trace here: {proc.stderr.strip()[-200:]}")
        assert proc.returncode == 0, proc.stderr[-2000:]
        opens = [line for line in proc.stderr.splitlines() if f'"{path}"' in line]
        assert len(opens) == 1, opens
