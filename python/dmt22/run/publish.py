"""The ``--publish`` specs: one string names a sink and where it publishes.

Design notes: docs/design.md, Export and inference; docs/publishing.md lists the specs.
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

from dmt22 import _args
from dmt22.errors import Dmt22Error
from dmt22.run.sinks import QUEUE, JsonlSink, Sink, UdpSink


def open_sink(spec: str, *, queue: int = QUEUE) -> Sink:
    """Make a sink from a ``--publish`` spec (see the module docs); Dmt22Error names a bad one."""
    if spec.startswith("jsonl:"):
        path = spec[len("jsonl:") :]
        if not path:
            raise Dmt22Error(f"bad sink {spec!r}: expected jsonl:PATH or jsonl:-")
        return JsonlSink(path, queue=queue)
    if spec.startswith("mcap:"):
        path = spec[len("mcap:") :]
        if not path:
            raise Dmt22Error(f"bad sink {spec!r}: expected mcap:PATH")
        from dmt22.run.ros2 import McapSink

        return McapSink(path, queue=queue)
    try:  # urllib raises plain ValueError for "[::1", a port of 99999 or "abc"
        url = urlsplit(spec)
        port = url.port
    except ValueError as e:
        raise Dmt22Error(f"bad sink {spec!r}: {e}") from None
    if port == 0:
        raise Dmt22Error(f"bad sink {spec!r}: the port must be in 1..65535")
    problem = None if url.hostname is None else _args.host_problem(url.hostname)
    if problem is not None:  # refused here, not by the resolver in the sink's thread
        raise Dmt22Error(f"bad sink {spec!r:.100}: host {url.hostname!r:.80} {problem}")
    if url.scheme == "udp":
        if not url.hostname or port is None or url.path not in ("", "/"):
            raise Dmt22Error(f"bad sink {spec!r}: expected udp://HOST:PORT")
        return UdpSink(url.hostname, port, queue=queue)
    if url.scheme == "mqtt":
        topic = url.path.lstrip("/")
        if not url.hostname or not topic:
            raise Dmt22Error(f"bad sink {spec!r}: expected mqtt://HOST[:PORT]/TOPIC[?qos=0|1]")
        query = parse_qs(url.query)
        qos_text = query.pop("qos", ["0"])[-1]
        if query or qos_text not in ("0", "1"):
            raise Dmt22Error(f"bad sink {spec!r}: the only option is qos=0 or qos=1")
        from dmt22.run.mqtt import MqttSink

        return MqttSink(url.hostname, port or 1883, topic, qos=int(qos_text), queue=queue)
    raise Dmt22Error(
        f"bad sink {spec!r}: expected jsonl:PATH, udp://HOST:PORT, mqtt://HOST[:PORT]/TOPIC "
        "or mcap:PATH"
    )
