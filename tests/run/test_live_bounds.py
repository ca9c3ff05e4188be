"""Live inputs under hostile senders and long pauses: the queue is bounded in events, UDP drops
a forged sequence jump (a resync needs the stream's agreement), UDP listens on 127.0.0.1 by
default, and a live classifier crosses a 10-minute pause in the memory it needs without it."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from dmt22 import _core
from dmt22.events import Events
from dmt22.run import live
from helpers import socketless_queue


def test_the_queue_is_bounded_in_events_and_counts_what_it_drops() -> None:
    q = socketless_queue(limit=1000, max_events=100)
    for k in range(10):
        q._put((k, 30))  # 300 events offered, 100 may wait
    with q._ready:
        held = q._take_all()
    assert [n for _, n in held] == [30, 30, 30]
    c = q.counts()
    assert (c["overflow"], c["overflow_events"]) == (7, 210)
    assert sum(n for _, n in held) + c["overflow_events"] == 300  # counts add up
    # one item larger than the whole bound is dropped itself, and counted
    q._put((0, 101))
    assert q.counts()["overflow_events"] == 311
    with q._ready:
        assert q._take_all() == []
    q.close()


def test_the_queue_bound_in_items_still_holds() -> None:
    q = socketless_queue(limit=2, max_events=10**9)
    for k in range(5):
        q._put((k, 1))
    with q._ready:
        assert [k for k, _ in q._take_all()] == [3, 4]
    assert q.counts()["overflow"] == 3
    q.close()


def test_queue_bounds_must_be_positive() -> None:
    with pytest.raises(ValueError, match="queue bounds"):
        socketless_queue(limit=0, max_events=5)


def test_a_forged_sequence_jump_is_dropped() -> None:
    n = 500
    x = (np.arange(n) % 240).astype(np.uint16)
    y = np.zeros(n, np.uint16)
    t = np.arange(n, dtype=np.int64) * 10
    p = np.ones(n, bool)
    grams = list(_core.jaer_udp_encode(Events(x, y, t, p), max_events=100, first_seq=1))
    forged = struct.pack(">I", 1 << 30)  # a sequence number 2^30 ahead, no events
    d = _core.JaerUdpDecoder()
    cols = d.decode([grams[0], forged, *grams[1:]])
    c = d.counts()
    # before: every genuine datagram after the forged one dropped as "reordered", and then a
    # resync there and back; now the forged one alone is dropped, the stream moves on
    assert (c["resync"], c["unsynced"], c["reordered"], c["lost"]) == (0, 1, 0, 0)
    assert len(cols["t"]) == n
    np.testing.assert_array_equal(cols["t"], t)


def test_udp_listens_on_localhost_by_default() -> None:
    src = live.JaerUdpSource(port=0)
    try:
        assert src.address[0] == "127.0.0.1"
        assert set(src.counts()) >= {"overflow", "overflow_events", "resync", "unsynced"}
    finally:
        src.close()


def test_udp_source_drops_past_its_event_bound() -> None:
    src = live.JaerUdpSource(port=0, queue_events=150)
    try:
        n = 400
        x = (np.arange(n) % 240).astype(np.uint16)
        grams = _core.jaer_udp_encode(
            Events(x, np.zeros(n, np.uint16), np.arange(n, dtype=np.int64), np.ones(n, bool)),
            max_events=100,
        )
        # put directly: the receiver thread sees no datagram on its socket meanwhile
        for g in grams:
            src._put((0.0, bytes(g)))
        with src._ready:
            held = src._take_all()
        c = src.counts()
        assert sum((len(g) - 4) // 8 for _, g in held) <= 150
        assert c["overflow"] == len(grams) - len(held)
    finally:
        src.close()


# A live classifier over TBR frames of a 64 x 48 sensor (a stub network: zero logits; a small
# sensor and context keep it fast), fed 2 s of events, a pause of `pause_s`, 2 s more, as one
# packet or as 30 ms packets; prints its peak RSS (kB) and the steps it decided.
_PAUSE_SCRIPT = r"""
import resource, sys
import numpy as np
from dmt22.events import Events
from dmt22.features.pipeline import Pipeline
from dmt22.labels import CLASSES
from dmt22.run.infer import Classifier

