"""A real MQTT broker for the sink tests: Debian's mosquitto on a free loopback port.

The broker runs with its own config in a test folder (persistence on, so a subscriber's session
outlives a restart) and can be stopped and started again on the same port. A subscriber that
keeps its session across the restart collects what it received.
"""

from __future__ import annotations

import getpass
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from helpers import REQUIRE_ALL


def mosquitto_binary() -> str:
    """The mosquitto executable; fails under DMT22_REQUIRE_ALL, else skips, when it is absent."""
    found = shutil.which("mosquitto") or shutil.which("mosquitto", path="/usr/sbin:/sbin")
    if found is None:
        message = "needs the mosquitto broker (apt-get install mosquitto)"
        if REQUIRE_ALL:
            pytest.fail(message)
        pytest.skip(message)
    return found


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port free on loopback now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def udp_bound(port: int) -> bool:
    """Whether something holds UDP `port` on loopback (our bind then fails)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def wait_for(condition: Any, what: str, limit_s: float = 20.0) -> None:
    """Poll `condition()` every 10 ms until true; fail naming `what` after `limit_s`."""
    deadline = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


class Broker:
    """mosquitto on 127.0.0.1:`port`, persisting its sessions in `folder`."""

    def __init__(self, folder: Path) -> None:
        self.binary = mosquitto_binary()
        self.folder = folder
        self.port = free_port()
        self.config = folder / "mosquitto.conf"
        self.config.write_text(
            f"listener {self.port} 127.0.0.1\n"
            "allow_anonymous true\n"
            # run as whoever runs the tests (as root it would drop to user mosquitto, which
            # cannot write the test's folder)
            f"user {getpass.getuser()}\n"
            "persistence true\n"
            f"persistence_location {folder}/\n"
            f"log_dest file {folder}/mosquitto.log\n"
        )
        self._proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self._proc = subprocess.Popen([self.binary, "-c", str(self.config)])

        def accepting() -> bool:
            assert self._proc is not None
            assert self._proc.poll() is None, "mosquitto exited"
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
            except OSError:
                return False
            return True

        wait_for(accepting, f"mosquitto on port {self.port}")

    def stop(self) -> None:
        if self._proc is not None:
            self._proc.terminate()
            self._proc.wait(10)
            self._proc = None


class Subscriber:
    """A paho client on `topic` (QoS 1) that keeps its session across a broker restart."""

    def __init__(self, port: int, topic: str) -> None:
        import paho.mqtt.client as mqtt

        self.received: list[bytes] = []
        self.connects = 0  # times connected and subscribed
        self._lock = threading.Lock()
        self._client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, client_id="dmt22-test-robot", clean_session=False
        )
        self._client.reconnect_delay_set(min_delay=0.1, max_delay=0.5)  # type: ignore[arg-type]
        self._client.on_connect = lambda c, u, f, r, p: self._connected(topic)
        self._client.on_message = self._message
        self._client.on_subscribe = self._subscribed
        self._client.connect("127.0.0.1", port, keepalive=10)
        self._client.loop_start()
        wait_for(lambda: self.connects >= 1, "the subscriber's subscription")

    def _connected(self, topic: str) -> None:
        self._client.subscribe(topic, qos=1)

    def _subscribed(self, *args: Any) -> None:
        with self._lock:
            self.connects += 1  # connected and subscribed (the broker's SUBACK came)

    def _message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self._lock:
            self.received.append(bytes(msg.payload))

    def close(self) -> None:
        self._client.disconnect()
        self._client.loop_stop()
