"""Event Stream version 1 and the files of the event_stream package (the neuromorphic-systems
reader and writer of Event Stream 2; a test-only dependency, another tool than faery).

No installable tool reads or writes version 1 (event_stream 1.6.3 refuses it: "the stream uses
an unsupported version"), so version 1 files are built here from the published bit tables of
the format, by an encoder written in this test from those tables, and the same events go
through event_stream as version 2: dmt22's read of the version 1 file must equal
event_stream's read of the version 2 one.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main

from tests.helpers import edat24_path, require

event_stream = require("event_stream", "dmt22[dev]")


def es1(t: np.ndarray, x: np.ndarray, y_es: np.ndarray, flags: np.ndarray, atis: bool) -> bytes:
    """A version 1 file of the events (t in us from 0, y counted from the bottom).

    The tables: DVS events are 3 bytes of 4 bits of time step, 10 of x, 9 of y and the ON bit
    (bit 23); ATIS events 5 bits of time step, 9 of x, 8 of y, a threshold crossing bit (22)
    and the polarity (23). A byte whose time bits are all set is an overflow of 15 us (ATIS:
    31) times its upper bits, 0 being the reset, sent three by three.
    """
    step_bits, x_bits, unit = (5, 9, 31) if atis else (4, 10, 15)
    most = (1 << (8 - step_bits)) - 1  # overflow units one byte holds
    ones = (1 << step_bits) - 1
    out = bytearray(b"Event Stream" + bytes([1, 0, 1 if atis else 0]))
    out += bytes([ones] * 3)  # resets
    previous = 0
    rows = zip(t.tolist(), x.tolist(), y_es.tolist(), flags.tolist(), strict=True)
    for i, (ti, xi, yi, fi) in enumerate(rows):
        dt = ti - previous
        previous = ti
        n, dt = divmod(dt, unit)
        while n:
            k = min(n, most)
            out.append(ones | k << step_bits)
            n -= k
        if i == len(t) // 2:
            out += bytes([ones] * 3)  # resets mid-stream
        word = dt | xi << step_bits | yi << (step_bits + x_bits) | fi << 22
        out += word.to_bytes(3, "little")
    return bytes(out)


#: event_stream's Encoder.write rewrites numpy's shared bool dtype as '<b1' (event_stream
#: 1.6.3), so every bool array made afterwards in the process is saved with that header: it
#: writes in a child process, and the tests' process keeps numpy as it was.
ENCODE = """
import sys
import event_stream
import numpy as np
path, kind, w, h, raw = sys.argv[1:]
dtype = event_stream.dvs_dtype if kind == "dvs" else event_stream.atis_dtype
events = np.fromfile(raw, dtype)
with event_stream.Encoder(path, kind, int(w), int(h)) as enc:
    if len(events):
        enc.write(events)
