"""Live event sources and the live classification loop.

Design notes: docs/design.md, Export and inference; Command line.

Sources yield time-ordered packets of events as they arrive:

- :class:`JaerUdpSource`: jAER's UDP output ("File > Remote > Enable unicast output",
  AEUnicastOutput) with jAER's default options (see :mod:`dmt22._core` / the Rust
  ``io::jaer_udp`` docs: sequence numbers, address first, 4-byte big-endian words, 1 us ticks).
  It listens on 127.0.0.1 unless given another address (``0.0.0.0`` for every interface). A
  thread receives datagrams into a queue bounded in datagrams and in events so the socket is
  always drained; when the classifier falls behind, the oldest datagrams are dropped and
  counted (``overflow``), never blocking the receiver. A datagram whose sequence number is
  more than ``RESYNC_WINDOW`` (4096) off is dropped (``unsynced``) unless the stream agrees
  with it: its first timestamp within 1 s after the last one, or 3 such datagrams in a row
  numbered in order; then the sequence restarts there (``resync``). Whatever its sequence
  number, a datagram that would move the clock by more than ``MAX_JUMP_US`` (1 s: a pause
  forward, or any step back) is held until the datagrams after it confirm the new time (3 in
  a row, each starting within 1 s after the one before), then all are decoded (``jumps``: a
  camera that went quiet and resumed); one that goes on from the old time drops the held
  ones (``unconfirmed``). A datagram with such a jump between two of its own events, the
  first datagram of a run included, is dropped whole (``unconfirmed``): nothing after it can
  confirm the jump inside it; a jump confirmed before any datagram went on from the first one
  is a reset (``resets``: time goes on from the first event). One forged datagram can neither
  make every later datagram look late nor move the clock, numbered in sequence or not, and
  every datagram lands in one count (``held``: those still waiting at the end).
  Every host (``--udp``, ``--dv``, the sources' `host`) is checked by :func:`parse_address` /
  :func:`dmt22._args.host` before a socket is made.
- :class:`DvTcpSource`: a DV network event server (the DV software's TCP output, or
  dv-processing's ``io.NetworkWriter``), AEDAT 4 packets over TCP; sensor size from its header.
  Its queue is bounded in events (`queue_events`, default 4 M, about 52 MB), since a few
  compressed bytes can decode to millions of events; the oldest packets past it are dropped
  and counted (``overflow``, with ``overflow_events``). Every byte received is counted
  (``bytes``: the header, packets decoded, ``skipped`` or ``dropped``, and ``pending``, the
  bytes of a packet not yet whole); a packet of a stream the header does not declare, such as
  a second header (a server that restarted its stream), ends the run with a BadFileError.

:func:`run` feeds a source to a :class:`dmt22.run.infer.ClassifierStream` and reports each change
of label with its time and latency (datagram received -> label decided).
"""

from __future__ import annotations

import collections
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dmt22 import _args, _core
from dmt22.errors import BadEventsError, Dmt22Error
from dmt22.events import Events
from dmt22.run.decision import Decision, Decisions
from dmt22.run.infer import Classifier, Prediction, Stopped
from dmt22.run.latency import Latencies
from dmt22.run.sinks import CallbackSink, Publisher, Sink

#: jAER's default unicast port.
JAER_PORT = 8991
#: A repeated replay's clock: the next time starts this long after the last event (us).
REPEAT_GAP_US = 1_000


