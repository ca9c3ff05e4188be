"""Regressions of the fifth hostile review (network inputs): a forged first jAER datagram,
host names no resolver takes, a sink thread that dies, and ``replay --repeat`` past int64.

As docs/robustness.md promises: one error line (exit 1) for a bad argument, counts that add
up, no traceback from a sink's thread, and nothing sent before a refusal.
"""

from __future__ import annotations

import socket
import struct
from pathlib import Path

import numpy as np
import pytest
from dmt22 import _core, io
from dmt22.errors import BadEventsError, Dmt22Error
from dmt22.events import Events
from dmt22.run import live
from dmt22.run.publish import open_sink
from dmt22.run.sinks import UdpSink
from helpers import one_error_line, require, run_cli, run_limited

# ---------------------------------------------------------------- B9: the first datagram


def _event(x: int, y: int, t: int) -> bytes:
    """One DAVIS240C polarity record (address, timestamp), big-endian."""
    return struct.pack(">II", (y << 22) | (x << 12) | (1 << 11), t & 0xFFFFFFFF)


def _genuine(first_seq: int, n: int, t0: int) -> list[bytes]:
    """`n` datagrams of 100 events 3 us apart, each 300 us after the one before."""
    return [
        struct.pack(">I", first_seq + k)
        + b"".join(_event(10 + i % 100, 10 + i % 80, t0 + k * 300 + i * 3) for i in range(100))
        for k in range(n)
    ]


@pytest.mark.parametrize("numbered", [True, False])
@pytest.mark.parametrize("jump", [(5, 2_160_000_000), (2_160_000_000, 5)])
def test_a_forged_first_datagram_with_a_jump_inside_moves_no_time(
    numbered: bool, jump: tuple[int, int]
) -> None:
    forged = struct.pack(">I", 1) + _event(10, 10, jump[0]) + _event(11, 11, jump[1])
    grams = [forged, *_genuine(2, 200, 300)]
    skip = 0 if numbered else 4
    decoder = _core.JaerUdpDecoder(sequence_numbers=numbered)
    out = decoder.decode([g[skip:] for g in grams])
    c = decoder.counts()
    assert (c["unconfirmed"], c["jumps"], c["wraps"], c["resets"]) == (1, 0, 0, 0), c
    assert (c["datagrams"], c["events"]) == (200, 20_000), c
    # every datagram lands in one count
    dropped = c["unconfirmed"] + c["reordered"] + c["unsynced"] + c["malformed"]
    assert c["datagrams"] + dropped + c["held"] == len(grams), c
    assert c["held"] == 0, c
    assert int(out["t"][0]) == 300
    assert int(out["t"][-1]) < 100_000


@pytest.mark.parametrize(("forged", "t0"), [(2_160_000_000, 300), (5, 600_000_000)])
def test_a_forged_first_event_alone_moves_no_time(forged: int, t0: int) -> None:
    # the genuine stream after it is a confirmed jump over a start nothing went on from: a
    # reset (it was a 32-bit wrap, 36 minutes on, or a 10-minute pause)
    grams = [struct.pack(">I", 1) + _event(10, 10, forged), *_genuine(2, 200, t0)]
    decoder = _core.JaerUdpDecoder()
    t = decoder.decode(grams)["t"]
    c = decoder.counts()
    assert (c["datagrams"], c["jumps"], c["resets"], c["wraps"]) == (201, 1, 1, 0), c
    assert int(t[0]) == forged
    assert int(t[-1]) - forged < 100_000  # the clock did not move


def test_held_datagrams_are_counted() -> None:
    # a pause of 10 minutes, then one datagram: it waits for the next ones to confirm it
    grams = [*_genuine(1, 5, 300), *_genuine(6, 1, 600_000_000)]
    decoder = _core.JaerUdpDecoder()
    decoder.decode(grams)
    c = decoder.counts()
    assert (c["datagrams"], c["held"], c["unconfirmed"]) == (5, 1, 0), c


# ---------------------------------------------------------------- B3, B4: hosts