pause_s, packets = float(sys.argv[1]), sys.argv[2] == "packets"
class Session:
    def run(self, names, feeds):
        x = feeds["features"]
        return [np.zeros((x.shape[0], x.shape[1], len(CLASSES)), np.float32)]
clf = object.__new__(Classifier)
clf.pipeline = Pipeline(kind="tbr", width=64, height=48, filters=None, mean=(0.0,), std=(1.0,))
clf.classes, clf._sess = CLASSES, Session()
rng = np.random.default_rng(0)
n = 40_000
t = np.sort(rng.integers(0, 2_000_000, n))
t = np.concatenate([t, t + 2_000_000 + int(pause_s * 1e6)]).astype(np.int64)
x, y = rng.integers(0, 64, 2 * n), rng.integers(0, 48, 2 * n)
ev = Events(x.astype(np.uint16), y.astype(np.uint16), t, rng.integers(0, 2, 2 * n) > 0, 64, 48)
stream = clf.stream(context_steps=10, lookahead_steps=2)
steps = 0
if packets:
    edges = np.searchsorted(ev.t, np.arange(ev.t[0], ev.t[-1] + 30_000, 30_000))
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            steps += len(stream.push(ev[a:b]))
else:
    steps += len(stream.push(ev))
steps += len(stream.finish())
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, steps)
"""


def _peak_kb(pause_s: float, how: str) -> tuple[int, int]:
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    r = subprocess.run(
        [sys.executable, "-c", _PAUSE_SCRIPT, str(pause_s), how],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=limit,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    kb, steps = r.stdout.split()
    return int(kb), int(steps)


@pytest.mark.parametrize("how", ["one", "packets"])
def test_a_10_minute_pause_costs_no_memory_in_a_live_classifier(how: str) -> None:
    # before: the pause's 20,000 TBR steps were made at once (61 MB of frames, 245 MB as
    # float32, and copies of both: ~0.6 GB more than without the pause; on a 240 x 180 sensor a
    # MemoryError under the 2 GiB address-space limit)
    base_kb, base_steps = _peak_kb(0.0, how)
    gap_kb, gap_steps = _peak_kb(600.0, how)
    assert gap_steps == base_steps + 20_000
    assert gap_kb < base_kb + 64 * 1024, (base_kb, gap_kb)


def test_a_stream_asked_to_stop_ends_inside_a_pause_and_a_pause_past_the_limit_is_refused() -> None:
    """A live run's deadline is honoured while a pause is crossed (it was asked only between
    packets: 50 datagrams 36 minutes apart kept `dmt22 live --duration 5` busy for minutes);
    a pause of more than MAX_PAUSE_STEPS steps is a LimitError before its first step."""
    from dmt22.errors import LimitError
    from dmt22.run.infer import GAP_STEPS, MAX_PAUSE_STEPS, Classifier, Stopped

    def one(t: int) -> Events:
        return Events(
            np.array([1], np.uint16),
            np.array([1], np.uint16),
            np.array([t]),
            np.array([True]),
            240,
            180,
        )

    clf = Classifier("builtin:rn-roi")
    stream = clf.stream()
    stream.push(one(0))
    asked = []
    stream.stop = lambda: asked.append(1) is None and len(asked) >= 3
    with pytest.raises(Stopped):
        stream.push(one(1000 * GAP_STEPS * clf.pipeline.step_us))
    assert len(asked) == 3  # asked between advances, the third said stop
    stream.stop = None
    far = stream._clock + (MAX_PAUSE_STEPS + 2) * clf.pipeline.step_us
    with pytest.raises(LimitError, match="pause"):
        stream.push(one(far))