def parse_address(text: str, default_host: str, option: str = "address") -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); raises Dmt22Error naming `option` and the bad part.

    The host is checked as :func:`dmt22._args.host` does (text, IDNA-encodable, label and
    name lengths), so a bad one is refused here, not by the resolver as a plain error.
    """
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise Dmt22Error(f"{option}: bad address {text!r:.80}: expected [HOST:]PORT") from None
    if not 0 <= number <= 65535:
        raise Dmt22Error(f"{option}: bad address {text!r:.80}: port {number} is not in 0..65535")
    return _args.host(host or default_host, option), number


class Source(Protocol):
    """A live event source."""

    width: int
    height: int

    def packets(self, timeout_s: float) -> Iterator[tuple[Events, float] | None]:
        """Yield (events, received_at perf_counter s), or None when idle for `timeout_s`."""
        ...

    def counts(self) -> dict[str, int]:
        """Network counts (lost, reordered, ...)."""
        ...

    def close(self) -> None:
        """Stop receiving."""
        ...


#: Default bound of a live queue in events (13 bytes each in memory).
QUEUE_EVENTS = 4_000_000


class _Receiver:
    """A socket drained by a thread into a bounded queue.

    Past `limit` items or `max_events` events the oldest items are dropped and counted
    (``overflow`` items, ``overflow_events`` events), so the thread never waits for the
    consumer and the queue's memory stays bounded whatever the sender sends.
    """

    _decoder: Any
    _sock: socket.socket

    def _start(self, name: str, limit: int, max_events: int, items: list[Any]) -> None:
        if limit < 1 or max_events < 1:
            raise Dmt22Error(f"queue bounds must be >= 1, got {limit} items, {max_events} events")
        self._queue: collections.deque[Any] = collections.deque(items)
        self._sizes: collections.deque[int] = collections.deque(self._events_in(i) for i in items)
        self._queued_events = sum(self._sizes)
        self._limit = limit
        self._max_events = max_events
        self._overflow = 0
        self._overflow_events = 0
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, name=name, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        raise NotImplementedError

    @staticmethod
    def _events_in(item: Any) -> int:
        """Events an item holds (for the bound in events)."""
        raise NotImplementedError

    def _put(self, item: Any) -> None:
        n = self._events_in(item)
        with self._ready:
            while self._queue and (
                len(self._queue) >= self._limit or self._queued_events + n > self._max_events
            ):
                self._queue.popleft()
                dropped = self._sizes.popleft()
                self._queued_events -= dropped
                self._overflow += 1
                self._overflow_events += dropped
            if n > self._max_events:
                # one item larger than the whole bound: dropped itself
                self._overflow += 1
                self._overflow_events += n
                return
            self._queue.append(item)
            self._sizes.append(n)
            self._queued_events += n
            self._ready.notify()

    def _take_all(self) -> list[Any]:
        """Empty the queue (the caller holds ``self._ready``); return its items in order."""
        batch = list(self._queue)
        self._queue.clear()
        self._sizes.clear()
        self._queued_events = 0
        return batch

    def counts(self) -> dict[str, int]:
        """Return the decoder's counts plus ``overflow`` (dropped while the consumer was busy)."""
        c: dict[str, int] = self._decoder.counts()
        c["overflow"] = self._overflow
        c["overflow_events"] = self._overflow_events
        return c

    def close(self) -> None:
        """Stop the receiver thread and close the socket."""
        self._stop.set()
        self._thread.join(1.0)
        self._sock.close()