NOT_UTF8 = b"h\xff\xfe".decode("utf-8", "surrogateescape")  # what argv gives for those bytes
BAD_HOSTS = [NOT_UTF8, "a..b", "a" * 64 + ".x", "x" * 300, "a\x00b"]


@pytest.mark.parametrize("host", BAD_HOSTS)
def test_parse_address_checks_the_host(host: str) -> None:
    with pytest.raises(Dmt22Error, match=r"^--udp: host "):
        live.parse_address(f"{host}:5000", "127.0.0.1", "--udp")


@pytest.mark.parametrize("host", BAD_HOSTS)
@pytest.mark.parametrize("scheme", ["udp", "mqtt"])
def test_publish_specs_with_bad_hosts_are_one_error(host: str, scheme: str) -> None:
    with pytest.raises(Dmt22Error, match=r"^bad sink .*: host "):
        open_sink(f"{scheme}://{host}:1883/t" if scheme == "mqtt" else f"udp://{host}:5000")


def test_sink_and_source_constructors_check_the_host() -> None:
    for make in (
        lambda: UdpSink("a..b", 5000),
        lambda: live.JaerUdpSource("a..b", 0),
        lambda: live.DvTcpSource(NOT_UTF8, 5000),
    ):
        with pytest.raises(Dmt22Error, match="host"):
            make()
    assert live.parse_address("ä.invalid:1", "x") == ("ä.invalid", 1)  # IDNA encodes it
    assert live.parse_address("::1:1", "x") == ("::1", 1)  # an IP address


@pytest.mark.parametrize(
    "args",
    [
        ["replay", "r.npz", "--speed", "0", "--udp", f"{NOT_UTF8}:5000"],
        ["live", "builtin:rn-roi", "--udp", f"{NOT_UTF8}:5000", "--duration", "1"],
        ["live", "builtin:rn-roi", "--dv", f"{NOT_UTF8}:5000", "--duration", "1"],
        ["live", "builtin:rn-roi", "--udp", "a..b:5000", "--duration", "1"],
    ],
)
def test_cli_hosts_that_are_not_names_are_one_line(tmp_path: Path, args: list[str]) -> None:
    z = np.zeros(2, np.uint16)
    io.write(tmp_path / "r.npz", Events(x=z, y=z, t=np.array([0, 1000]), p=np.ones(2, bool)))
    line = one_error_line(run_cli(args, tmp_path), args[0])
    assert ": host " in line


def test_an_mqtt_thread_that_dies_prints_no_traceback(tmp_path: Path) -> None:
    require("paho.mqtt", "mqtt")
    code = """
from dmt22.run.decision import Decision
from dmt22.run.mqtt import MqttSink
sink = MqttSink("localhost", 1, "t")
sink.host = "a..b"  # past the constructor's check: paho's thread dies in the resolver
sink.start()
for i in range(5):
    sink.offer(Decision(i, i * 30_000, "Idle", {"Idle": 1.0}))
sink.close(0.5)
c = sink.counts()
print("COUNTS", c["sent"], c["failed"], sink.error)
"""
    proc = run_limited(code, tmp_path, 2 << 30, 60)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "Exception in thread" not in proc.stderr, proc.stderr
    assert "COUNTS 0 5 ConnectionError: the MQTT client stopped (UnicodeError" in proc.stdout


# ---------------------------------------------------------------- B7: replay --repeat


def test_replay_repeat_past_int64_is_refused_before_sending() -> None:
    top = (1 << 63) - 1 - 100
    z = np.zeros(3, np.uint16)
    events = Events(x=z, y=z, t=np.array([top - 20, top - 10, top]), p=np.ones(3, bool))
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    try:
        with pytest.raises(BadEventsError, match=r"time 3 of 3 would end at .* past int64"):
            live.replay_udp(events, "127.0.0.1", rx.getsockname()[1], speed=0, repeat=3)
        with pytest.raises(BlockingIOError):
            rx.recv(65536)  # nothing was sent
    finally:
        rx.close()