"""


def write_es2(path: Path, kind: str, w: int, h: int, events: np.ndarray) -> Path:
    raw = path.with_suffix(".raw-events")
    events.tofile(raw)
    args = [sys.executable, "-c", ENCODE, str(path), kind, str(w), str(h), str(raw)]
    subprocess.run(args, check=True)
    return path


def decode_es2(path: Path) -> np.ndarray:
    with event_stream.Decoder(str(path)) as dec:
        chunks = list(dec)
    return np.concatenate(chunks) if chunks else np.zeros(0, event_stream.dvs_dtype)


def test_version_1_dvs_of_a_real_recording_reads_as_event_stream_reads_version_2(
    tmp_path: Path,
) -> None:
    real = dmt22.io.read(edat24_path("pick"))
    t = real.t - real.t[0]
    y_es = real.height - 1 - real.y.astype(np.int64)
    v1 = tmp_path / "pick_v1.es"
    v1.write_bytes(es1(t, real.x, y_es, real.p.astype(np.int64) << 1, atis=False))
    assert dmt22.io.detect_format(v1) == "es"
    with pytest.raises(ValueError, match="Event Stream 1 DVS file stores no sensor size"):
        dmt22.io.read(v1)
    ours = dmt22.io.read(v1, width=240, height=180)
    assert ours.sensor == (240, 180)
    assert dmt22.io.info(v1, width=240, height=180)["chip"] == "Event Stream 1.0 DVS"
    ev = np.zeros(len(real), event_stream.dvs_dtype)
    ev["t"], ev["x"], ev["y"], ev["on"] = t, real.x, y_es, real.p
    theirs = decode_es2(write_es2(tmp_path / "pick_v2.es", "dvs", 240, 180, ev))
    assert np.array_equal(ours.t, theirs["t"].astype(np.int64))
    assert np.array_equal(ours.x, theirs["x"])
    assert np.array_equal(ours.y, 179 - theirs["y"].astype(np.int64))  # y from the top
    assert np.array_equal(ours.p, theirs["on"])
    # and as the recording itself, whole and in chunks across the reader's blocks
    for k in "xyp":
        assert np.array_equal(getattr(ours, k), getattr(real, k)), k
    assert v1.stat().st_size > 2 * (1 << 17)
    chunks = list(dmt22.io.iter_chunks(v1, chunk_events=50_001, width=240, height=180))
    assert np.array_equal(np.concatenate([c.t for c in chunks]), ours.t)
    out = tmp_path / "kept.npz"
    assert main(["filter", str(v1), "--width", "240", "--height", "180", "-o", str(out)]) == 0
    assert dmt22.io.read(out).sensor == (240, 180)


def test_version_1_atis_reads_as_event_stream_reads_version_2(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    n = 30_000
    ev = np.zeros(n, event_stream.atis_dtype)
    ev["t"] = np.sort(rng.integers(0, 5_000_000, n))
    ev["t"][-10:] += 2_000_000  # a long gap: many overflow bytes
    ev["x"] = rng.integers(0, 304, n)
    ev["y"] = rng.integers(0, 240, n)
    ev["exposure"] = rng.random(n) < 0.3
    ev["polarity"] = rng.integers(0, 2, n).astype(bool)
    v1 = tmp_path / "atis_v1.es"
    flags = ev["exposure"].astype(np.int64) | ev["polarity"].astype(np.int64) << 1
    v1.write_bytes(es1(ev["t"].astype(np.int64), ev["x"], ev["y"], flags, atis=True))
    ours = dmt22.io.read(v1)  # the ATIS sensor, 304 x 240, by default
    assert ours.sensor == (304, 240)
    theirs = decode_es2(write_es2(tmp_path / "atis_v2.es", "atis", 304, 240, ev))
    changes = theirs[~theirs["exposure"]]
    assert np.array_equal(ours.t, changes["t"].astype(np.int64))
    assert np.array_equal(ours.x, changes["x"])
    assert np.array_equal(ours.y, 239 - changes["y"].astype(np.int64))
    assert np.array_equal(ours.p, changes["polarity"])
    assert dmt22.io.info(v1)["skipped"] == int(ev["exposure"].sum())
    # the version 2 file event_stream wrote reads the same
    v2 = dmt22.io.read(tmp_path / "atis_v2.es")
    for k in "xytp":
        assert np.array_equal(getattr(v2, k), getattr(ours, k)), k


def test_version_1_kinds_without_pixels_are_refused_by_name(tmp_path: Path) -> None:
    path = tmp_path / "f.es"
    for kind, name in ((2, "asynchronous display"), (3, "color"), (4, "generic"), (5, "liquid")):
        path.write_bytes(b"Event Stream\x01\x00" + bytes([kind]) + b"\x00" * 6)
        with pytest.raises(ValueError, match=f"at byte 14: an Event Stream 1 of {name} events"):
            dmt22.io.read(path)
    path.write_bytes(b"Event Stream\x01\x00\x00")
    assert main(["info", str(path)]) == 1
    assert main(["info", str(path), "--width", "128", "--height", "128"]) == 0


@pytest.mark.parametrize(
    ("kind", "size", "n"),
    [
        ("dvs", (1, 1), 5),  # the smallest sensor
        ("dvs", (1280, 720), 1),  # a single event on a sensor our fixtures do not have
        ("dvs", (346, 260), 0),  # no events at all
        ("dvs", (8192, 3), 2_000),  # the widest sensor dmt22 takes (its limit, 8192)
        ("atis", (640, 480), 20_000),
    ],
)
def test_held_out_event_stream_files_read_as_event_stream_reads_them(
    tmp_path: Path, kind: str, size: tuple[int, int], n: int
) -> None:
    """Files event_stream writes with options our fixtures do not use."""
    rng = np.random.default_rng(n)
    w, h = size
    ev = np.zeros(n, event_stream.dvs_dtype if kind == "dvs" else event_stream.atis_dtype)
    ev["t"] = np.sort(rng.integers(0, 60_000_000, n))  # gaps of seconds: long overflow runs
    ev["x"], ev["y"] = rng.integers(0, w, n), rng.integers(0, h, n)
    if kind == "dvs":
        ev["on"] = rng.integers(0, 2, n).astype(bool)
    else:
        ev["exposure"] = rng.random(n) < 0.5
        ev["polarity"] = rng.integers(0, 2, n).astype(bool)
    path = write_es2(tmp_path / "held_out.es", kind, w, h, ev)
    theirs = decode_es2(path)
    if kind == "atis":
        theirs = theirs[~theirs["exposure"]]
    ours = dmt22.io.read(path)
    assert ours.sensor == size
    assert len(ours) == len(theirs)
    assert np.array_equal(ours.t, theirs["t"].astype(np.int64))
    assert np.array_equal(ours.x, theirs["x"])
    assert np.array_equal(ours.y, h - 1 - theirs["y"].astype(np.int64))
    assert np.array_equal(ours.p, theirs["on" if kind == "dvs" else "polarity"])