class JaerUdpSource(_Receiver):
    """Receive jAER UDP datagrams on ``host:port`` (default 127.0.0.1, port 8991).

    Give ``host="0.0.0.0"`` to listen on every interface (datagrams from anyone who can reach
    the port). Parameters: `chip` (the camera's address layout, default DAVIS240C),
    `little_endian` (jAER's "swap bytes" option), `sequence_numbers` (jAER's option, default
    on), `queue` (datagrams held while the classifier is busy) and `queue_events` (events
    held); beyond either the oldest are dropped and counted (``overflow``).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = JAER_PORT,
        *,
        chip: str = "DAVIS240C",
        little_endian: bool = False,
        sequence_numbers: bool = True,
        queue: int = 4096,
        queue_events: int = QUEUE_EVENTS,
    ) -> None:
        host = _args.host(host, "host")
        self._decoder = _core.JaerUdpDecoder(
            chip, sequence_numbers=sequence_numbers, little_endian=little_endian
        )
        self.width, self.height = self._decoder.width, self._decoder.height
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self._sock.bind((host, port))
        self._sock.settimeout(0.05)
        self.address = self._sock.getsockname()
        self._start("dmt22-udp", queue, queue_events, [])

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            self._put((time.perf_counter(), data))

    @staticmethod
    def _events_in(item: Any) -> int:
        return len(item[1]) // 8

    def packets(self, timeout_s: float = 0.5) -> Iterator[tuple[Events, float] | None]:
        """Yield the datagrams received since the last yield as one packet (None: idle)."""
        while not self._stop.is_set():
            with self._ready:
                if not self._queue:
                    self._ready.wait(timeout_s)
                batch = self._take_all()
            if not batch:
                yield None
                continue
            yield Events._from_core(self._decoder.decode([d for _, d in batch])), batch[0][0]


class DvTcpSource(_Receiver):
    """Connect to a DV network event server at ``host:port`` and receive its event stream.

    The sensor size comes from the stream's header (waited for up to `connect_timeout_s`). A
    thread reads and decodes the bytes as they come (the decoder releases the GIL) and queues
    the packets; when the classifier falls behind by more than `queue` packets or
    `queue_events` events, the oldest are dropped and counted (``overflow``,
    ``overflow_events``). The source never writes to the server (the DV server drops a client
    that sends anything).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 7777,
        *,
        queue: int = 4096,
        queue_events: int = QUEUE_EVENTS,
        connect_timeout_s: float = 5.0,
    ) -> None:
        host = _args.host(host, "host")  # before it is in a name the core is given
        self.name = f"dv://{host}:{port}"
        # one feed decodes at most what the queue holds: a few KB that inflate to millions of
        # events are dropped (counted) before they are decoded
        self._decoder = _core.DvStreamDecoder(self.name, max_events=max(1, queue_events))
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as e:
            raise ConnectionError(f"{self.name}: cannot connect ({e})") from None
        pending: list[dict[str, Any]] = []
        deadline = time.monotonic() + connect_timeout_s
        header = None
        while header is None:
            if time.monotonic() > deadline:
                self._sock.close()
                raise TimeoutError(f"{self.name}: no stream header within {connect_timeout_s} s")
            try:
                data = self._sock.recv(1 << 16)
            except TimeoutError:
                continue
            if not data:
                self._sock.close()
                raise ConnectionError(f"{self.name}: the server closed before the stream header")
            out = self._decoder.feed(data)
            if len(out["t"]):
                pending.append(out)
                self._decoder.feed(b"")  # the error of bad bytes after the events, if any
            header = self._decoder.header()
        self.header: dict[str, Any] = header
        self.width, self.height = int(header["width"]), int(header["height"])
        self._sock.settimeout(0.05)
        self._error: Exception | None = None
        self._ended = False
        now = time.perf_counter()
        first = [(now, Events._from_core(c)) for c in pending]
        self._start("dmt22-dv", queue, queue_events, first)

    def _receive(self) -> None:
        try:
            self._receive_until_end()
        finally:
            # whatever stopped the thread, the reader sees the stream end (it never waits on)
            with self._ready:
                self._ended = True
                self._ready.notify()

    def _receive_until_end(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(1 << 20)
            except TimeoutError:
                continue
            except OSError as e:
                if not self._stop.is_set():
                    self._error = e
                break
            now = time.perf_counter()
            if not data:
                break
            try:
                out = self._decoder.feed(data)
                if len(out["t"]):
                    self._put((now, Events._from_core(out)))
                    # a feed that met bad bytes returns the events before them; the error next
                    self._decoder.feed(b"")
            except ValueError as e:
                self._error = e
                break

    @staticmethod
    def _events_in(item: Any) -> int:
        return len(item[1])

    def packets(self, timeout_s: float = 0.5) -> Iterator[tuple[Events, float] | None]:
        """Yield the packets decoded since the last yield as one (None: idle).

        Ends with the connection, raising the error that ended it, if any.
        """
        while True:
            with self._ready:
                if not self._queue and not self._ended:
                    self._ready.wait(timeout_s)
                batch = self._take_all()
                ended = self._ended
            if batch:
                events = batch[0][1] if len(batch) == 1 else _concat([e for _, e in batch])
                yield events, batch[0][0]
            elif ended:
                if self._error is not None:
                    raise Dmt22Error(f"{self.name}: {self._error}")
                return
            else:
                yield None


def _concat(parts: list[Events]) -> Events:
    first = parts[0]
    x, y, t, p = (np.concatenate([getattr(e, k) for e in parts]) for k in ("x", "y", "t", "p"))
    return Events._trusted(x, y, t, p, first.width, first.height)


def replay_udp(
    events: Events,
    host: str,
    port: int,
    *,
    speed: float = 1.0,
    max_events: int = 1000,
    chip: str = "DAVIS240C",
    stop: threading.Event | None = None,
    repeat: int = 1,
) -> int:
    """Send a recording as jAER datagrams to ``host:port``; return the datagrams sent.

    Paced by event time / `speed` (0 = as fast as possible). `repeat`: send it that many times
    end to end, as one stream: each time's clock continues :data:`REPEAT_GAP_US` after the last
    time's last event, and the sequence numbers continue (a receiver sees one long recording;
    each time is encoded as it starts, so memory is that of one).

    jAER's timestamps are 32-bit us counts: times a receiver would unwrap as others (a
    negative time, a pause of 2^31 us or more across a wrap, in any of the `repeat` times)
    raise BadEventsError before the first datagram is sent, as the AEDAT 2.0 writer refuses
    them (the core's one rule, ``jaer_udp_encode``).
    """
    if repeat < 1:
        raise Dmt22Error(f"repeat must be >= 1, got {repeat}")
    if not len(events):
        return 0
    t0 = int(events.t[0])
    period = int(events.t[-1]) - t0 + REPEAT_GAP_US
    first = _core.jaer_udp_encode(events, chip=chip, max_events=max_events, first_seq=1)
    _check_repeats(events, period, repeat, chip)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start = time.perf_counter()
    sent = 0
    try:
        for k in range(repeat):
            ev, grams = events, first
            if k:
                t = events.t + k * period
                ev = Events._trusted(events.x, events.y, t, events.p, events.width, events.height)
                last = int(events.t[-1]) + (k - 1) * period
                grams = _core.jaer_udp_encode(
                    ev, chip=chip, max_events=max_events, first_seq=sent + 1, last_t=last
                )
            for g, t_first in zip(grams, ev.t[::max_events].tolist(), strict=True):
                if stop is not None and stop.is_set():
                    return sent
                if speed > 0:
                    wait = (t_first - t0) / 1e6 / speed - (time.perf_counter() - start)
                    if wait > 0:
                        time.sleep(wait)
                sock.sendto(g, (host, port))
                sent += 1
    finally:
        sock.close()
    return sent


def _check_repeats(events: Events, period: int, repeat: int, chip: str) -> None:
    """Check the times of the later `repeat` times (shifted by `period` us each) as sent.

    First the whole span: the last time plus ``repeat - 1`` shifts must stay in int64
    (BadEventsError otherwise, before any shift is made). Then only a pause of 2^31 us or
    more can read back otherwise there (a shift moves where the
    32-bit counter wraps; the first time's times are checked by encoding them, and the gap
    between two times is :data:`REPEAT_GAP_US`), so each such pause is encoded alone at each
    shift, before anything is sent: BadEventsError from the core's rule.
    """
    if repeat < 2:
        return
    # the whole span first, in Python ints: a shift past int64 would wrap in numpy
    last = int(events.t[-1]) + (repeat - 1) * period
    if last > _args.RANGES["i64"][1]:
        raise BadEventsError(
            f"time {repeat} of {repeat} would end at {last} us (the last time plus "
            f"{repeat - 1} shifts of {period} us), past int64's {_args.RANGES['i64'][1]}: "
            "shift the times (t - t[0]) or repeat fewer times",
            "t",
            len(events) - 1,
        )
    for i in np.flatnonzero(np.diff(events.t) >= 1 << 31).tolist():
        x, y, t, p = (
            events.x[i : i + 2],
            events.y[i : i + 2],
            events.t[i : i + 2],
            events.p[i : i + 2],
        )
        for k in range(1, repeat):
            pair = Events._trusted(x, y, t + k * period, p, events.width, events.height)
            try:
                _core.jaer_udp_encode(pair, chip=chip)
            except BadEventsError as e:
                raise BadEventsError(
                    f"time {k + 1} of {repeat} (shifted by {k * period} us), event {i + 1}: {e}",
                    "t",
                    i + 1,
                ) from None


@dataclass
class LiveSummary:
    """What a live run saw: steps decided, label changes, counts and latencies.

    Its memory stays flat however long the run: `steps` and `label_changes` are counts and
    `latencies` (per packet that decided steps, received -> decided, s) a fixed-size
    histogram. Only a run with ``keep=True`` also keeps every decided step (`predictions`) and
    every change of label (`changes`: start us, label, latency s), which grow with the run.
    """

    steps: int = 0
    label_changes: int = 0
    changes: list[tuple[int, str, float]] = field(default_factory=list)
    events_in: int = 0
    events_kept: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    latencies: Latencies = field(default_factory=Latencies)
    predictions: list[Prediction] = field(default_factory=list)
    sinks: list[Sink] = field(default_factory=list)
    published: list[str] = field(default_factory=list)

    def latency_ms(self, q: float) -> float:
        """Return a percentile (0-100) of the per-packet latency in ms (NaN when none)."""
        return self.latencies.percentile(q) * 1e3


def run(
    classifier: Classifier,
    source: Source,
    *,
    context_steps: int = 100,
    lookahead_steps: int = 5,
    duration_s: float | None = None,
    idle_timeout_s: float | None = None,
    on_change: Callable[[int, str, float], None] | None = None,
    on_packet: Callable[[Events | None, Prediction], None] | None = None,
    publish: Iterable[Sink] = (),
    on_decision: Callable[[Decision], Any] | None = None,
    switch_interval_s: float | None = None,
    keep: bool = False,
) -> LiveSummary:
    """Classify a source's packets as they arrive; return what was seen.

    Runs until the source ends, `duration_s` passes, no packet comes for `idle_timeout_s`, or
    Ctrl-C.

    `on_change(start_us, label, latency_s)` is called for each change of label; the latency is
    from the reception of the oldest datagram of the packet that decided it to the decision.
    `on_packet(packet, prediction)` sees every raw packet with the steps it decided (packet None
    at the end, with the last steps); ``dmt22 live --view`` logs both to the viewer.

    Every decided step is published as a :class:`dmt22.run.decision.Decision` to each sink of
    `publish` (see :mod:`dmt22.run.sinks`) and to `on_decision(decision)`, which runs in a
    thread of its own behind a bounded queue (a slow callback drops decisions, counted, and
    never slows classification). The sinks are closed at the end; the summary's ``published``
    says what each sent and dropped.

    `switch_interval_s`: the interpreter's thread switch interval while it runs (restored at
    the end; None, the default, leaves CPython's 5 ms): how long a thread that wakes (the
    receiver, a sink) may wait for the interpreter lock. Shorter is not faster on a busy
    machine (docs/publishing.md, Measured).

    `keep`: also keep every decided step and change of label in the summary (``predictions``,
    ``changes``; ``dmt22 live -o`` needs them). Off, the run's memory stays flat.
    """
    p = classifier.pipeline
    if (source.width, source.height) != (p.width, p.height):
        raise Dmt22Error(
            f"the source's sensor is {source.width} x {source.height}, the model was trained "
            f"for {p.width} x {p.height}"
        )
    sinks = list(publish)
    if on_decision is not None:
        sinks.append(CallbackSink(on_decision))
    stream = classifier.stream(context_steps, lookahead_steps)
    numbering = Decisions()
    summary = LiveSummary(sinks=sinks)
    last_label: str | None = None
    started = time.perf_counter()
    last_packet = started

    def take(pred: Prediction, received: float | None) -> None:
        nonlocal last_label
        if not len(pred):
            return
        for decision in numbering.of(pred, received):
            publisher.publish(decision)
        decided = time.perf_counter()
        latency = decided - received if received is not None else 0.0
        if received is not None:
            summary.latencies.add(latency)
        if keep:
            summary.predictions.append(pred)
        summary.steps += len(pred)
        for t, name in zip(pred.times.tolist(), pred.names, strict=True):
            if name != last_label:
                summary.label_changes += 1
                if keep:
                    summary.changes.append((t, name, latency))
                if on_change is not None:
                    on_change(t, name, latency)
                last_label = name

    switch = sys.getswitchinterval()
    if switch_interval_s is not None:
        sys.setswitchinterval(min(switch, switch_interval_s))
    publisher = Publisher(sinks)  # the sinks start here: the finally below closes them

    def ended() -> bool:
        """Tell whether the run's deadline has passed (asked inside a long pause too)."""
        return duration_s is not None and time.perf_counter() - started >= duration_s

    stream.stop = ended
    try:
        for item in source.packets(0.1):
            now = time.perf_counter()
            if item is not None:
                try:
                    pred = stream.push(item[0])
                except Stopped:
                    break
                take(pred, item[1])
                if on_packet is not None:
                    on_packet(item[0], pred)
                last_packet = now
            if duration_s is not None and now - started >= duration_s:
                break
            if idle_timeout_s is not None and now - last_packet >= idle_timeout_s:
                break
    except KeyboardInterrupt:
        pass
    finally:
        final = stream.finish()
        take(final, None)
        if on_packet is not None:
            on_packet(None, final)
        summary.events_in, summary.events_kept = stream.events_in, stream.events_kept
        summary.counts = source.counts()
        source.close()
        publisher.close()
        summary.published = publisher.summary()
        sys.setswitchinterval(switch)
    return summary
