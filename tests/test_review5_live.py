"""Regressions of the fifth review of ``dmt22 live``: the DV TCP source and ``--view``.

- A DV server that sends its header and packets twice (borderline 8 of the fourth review):
  the second IOHeader is a BadFileError naming the stream and its offset (before: the second
  copy was neither decoded nor counted). So is any packet of a stream the header does not
  declare; the bytes of a cut-off tail are counted (``pending``).
- Valid framing, hostile flatbuffer contents (a hostile DV server in a thread, the CLI in a
  child under a 2 GiB address-space limit): every case ends in counts or one error line,
  bounded in time and memory, never a panic or a hang.
- ``live --view`` refuses (LimitError) a sensor whose step of images is too large to log,
  before the viewer or the source is opened.
"""

from __future__ import annotations

import socket
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import pytest
from dmt22 import _core
from dmt22.errors import BadFileError
from helpers import run_limited

LIMIT = 2 << 30
ROOT = Path(__file__).resolve().parents[1]

_XML = (
    '<dv version="2.0"><node name="outInfo" path="/outInfo/"><node name="0" path="/outInfo/0/">'
    '<attr key="typeIdentifier" type="string">EVTS</attr><node name="info" path="/outInfo/0/info/">'
    '<attr key="sizeX" type="int">240</attr><attr key="sizeY" type="int">180</attr></node></node>'
    '<node name="3" path="/outInfo/3/"><attr key="typeIdentifier" type="string">FRME</attr>'
    "</node></node></dv>"
)


def header_bytes() -> bytes:
    """A DV stream header: u32 size, IOHeader (no compression, a 240 x 180 event stream 0 and a
    frame stream 3)."""
    fb = struct.pack("<I", 16) + bytes([10, 0, 24, 0, 4, 0, 16, 0, 8, 0, 0, 0])
    fb += struct.pack("<iiIIq", 12, 0, 16, 0, -1)
    xml = _XML.encode()
    fb += struct.pack("<I", len(xml)) + xml + b"\0"
    return struct.pack("<I", len(fb)) + fb


def table(vector: bytes, count: int | None = None, offset: int = 4) -> bytes:
    """An event packet's flatbuffer: root, vtable, table whose field 0 points `offset` bytes on
    to a vector of `count` (default: its own) 16-byte events `vector`."""
    n = len(vector) // 16 if count is None else count
    fb = struct.pack("<I", 12) + bytes([6, 0, 8, 0, 4, 0, 0, 0]) + struct.pack("<i", 8)
    return fb + struct.pack("<I", offset) + struct.pack("<I", n & 0xFFFFFFFF) + vector


def events(*evs: tuple[int, int, int, bool]) -> bytes:
    """16-byte `Event` structs (t us, x, y, polarity)."""
    return b"".join(struct.pack("<qhhB3x", t, x, y, p) for t, x, y, p in evs)


def packet(fb: bytes, stream: int = 0, prefixed: bool = True) -> bytes:
    """A DV network packet: i32 stream id, u32 size, the (size-prefixed) flatbuffer."""
    payload = struct.pack("<I", len(fb)) + fb if prefixed else fb
    return struct.pack("<iI", stream, len(payload)) + payload


GOOD = packet(table(events((1000, 1, 2, True), (1001, 239, 179, False))))

