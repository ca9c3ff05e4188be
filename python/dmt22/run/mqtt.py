"""The MQTT sink: each decision as one JSON message on a topic of an MQTT broker (paho-mqtt).

Design notes: docs/design.md, Export and inference; docs/publishing.md says what is counted.

paho's network thread connects, and after a broker restart or a dropped connection reconnects
on its own (waiting 0.1 s, doubling to 2 s). QoS 0: a decision published while the connection
is down is dropped at once and counted ``refused``; one handed to the connected client
counts as sent once paho has written it to the socket (QoS 0 has no acknowledgement: one lost
on the wire is not seen). paho holds up to `queue` written-to-be ones (a broker that stops
reading, the socket's buffers full); more are refused, and those it never wrote (lost with
the connection, or still held at the end) are counted ``unwritten``. QoS 1: a
decision counts as sent when the broker acknowledges it (PUBACK); paho holds up to `queue`
unacknowledged ones across a reconnect and sends them again; more are dropped and counted
``refused`` (as are those paho refuses while connected, coming faster than the broker
acknowledges), and those never acknowledged by the end are counted ``unacked``. A host
name the resolver cannot take is refused when the sink is made; should paho's thread still
end on an error, every later decision is refused with its cause (no traceback).
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Any

from dmt22 import _args
from dmt22.errors import Dmt22Error
from dmt22.run.decision import Decision, encode
from dmt22.run.sinks import QUEUE, Sink


class MqttSink(Sink):
    """Publish decisions to `topic` on the broker at ``host:port`` with QoS `qos` (0 or 1).

    Inline (:mod:`dmt22.run.sinks`): ``publish`` hands each message to paho without waiting and
    paho's network thread writes it; the first connection is waited for (up to 2 s) when the
    sink starts, before the first decision.
    """

    inline = True

    def __init__(
        self, host: str, port: int, topic: str, *, qos: int = 0, queue: int = QUEUE
    ) -> None:
        try:
            import paho.mqtt.client as mqtt
        except ImportError:
            raise ImportError("the MQTT sink needs paho-mqtt: pip install 'dmt22[mqtt]'") from None
        if qos not in (0, 1):
            raise Dmt22Error(f"MQTT QoS must be 0 or 1, got {qos}")
        super().__init__(queue=queue)
        host = _args.host(host, "MQTT broker host")  # a bad one would kill paho's thread
        self.host, self.port, self.topic, self.qos = host, port, topic, qos
        self.name = f"mqtt://{host}:{port}/{topic}"
        self._mqtt = mqtt
        self._client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2,  # type: ignore[attr-defined]
            clean_session=True,
        )
        self._client.reconnect_delay_set(min_delay=0.1, max_delay=2)  # type: ignore[arg-type]
        self._client.max_queued_messages_set(queue)
        self._client.on_connect = self._connected
        self._client.on_disconnect = self._disconnected
        self._client.on_publish = self._published
        self._lock = threading.Lock()
        self._handed = 0  # QoS 1: published (each PUBACK is for one of ours)
        self._acked = 0
        self.connects = 0
        self.disconnects = 0
        self.refused = 0  # dropped: not connected, or paho's queue of unacknowledged ones full
        self.unacked = 0  # QoS 1: never acknowledged by the end
        self.unwritten = 0  # QoS 0: handed to paho, never written (lost with the connection)
        self._held: collections.deque[Any] = collections.deque()  # QoS 0: paho's, unwritten
        self._up = threading.Event()
        self.stopped: str | None = None  # why paho's network thread ended, if it did

    def _connected(self, client: Any, userdata: Any, flags: Any, reason: Any, props: Any) -> None:
        if not reason.is_failure:
            self.connects += 1
            self._up.set()

    def _disconnected(
        self, client: Any, userdata: Any, flags: Any, reason: Any, props: Any
    ) -> None:
        self.disconnects += 1
        self._up.clear()

    def _published(self, client: Any, userdata: Any, mid: int, reason: Any, props: Any) -> None:
        # paho's thread, holding paho's own lock: take no lock that is held around publish()
        if self.qos == 1:
            with self._lock:
                self._acked += 1

    def _open(self) -> None:
        self._guard_thread()
        self._client.connect_async(self.host, self.port, keepalive=10)
        self._client.loop_start()
        self._up.wait(2.0)  # the first decisions need not be lost to a slow first connect

    def _guard_thread(self) -> None:
        """Catch what ends paho's network thread (its reconnect loop catches only OSError).

        No traceback is printed: the cause is kept, and every later send is refused with it,
        so it is counted and shown in the summary's last error.
        """
        main = getattr(self._client, "_thread_main", None)
        if main is None:  # a paho without it: nothing to guard
            return

        def guarded() -> None:
            try:
                main()
            except Exception as e:
                self.stopped = f"{type(e).__name__}: {e}"
                self._up.clear()

        self._client._thread_main = guarded  # type: ignore[method-assign]

    def _reap(self) -> None:
        """QoS 0: forget the messages paho wrote; count those it gave up (connection lost)."""
        held = self._held
        while held:
            if held[0].rc != self._mqtt.MQTT_ERR_SUCCESS:  # given up: the connection was lost
                held.popleft()
                self.unwritten += 1
            elif held[0].is_published():  # written to the socket
                held.popleft()
            else:
                break

    def _send(self, decision: Decision) -> None:
        if self.stopped is not None:
            self.refused += 1
            raise ConnectionError(f"the MQTT client stopped ({self.stopped})")
        if self.qos == 0:
            if not self._up.is_set():
                self.refused += 1
                raise ConnectionError("not connected to the broker")
            self._reap()
            if len(self._held) >= self._limit:
                self.refused += 1
                raise ConnectionError(
                    f"{len(self._held)} messages wait to be written (the broker is not reading)"
                )
        if self.qos == 1:
            with self._lock:  # before publish(): its PUBACK may come before publish() returns
                self._handed += 1
        info = self._client.publish(self.topic, encode(decision), qos=self.qos)
        if self.qos == 1:
            if info.rc in (
                self._mqtt.MQTT_ERR_SUCCESS,
                self._mqtt.MQTT_ERR_NO_CONN,  # held by paho, sent again on reconnect
            ):
                return
            with self._lock:
                self._handed -= 1
        if info.rc != self._mqtt.MQTT_ERR_SUCCESS:
            self.refused += 1
            raise ConnectionError(self._mqtt.error_string(info.rc))
        if self.qos == 0:
            self._held.append(info)

    def _pending(self) -> int:
        """QoS 1: decisions handed to paho and not yet acknowledged."""
        with self._lock:
            return self._handed - self._acked

    def _drain(self, deadline: float) -> None:
        # sent counts acknowledgements (QoS 1) or writes (QoS 0): wait (bounded) for the last
        deadline = min(deadline, time.monotonic() + 2.0)
        while (self._pending() or self._unreaped()) and time.monotonic() < deadline:
            time.sleep(0.01)

    def _unreaped(self) -> int:
        """QoS 0: messages paho holds unwritten."""
        self._reap()
        return len(self._held)

    def _close(self) -> None:
        self._client.disconnect()
        self._client.loop_stop()
        if self.qos == 1:
            self.unacked = self._pending()
        else:
            self._reap()
            self.unwritten += len(self._held)
            self._held.clear()

    def counts(self) -> dict[str, int]:
        """Return the sink's counts (QoS 1: ``sent`` = acknowledged) and the connection's."""
        c = super().counts()
        if self.qos == 1:
            # the base class counted a hand-over to paho as sent; a send is an acknowledgement
            c["sent"] = self._acked
            c["failed"] += self.unacked
        else:
            # the base class counted a hand-over to paho as sent; a send is a write
            c["sent"] -= self.unwritten
            c["failed"] += self.unwritten
        c.update(
            connects=self.connects,
            disconnects=self.disconnects,
            refused=self.refused,
            unacked=self.unacked,
            unwritten=self.unwritten,
        )
        return c
