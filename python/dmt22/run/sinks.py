"""Sinks: where decisions are published (a file, a UDP socket, an MQTT broker, an MCAP file).

Design notes: docs/design.md, Export and inference; the message and every sink are described in
docs/publishing.md.

A sink never slows classification: its send never waits. A sink whose send cannot wait
(``inline``) sends on the caller's thread as the decision is offered, so no thread of its own
has to wake for it (docs/publishing.md, Measured): UDP (one non-blocking ``sendto``), MQTT
(paho's ``publish`` only queues the message for paho's own network thread), MCAP (into a
buffered file, in small chunks) and a JSON-lines *file* (a write into the page cache). A sink
that can wait (a JSON-lines stream such as a pipe or FIFO whose reader is slow, or a Python
callback) has a thread of its own and a bounded queue: :meth:`Sink.offer` only appends to the
queue and returns, and when the queue is full the oldest decision is dropped and counted
(``dropped``). A send that fails is counted (``failed``) and the sink goes on.
:class:`Publisher` offers each decision to several sinks and says at the end what each
sent, dropped and failed. :func:`dmt22.run.publish.open_sink` makes a sink from a
``--publish`` spec:

- ``jsonl:PATH`` (``jsonl:-`` for stdout): one JSON line per decision, flushed at once.
- ``udp://HOST:PORT``: one JSON datagram per decision.
- ``mqtt://HOST[:PORT]/TOPIC[?qos=0|1]``: :class:`dmt22.run.mqtt.MqttSink` (paho-mqtt).
- ``mcap:PATH``: a ROS 2 recording, :class:`dmt22.run.ros2.McapSink` (mcap).
"""

from __future__ import annotations

import collections
import contextlib
import os
import socket
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, BinaryIO

from dmt22 import _args
from dmt22._atomic import is_stream
from dmt22.errors import Dmt22Error
from dmt22.run.decision import Decision, encode
from dmt22.run.latency import Latencies

#: Decisions a sink holds while its sending is slow (one per 30 ms step: about 8 s).
QUEUE = 256
#: Seconds a closing sink waits for its queue to empty before dropping the rest.
DRAIN_S = 5.0