#: Valid framing, hostile contents: name -> the bytes after the header.
HOSTILE: dict[str, bytes] = {
    "vector_past_the_packet": packet(table(events((1, 1, 1, True)), count=1000)),
    "count_2_31": packet(table(events((1, 1, 1, True)), count=1 << 31)),
    "count_2_32_minus_1": packet(table(b"", count=(1 << 32) - 1)),
    "offset_outside": packet(table(events((1, 1, 1, True)), offset=1 << 30)),
    "offset_backwards": packet(table(events((1, 1, 1, True)), offset=(1 << 32) - 8)),
    "root_outside": packet(struct.pack("<I", 1 << 31) + b"\0" * 28),
    "vtable_outside": packet(struct.pack("<Ii", 4, -(1 << 30)) + b"\0" * 24),
    "x_outside": GOOD + packet(table(events((2000, 240, 0, True)))),
    "y_negative": GOOD + packet(table(events((2000, 0, -1, True)))),
    "t_decreasing": GOOD + packet(table(events((999, 0, 0, True)))),
    "t_negative": packet(table(events((-(1 << 62), 0, 0, True), (-(1 << 62) + 5, 1, 1, False)))),
    "t_jump_years": GOOD + packet(table(events((10 * 365 * 86400 * 10**6, 0, 0, True)))),
    "t_near_max": GOOD + packet(table(events(((1 << 63) - 2, 0, 0, True)))),
    "other_stream_type": GOOD + packet(table(events((1, 1, 1, True))), stream=3),
    "undeclared_stream": GOOD + packet(table(events((2000, 1, 1, True))), stream=9),
    "zero_length_event_packet": GOOD + struct.pack("<iI", 0, 0),
    "zero_length_other_packet": GOOD + struct.pack("<iI", 3, 0) + GOOD,
    "unprefixed_table": packet(table(events((5, 1, 1, True))), prefixed=False),
    "many_tiny_packets": struct.pack("<iI", 3, 0) * 200_000 + GOOD,
    "second_header": GOOD + header_bytes() + GOOD,
}


