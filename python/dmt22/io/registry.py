"""Format registry: the formats dmt22 reads and writes and how each is recognised.

Detection from a file's content (the core sniffs the binary formats, this module the HDF5
signature, npz / npy and CSV), the output format from an extension, and the chip table (from
the core) that names the chip of AEDAT output.
"""

from __future__ import annotations

import os
from pathlib import Path

from dmt22 import _core
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.events import Events
from dmt22.io import csv_header, h5, ros

#: Formats, as ``format`` names: what each is and whether dmt22 writes it.
FORMATS = {
    "aedat2": "jAER AEDAT 2.0 (.aedat)",
    "aedat3": "AEDAT 3.1 (.aedat), read only",
    "aedat4": "AEDAT 4 of the DV software (.aedat4)",
    "evt": "Prophesee RAW EVT 2.0 / 2.1 / 3.0 (.raw), read only",
    "dat": "Prophesee DAT, CD events, versions 1 and 2 (.dat), read only",
    "es": "Event Stream 1.x and 2.x, DVS and ATIS (.es), read only",
    "hdf5": "HDF5 events/x, y, t, p of DSEC, tonic, E-RAFT, or v2e's N x 4 /events (.h5, "
    ".hdf5), read only, needs h5py",
    "npz": "dmt22 npz (.npz)",
    "npy": "EDAT24 npy, int (4, N) rows x, y, t, p (.npy)",
    "ros": "ROS bag of dvs_msgs / prophesee_event_msgs EventArray or event_camera_msgs "
    "EventPacket (evt3, libcaer, libcaer_cmp) (.bag, a ROS 2 bag folder, .mcap, .db3), read "
    "only, needs rosbags",
    "csv": "CSV of events with a t,x,y,p or t,x@W,y@H,p header, or faery's t,x@W,y@H,on (.csv)",
}
#: Formats the Rust core decodes (streamed in bounded memory).
BINARY = ("aedat2", "aedat3", "aedat4", "evt", "dat", "es")
#: Formats read but never written.
READ_ONLY = ("aedat3", "evt", "dat", "es", "hdf5", "ros")
EXTENSIONS = {
    ".aedat": "aedat2",
    ".dat": "aedat2",
    ".aedat4": "aedat4",
    ".raw": "evt",
    ".es": "es",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".npz": "npz",
    ".npy": "npy",
    ".csv": "csv",
    ".bag": "ros",
    ".mcap": "ros",
    ".db3": "ros",
}
#: The chips the core knows: name -> sensor size (width, height) in pixels.
CHIPS: dict[str, tuple[int, int]] = {name: (w, h) for name, (w, h) in _core.CHIPS.items()}
#: Sensor sizes that name a chip for AEDAT 2.0 output.
_CHIPS = {wh: name for name, wh in CHIPS.items()}
#: The first bytes that name a format the core does not read (the core sniffs its own).
MAGIC = (
    (b"PK\x03\x04", "npz"),
    (b"\x93NUMPY", "npy"),
)
#: For an output of each format, the input formats whose chip name it keeps: AEDAT 2.0 needs
#: a jAER chip (AEDAT 2.0's class, AEDAT 3.1's source), AEDAT 4's ``source`` takes any name.
KEEPS_CHIP = {"aedat2": ("aedat2", "aedat3"), "aedat4": ("aedat2", "aedat3", "aedat4")}
BOM = b"\xef\xbb\xbf"  # a UTF-8 byte-order mark, allowed before a CSV header

PathLike = str | os.PathLike[str]


def sniff(file: _core.OpenFile, p: Path) -> str:
    """Return the format name of the open `file` (named `p`) from its content.

    The first bytes decide: the HDF5 signature first, then the core's sniffing of the binary
    formats (the AEDAT magic lines, Prophesee's ``%`` header of RAW EVT or DAT, the Event
    Stream signature; another AEDAT version is refused by name), then the npz / npy magic and
    a CSV header line; the extension only makes the error clearer when nothing matches.
    """
    if h5.has_signature(file.read_at):
        return "hdf5"
    binary = file.sniff()
    if binary is not None:
        return binary
    head = file.read_at(0, 64)
    if head.startswith(ros.MAGIC):
        return "ros"
    for magic, fmt in MAGIC:
        if head.startswith(magic):
            return fmt
    first = head.removeprefix(BOM).split(b"\n", 1)[0].decode("ascii", "replace")
    if csv_header.is_event_header(first):
        return "csv"
    hint = EXTENSIONS.get(p.suffix.lower())
    why = {
        "evt": "a .raw file without the '%' text header of Prophesee RAW",
        "hdf5": "no HDF5 signature",
    }.get(hint or "", f"its extension suggests {hint}" if hint else "")
    raise BadFileError(
        f"{p}: not a format dmt22 reads (it starts with {head[:16]!r}"
        f"{'; ' + why if why else ''}); readable: {', '.join(FORMATS.values())}",
        path=str(p),
        offset=0,
    )


def format_for(path: Path, format: str | None) -> str:
    """Return the format to write `path` as: `format`, else the one of its extension."""
    fmt = format or EXTENSIONS.get(path.suffix.lower())
    if fmt in READ_ONLY:
        raise Dmt22Error(f"{path}: {FORMATS[fmt]}; write aedat2, aedat4, npz, npy or csv")
    if fmt not in FORMATS:
        raise Dmt22Error(
            f"{path}: cannot tell the format to write from {path.suffix!r}; give format= one "
            f"of {', '.join(FORMATS)} (extensions {', '.join(EXTENSIONS)})"
        )
    return fmt


def chip_for(events: Events, chip: str | None) -> str:
    """Return the chip to write AEDAT 2.0 as: `chip`, else the one of the sensor size."""
    if chip is not None:
        return chip
    try:
        return _CHIPS[events.sensor]
    except KeyError:
        raise Dmt22Error(
            f"no jAER chip has a {events.width} x {events.height} sensor; give chip= "
            f"({', '.join(CHIPS)}) to write AEDAT 2.0"
        ) from None


def source_for(events: Events, chip: str | None) -> str:
    """Return the AEDAT 4 ``source`` name: `chip`, the chip of the sensor size, or its size."""
    return chip or _CHIPS.get(events.sensor, f"dmt22 {events.width}x{events.height}")