class Sink:
    """A bounded queue of decisions and the thread that sends them.

    Subclasses implement :meth:`_send` (one decision, in the sink's thread) and may implement
    :meth:`_open` (in the thread, before the first send) and :meth:`_close`. Counts:
    ``offered``, ``sent``, ``dropped`` (the queue was full: the oldest went), ``failed`` (the
    send raised). ``latencies`` counts, per decision sent with a reception time, the seconds from
    the packet's reception to the send (a :class:`dmt22.run.latency.Latencies` histogram, so
    memory stays flat however long the run).
    """

    name = "sink"
    #: Send on the offering thread, no queue or thread (only for a send that can never wait);
    #: a sink may decide it per instance (a JSON-lines file is inline, a pipe is not).
    inline = False

    def __init__(self, *, queue: int = QUEUE) -> None:
        if queue < 1:
            raise Dmt22Error(f"a sink's queue must hold >= 1 decision, got {queue}")
        self._queue: collections.deque[Decision] = collections.deque()
        self._limit = queue
        self._cond = threading.Condition()
        self._closing = False
        self._closed = False
        self.offered = self.sent = self.dropped = self.failed = 0
        self.latencies = Latencies()
        self.error: str | None = None
        self._thread: threading.Thread | None = None
        self._opened = False  # an inline sink: start() opened it

    def start(self) -> Sink:
        """Start the sink's thread (once); return the sink. An inline sink opens here."""
        if self.inline:
            if not self._opened and not self._closing:
                self._opened = True
                try:
                    self._open()
                except Exception as e:  # a sink that cannot open drops everything, counted
                    self.error = f"{type(e).__name__}: {e}"
                    self._closing = True
            return self
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._loop, name=f"dmt22-{self.name}", daemon=True
            )
            self._thread.start()
        return self

    def offer(self, decision: Decision) -> None:
        """Queue a decision without waiting; past the bound the oldest is dropped and counted.

        An inline sink sends it now instead (see the module docs).
        """
        if self.inline:
            if not self._opened:
                self.start()
            self.offered += 1
            if self._closing:
                self.dropped += 1
            else:
                self._deliver(decision)
            return
        with self._cond:
            self.offered += 1
            if self._closing:
                self.dropped += 1
                return
            if len(self._queue) >= self._limit:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append(decision)
            self._cond.notify()

    def _loop(self) -> None:
        try:
            self._open()
        except Exception as e:  # a sink that cannot open drops everything, counted
            self.error = f"{type(e).__name__}: {e}"
            with self._cond:
                self._closing = True
                self.dropped += len(self._queue)
                self._queue.clear()
            return
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if not self._queue:
                    break
                decision = self._queue.popleft()
            self._deliver(decision)

    def _deliver(self, decision: Decision) -> None:
        """Stamp and send one decision; count it sent (with its latency) or failed."""
        message = decision.stamped()
        try:
            self._send(message)
        except Exception as e:  # a dead peer or a full disk: counted, the sink goes on
            self.failed += 1
            self.error = f"{type(e).__name__}: {e}"
            return
        self.sent += 1
        if message.latency_ms is not None:
            self.latencies.add(message.latency_ms / 1e3)

    def _open(self) -> None:
        """Open the sink's connection or file (in its thread)."""

    def _send(self, decision: Decision) -> None:
        raise NotImplementedError

    def _drain(self, deadline: float) -> None:
        """Wait (until the monotonic `deadline`) for what was handed on to finish sending."""

    def _close(self) -> None:
        """Release what :meth:`_open` took (after the thread ended)."""

    def close(self, drain_s: float = DRAIN_S) -> None:
        """Send what is queued (waiting up to `drain_s`), stop the thread and close.

        What is still queued after `drain_s` is dropped and counted.
        """
        with self._cond:
            if self._closed:
                return
            self._closed = self._closing = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(drain_s)
            if self._thread.is_alive():
                with self._cond:
                    self.dropped += len(self._queue)
                    self._queue.clear()
                self._thread.join(drain_s)
        self._drain(time.monotonic() + drain_s)
        self._close()

    def counts(self) -> dict[str, int]:
        """Return what the sink was offered, sent, dropped (queue full) and failed to send."""
        return {
            "offered": self.offered,
            "sent": self.sent,
            "dropped": self.dropped,
            "failed": self.failed,
        }


class JsonlSink(Sink):
    """One JSON line per decision to a file or to stdout (``-``), flushed after each line.

    The file is written as decisions come, so a robot program can follow it (``tail -f``, or a
    FIFO it reads); it is therefore not written atomically. It is truncated when the sink
    opens. A regular file is written inline (one write into the page cache a decision); a
    stream (a FIFO, a pipe or a terminal, stdout included) is written by the sink's own thread,
    which waits for a slow reader while classification does not. As every output
    (docs/robustness.md, One way in, one way out): a symlink at the path is replaced, never
    followed; a FIFO or character device is written to as a stream; a folder, socket or block
    device is refused (``BadFileError``, when the sink is made).
    """

    def __init__(self, path: str, *, queue: int = QUEUE) -> None:
        super().__init__(queue=queue)
        if path != "-":
            require_folder(path)
            self._stream = is_stream(path)  # a folder, socket or block device: refused now
            self.inline = not self._stream
        else:
            self.inline = _regular_fd(sys.stdout)
        self.path = path
        self.name = f"jsonl:{path}"
        self._file: BinaryIO | None = None

    def _open(self) -> None:
        if self.path == "-":
            self._file = sys.stdout.buffer
            return
        flags = os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC
        if not self._stream:  # a file: a link there is replaced (a new one planted: ELOOP)
            with contextlib.suppress(FileNotFoundError):
                if os.path.islink(self.path):
                    os.unlink(self.path)
            flags |= os.O_CREAT | os.O_TRUNC
        # a FIFO: blocks (in this thread) until its reader opens it
        self._file = os.fdopen(os.open(self.path, flags, 0o666), "wb")

    def _send(self, decision: Decision) -> None:
        assert self._file is not None
        self._file.write(encode(decision) + b"\n")
        self._file.flush()

    def _close(self) -> None:
        if self._file is not None and self.path != "-":
            self._file.close()