@contextmanager
def serve(payload: bytes) -> Iterator[int]:
    """A DV server on 127.0.0.1 that sends `payload` to its one client and closes; its port."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    srv.settimeout(30)

    def run() -> None:
        try:
            conn, _ = srv.accept()
        except OSError:
            return
        with conn, suppress(OSError):
            conn.sendall(payload)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield srv.getsockname()[1]
    finally:
        thread.join(30)
        srv.close()


def live_cli(port: int, *extra: str) -> str:
    """The code of a child that runs `dmt22 live --dv` against `port` for at most 4 s."""
    argv = ["live", "--dv", f"127.0.0.1:{port}", "--duration", "4", *extra, "builtin:rn-roi"]
    code = (
        "import sys\nfrom dmt22.cli import main\n"
        f"rc = main({argv!r})\nprint('RC', rc)\nsys.exit(rc)\n"
    )
    return code


def run_live(payload: bytes, *extra: str) -> tuple[int, str, str]:
    """Serve `payload`; run `dmt22 live --dv` on it under the 2 GiB limit: rc, stdout, stderr."""
    with serve(payload) as port:
        r = run_limited(live_cli(port, *extra), ROOT, LIMIT, timeout=60)
    return r.returncode, r.stdout, r.stderr


def _one_error_or_counts(rc: int, out: str, err: str) -> None:
    """The run ended in a summary with counts (exit 0) or one error line (exit 1)."""
    assert rc in (0, 1), (rc, out, err)
    assert "Traceback" not in err, err
    assert "panicked" not in err, err
    if rc == 1:
        assert err.startswith("dmt22 live: error: "), err
        assert err.count("\n") == 1, err
    else:
        assert "steps" in out, out
        assert "pending" in out, out


# ---------------------------------------------------------------- the decoder


def _decode(data: bytes, cut: int) -> tuple[list[int], dict[str, int], Exception | None]:
    d = _core.DvStreamDecoder("dv://test")
    t: list[int] = []
    try:
        for k in range(0, len(data), cut):
            t += d.feed(data[k : k + cut])["t"].tolist()
        d.feed(b"")  # the error a feed met after its events
    except ValueError as e:
        return t, d.counts(), e
    return t, d.counts(), None


@pytest.mark.parametrize("cut", [1, 7, 1 << 20])
def test_a_second_header_is_an_error_naming_the_stream_and_offset(cut: int) -> None:
    copy = header_bytes() + GOOD
    t, counts, err = _decode(copy + copy, cut)
    assert isinstance(err, BadFileError), err
    assert "dv://test" in str(err)
    assert "second stream header" in str(err)
    assert err.offset == len(copy)
    assert t == [1000, 1001]
    assert counts["packets"] == 1


def test_every_byte_is_counted() -> None:
    data = header_bytes() + GOOD + packet(table(events((1, 1, 1, True))), stream=3) + GOOD[:-5]
    _t, counts, err = _decode(data, 3)
    assert err is None
    assert counts["bytes"] == len(data)
    assert (counts["packets"], counts["skipped"], counts["pending"]) == (1, 1, len(GOOD) - 5)


def test_an_undeclared_stream_is_an_error() -> None:
    _, _, err = _decode(header_bytes() + GOOD + packet(table(b""), stream=9), 1 << 20)
    assert isinstance(err, BadFileError), err
    assert "stream 9" in str(err), err


# ---------------------------------------------------------------- the CLI against hostile servers


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_dv_contents_end_in_counts_or_one_error(name: str) -> None:
    rc, out, err = run_live(header_bytes() + HOSTILE[name])
    _one_error_or_counts(rc, out, err)
    if name in ("second_header", "undeclared_stream"):
        assert rc == 1, err
        assert "dv://127.0.0.1" in err, err


def test_the_repeated_stream_is_not_silently_half_read() -> None:
    copy = header_bytes() + GOOD
    rc, out, err = run_live(copy + copy)
    assert rc == 1, (rc, out, err)
    assert "second stream header" in err, err


# ---------------------------------------------------------------- live --view


def test_live_view_checks_the_step_of_images_before_it_opens_anything(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from dmt22.errors import LimitError
    from dmt22.view import viewer

    opened: list[str] = []
    monkeypatch.setattr(viewer, "Viewer", lambda *a, **k: opened.append("viewer"))

    class Huge:
        width, height, filters = 30_000, 30_000, None
        step_us, roi_edge, roi_min_events, tbr_bits = 30_000, 2, 50, 8

    with pytest.raises(LimitError, match="images of a 30000 x 30000 sensor") as e:
        viewer.LiveView(Huge(), spawn=False)  # type: ignore[arg-type]
    assert e.value.what == "images of a step"
    assert not opened
    # a 240 x 180 sensor passes the same check
    viewer.check_live_step(240, 180, filters=True)


# ---------------------------------------------------------------- the filter grid's copies

_GRID = """
import numpy as np
from dmt22.errors import LimitError
from dmt22.events import Events
from dmt22.filters.chain import FilterChain

W, H, n = 8192, 8192, 1 << 20
rng = np.random.default_rng(0)
x, y = rng.integers(0, W, n).astype(np.uint16), rng.integers(0, H, n).astype(np.uint16)
ev = Events(x, y, np.arange(n, dtype=np.int64), np.ones(n, bool), W, H)
chain = FilterChain(W, H, subsample=1)  # a 1.07 GB grid: a second one does not fit
try:
    if {threaded}:
        chain.push(ev, threads=2)  # a blank grid for the second piece, and its copy
    else:
        chain.push(ev[:10], threads=1)
        chain.push(ev[10:], threads=1)  # a copy of the grid, to undo a failed call
    print("done")
except LimitError as e:
    print("LimitError", e.what)
"""


@pytest.mark.parametrize("threaded", [True, False])
def test_the_grid_copies_of_a_call_are_fallible(threaded: bool) -> None:
    """Under 2 GiB, the filter grid's blank copy (threaded path) and its saved copy (undo) are
    a LimitError naming the grid when they do not fit (before: an abort, SIGABRT)."""
    r = run_limited(_GRID.format(threaded=threaded), ROOT, LIMIT, timeout=120)
    assert r.returncode == 0, (r.returncode, r.stderr[-500:])
    assert r.stdout.strip() == "LimitError filter grid", r.stdout
