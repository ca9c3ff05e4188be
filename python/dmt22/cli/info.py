"""Describe an event file.

Print an event file's format, sensor, event count, duration and rate (AEDAT 2.0: also the chip,
header, skipped records and timestamp wraps).
"""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from dmt22 import io
from dmt22.cli.options import add_command, add_read_options, read_options, write_json


def add_parser(sub: Any) -> None:
    """Add ``info`` to the ``dmt22`` subparsers."""
    i = add_command(sub, "info", __doc__)
    i.add_argument("input", metavar="FILE", help="event file")
    i.add_argument("--json", action="store_true", help="print as JSON")
    add_read_options(i)
    i.set_defaults(run=run)


#: What each format's reader skips and counts as ``skipped``, in the format's own terms.
SKIPPED = {
    "aedat2": "records: APS (frame) and IMU samples, external-input events",
    "aedat3": "packets of other types: frames, IMU, special events",
    "aedat4": "packets of other streams: FRME frames, IMUS samples, TRIG triggers",
    "evt": "words: EXT_TRIGGER, OTHERS and CONTINUED",
    "dat": "records",
    "es": "ATIS threshold crossings (exposure measurements)",
}


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Print the file's description."""
    d = io.info(args.input, **read_options(args))
    if args.json:
        return write_json(d, out)
    rows = [
        ("file", d["path"]),
        ("format", f"{d['format']} ({io.FORMATS[d['format']]})"),
        ("sensor", f"{d['sensor'][0]} x {d['sensor'][1]}"),
    ]
    if "chip" in d:
        rows.append(("chip", d["chip"]))
    rows += [
        ("events", f"{d['events']:,}"),
        ("duration", f"{d['duration_us'] / 1e6:.3f} s"),
        ("rate", f"{d['rate_ev_s'] / 1e6:.3f} M events/s"),
        ("size", f"{d['bytes']:,} bytes"),
    ]
    if "topics" in d:
        rows.append(("topic read", d["topic"]))
        rows += [(f"topic {t}", f"{kind}, {n:,} messages") for t, (kind, n) in d["topics"].items()]
    if "skipped" in d:
        rows += [
            ("skipped", f"{d['skipped']:,} {SKIPPED[d['format']]}"),
            ("timestamp wraps", str(d["wraps"])),
        ]
        if d["truncated_bytes"]:
            rows.append(("truncated", f"{d['truncated_bytes']} bytes after the last record"))
    out.write("".join(f"{k:<16} {v}\n" for k, v in rows))
    return 0
