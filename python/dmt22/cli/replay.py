"""Send a recording as jAER UDP datagrams (to try dmt22 live without a camera).

Send a recording to HOST:PORT in jAER's unicast format, paced in real time (or --speed times
faster; 0 = as fast as possible). --repeat N sends it N times end to end as one stream (the
clock and the sequence numbers continue), for a long run from a short recording.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, TextIO

from dmt22 import io
from dmt22.cli.numeric import integer, real
from dmt22.cli.options import add_command
from dmt22.errors import Dmt22Error

#: Most events in one datagram: 8-byte events in a 63000-byte datagram after its sequence number.
_MAX_PER_DATAGRAM = 7874


def add_parser(sub: Any) -> None:
    """Add ``replay`` to the ``dmt22`` subparsers."""
    r = add_command(sub, "replay", __doc__)
    r.add_argument("recording", metavar="RECORDING")
    r.add_argument("--udp", required=True, metavar="[HOST:]PORT", help="where to send")
    r.add_argument(
        "--speed",
        type=real(0.001, 1e6, zero=True),
        default=1.0,
        help="time factor, 0.001 to 10^6, or 0 for as fast as possible (default 1)",
    )
    r.add_argument(
        "--events-per-datagram",
        type=integer(1, _MAX_PER_DATAGRAM),
        default=1000,
        help=f"1 to {_MAX_PER_DATAGRAM} (a 63000-byte datagram; default 1000)",
    )
    r.add_argument(
        "--repeat",
        type=integer(1, 1_000_000),
        default=1,
        metavar="N",
        help="send it N times end to end (default 1)",
    )
    r.set_defaults(run=run)


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Send the recording and print what was sent."""
    from dmt22.run import live

    host, port = live.parse_address(args.udp, "127.0.0.1", "--udp")
    events = io.read(args.recording)
    if not 1 <= args.events_per_datagram <= _MAX_PER_DATAGRAM:
        raise Dmt22Error(
            f"--events-per-datagram must be in 1..{_MAX_PER_DATAGRAM} (a 63000-byte datagram)"
        )
    start = time.perf_counter()
    if args.repeat < 1:
        raise Dmt22Error("--repeat must be >= 1")
    n = live.replay_udp(
        events,
        host,
        port,
        speed=args.speed,
        max_events=args.events_per_datagram,
        repeat=args.repeat,
    )
    out.write(
        f"sent {len(events) * args.repeat:,} events in {n:,} datagrams to {host}:{port} in "
        f"{time.perf_counter() - start:.1f} s\n"
    )
    return 0
