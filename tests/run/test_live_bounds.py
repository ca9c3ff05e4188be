"""Live inputs under hostile senders: the queue is bounded in events, UDP
resynchronises after a forged sequence jump, and UDP listens on 127.0.0.1 by default."""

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


def test_a_forged_sequence_jump_resynchronises() -> None:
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
    # before: every genuine datagram after the forged one dropped as "reordered"
    assert (c["resync"], c["reordered"], c["lost"]) == (2, 0, 0)
    assert len(cols["t"]) == n
    np.testing.assert_array_equal(cols["t"], t)


def test_udp_listens_on_localhost_by_default() -> None:
    src = live.JaerUdpSource(port=0)
    try:
        assert src.address[0] == "127.0.0.1"
        assert set(src.counts()) >= {"overflow", "overflow_events", "resync"}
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
