"""An independent AEDAT 2.0 writer for tests: the format written out by hand with struct."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

DAVIS240C = "eu.seebetter.ini.chips.davis.DAVIS240C"


def davis_address(x: int, y: int, on: bool) -> int:
    """The DAVIS240C address layout of data/edat24/README.md."""
    return (y << 22) | (x << 12) | (int(on) << 11)


def write_reference(
    path: Path,
    records: list[tuple[int, int]],
    *,
    chip: str | None = DAVIS240C,
    end_marker: bool = True,
    tail: bytes = b"",
) -> None:
    """Write (address, raw 32-bit timestamp) records after a jAER-style header."""
    lines = ["#!AER-DAT2.0", "# This is a raw AE data file - do not edit"]
    if chip is not None:
        lines.append(f"#AEChip: {chip}")
    if end_marker:
        lines.append("#End Of ASCII Header")
    head = "".join(f"{line}\r\n" for line in lines).encode("ascii")
    body = b"".join(struct.pack(">II", a & 0xFFFFFFFF, t & 0xFFFFFFFF) for a, t in records)
    path.write_bytes(head + body + tail)


def events_to_records(
    x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray
) -> list[tuple[int, int]]:
    return [
        (davis_address(int(a), int(b), bool(c)), int(d))
        for a, b, d, c in zip(x, y, t, p, strict=True)
    ]