class UdpSink(Sink):
    """One JSON datagram per decision to ``host:port`` (nothing waits for an answer).

    Inline: each datagram is sent by one non-blocking ``sendto`` on the offering thread (the
    address is resolved at :meth:`start`). A datagram the kernel cannot take at once (its
    buffer full) is counted ``failed``; one a receiver's full buffer drops is not seen, as UDP
    tells the sender nothing.
    """

    inline = True

    def __init__(self, host: str, port: int, *, queue: int = QUEUE) -> None:
        super().__init__(queue=queue)
        self.address = (_args.host(host, "UDP sink host"), port)
        self.name = f"udp://{host}:{port}"
        self._sock: socket.socket | None = None

    def _open(self) -> None:
        info = socket.getaddrinfo(*self.address, type=socket.SOCK_DGRAM)[0]
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._target = info[4]

    def _send(self, decision: Decision) -> None:
        assert self._sock is not None
        self._sock.sendto(encode(decision), self._target)

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()


def _regular_fd(stream: Any) -> bool:
    """Tell whether a text stream writes to a regular file (not a pipe, FIFO or terminal)."""
    try:
        return stat.S_ISREG(os.fstat(stream.fileno()).st_mode)
    except (OSError, ValueError, AttributeError):  # no real descriptor (a test's capture)
        return False


def require_folder(path: str | os.PathLike[str]) -> None:
    """Raise FileNotFoundError now, not in the sink's thread, when `path`'s folder is missing."""
    if "\0" in os.fspath(path):
        raise Dmt22Error(f"{path!r}: a path cannot hold a NUL byte")
    folder = Path(path).parent
    if not folder.is_dir():
        raise FileNotFoundError(f"{path}: no folder {folder} to write into")


class CallbackSink(Sink):
    """Calls ``fn(decision)`` in the sink's own thread (the ``on_decision=`` of the Python API)."""

    def __init__(self, fn: Callable[[Decision], Any], *, queue: int = QUEUE) -> None:
        super().__init__(queue=queue)
        self.fn = fn
        self.name = f"callback:{getattr(fn, '__name__', type(fn).__name__)}"

    def _send(self, decision: Decision) -> None:
        self.fn(decision)


class Publisher:
    """Offers every decision to each of its sinks (started at once); ``close()`` drains them."""

    def __init__(self, sinks: Iterable[Sink]) -> None:
        self.sinks = [s.start() for s in sinks]
        # the inline sinks first: they send at once, the others' threads wake after this call
        self._order = sorted(self.sinks, key=lambda s: not s.inline)

    def publish(self, decision: Decision) -> None:
        """Offer a decision to every sink (never waits)."""
        for s in self._order:
            s.offer(decision)

    def close(self, drain_s: float = DRAIN_S) -> None:
        """Close every sink, each draining its queue for up to `drain_s`."""
        deadline = time.monotonic() + drain_s
        for s in self.sinks:
            s.close(max(0.1, deadline - time.monotonic()))

    def summary(self) -> list[str]:
        """One line per sink: what it sent, dropped and failed (and its last error)."""
        lines = []
        for s in self.sinks:
            c = s.counts()
            extra = "".join(f", {k} {v}" for k, v in c.items() if k not in _BASIC)
            line = (
                f"{s.name}: sent {c['sent']} of {c['offered']}, dropped {c['dropped']}, "
                f"failed {c['failed']}{extra}"
            )
            if s.error:
                line += f" (last error: {s.error})"
            lines.append(line)
        return lines


_BASIC = ("offered", "sent", "dropped", "failed")
