"""ROS bags of event camera messages, read with rosbags (pure Python; ``pip install 'dmt22[ros]'``).

A ROS 1 ``.bag``, a ROS 2 bag folder (``metadata.yaml`` and its ``.db3`` or ``.mcap`` files),
or a lone ROS 2 ``.db3`` / ``.mcap`` file. Messages read: ``dvs_msgs/EventArray`` (rpg_dvs_ros,
ROS 1 and ROS 2) and ``prophesee_event_msgs/EventArray`` (prophesee_ros_wrapper): a header,
the sensor ``height`` and ``width``, and ``events[]`` of ``x``, ``y``, ``ts`` (a ROS time) and
``polarity``. Event times become microseconds (``sec * 10**6 + nanosec // 1000``, the sensor
clock the drivers stamp them with); the sensor is the messages' ``width`` x ``height``
(``width=``/``height=`` replace it). The topic is the one ``topic=`` names, else the only event
topic of the bag.

``event_camera_msgs/EventPacket`` (the ros-event-camera drivers) with encoding ``evt3``
(metavision_driver): each packet's ``events`` bytes are raw EVT 3.0 words, one stream across
packets (the decoder's state, time high part, y and base x, carries from packet to packet;
``time_base`` is undefined for evt3, the sensor time is in the words). They are decoded by the
core's EVT 3.0 reader, the packets' bytes spooled to a temporary RAW file. Encoding ``libcaer``
(libcaer_driver): 8-byte libcaer polarity events whose timestamps are the low 31 bits of the
sensor time, ``time_base`` (ns) giving the rest, decoded by the core
(``dmt22_core::io::libcaer``) one message at a time. Encoding ``libcaer_cmp`` (libcaer_driver's
compressed form, its default): 16-bit words of time offsets (us, from ``time_base``, starting
at 0 in each packet), x, y and 8-pixel column vectors, decoded by the core
(``dmt22_core::io::libcaer_cmp``) one message at a time with x, the vector base y and
polarity carried from message to message.

Reading streams: one message (or one block of the spooled EVT 3.0 data) is in memory at a
time, cut into chunks by the core's one rule (:func:`rechunk`). EventArray messages are read
from their bytes with numpy (:func:`ros1_array`, :func:`ros2_array`: little-endian CDR); ROS 2
ones in big-endian CDR through rosbags' deserializer (one Python object per event: much
slower).

The message definitions are written here from the packages' public ``.msg`` files and
registered in rosbags' typestores, so no ROS install is needed. rosbags opens the bag by its
path (it reads ROS 2 folders of several files), so unlike the other formats a bag is not read
through the descriptor :func:`dmt22.io.open` holds.
"""

from __future__ import annotations

import contextlib
import functools
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from dmt22 import _core
from dmt22._paths import inside, open_input, read_input
from dmt22.errors import BadFileError, Dmt22Error, LimitError, prefixed
from dmt22.events import Events

#: The first bytes of a ROS 1 bag, an MCAP file and an SQLite (ROS 2 .db3) file.
MAGIC = (b"#ROSBAG V2.0\n", b"\x89MCAP0\r\n", b"SQLite format 3\x00")

_EVENT = "uint16 x\nuint16 y\ntime ts\nbool polarity\n"
_ARRAY = "std_msgs/Header header\nuint32 height\nuint32 width\n{pkg}/Event[] events\n"
_PACKET = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nuint64 seq\nuint64 time_base\n"
    "string encoding\nbool is_bigendian\nuint8[] events\n"
)
#: The message definitions (ROS 1 ``.msg`` syntax; rosbags reads them for ROS 2 too).
DEFINITIONS = {
    "dvs_msgs/msg/Event": _EVENT,
    "dvs_msgs/msg/EventArray": _ARRAY.format(pkg="dvs_msgs"),
    "prophesee_event_msgs/msg/Event": _EVENT,
    "prophesee_event_msgs/msg/EventArray": _ARRAY.format(pkg="prophesee_event_msgs"),
    "event_camera_msgs/msg/EventPacket": _PACKET,
}
#: Largest ``metadata.yaml`` of a ROS 2 bag folder read (bytes; a few KB for a few topics).
MAX_METADATA_BYTES = 16 << 20
#: The message type of event packets (encoded events).
PACKET = "event_camera_msgs/msg/EventPacket"
#: The message types of events dmt22 reads.
ARRAYS = ("dvs_msgs/msg/EventArray", "prophesee_event_msgs/msg/EventArray", PACKET)
#: The encodings of EventPacket dmt22 decodes.
ENCODINGS = ("evt3", "libcaer", "libcaer_cmp")
#: Event message types recognised but not read.
REFUSED: dict[str, str] = {}


def _rosbags() -> Any:
    try:
        import rosbags.highlevel
        import rosbags.typesys
    except ImportError:
        raise ModuleNotFoundError(
            "reading ROS bags needs rosbags: pip install 'dmt22[ros]'"
        ) from None
    return rosbags


@functools.cache
def typestore(store: str = "ros2_humble") -> Any:
    """Return rosbags' typestore `store` with the event message types registered."""
    rb = _rosbags()
    ts = rb.typesys.get_typestore(rb.typesys.Stores(store))
    types: dict[str, Any] = {}
    for name, text in DEFINITIONS.items():
        types.update(rb.typesys.get_types_from_msg(text, name))
    ts.register(types)
    return ts


def _normal(msgtype: str) -> str:
    """``dvs_msgs/EventArray`` (ROS 1) and ``dvs_msgs/msg/EventArray`` (ROS 2) alike."""
    pkg, _, name = msgtype.partition("/")
    return f"{pkg}/msg/{name.rpartition('/')[2]}"


def is_array(msgtype: str) -> bool:
    """Return True for a message type of event arrays dmt22 reads (ROS 1 or ROS 2 name)."""
    return _normal(msgtype) in ARRAYS


def is_bag_folder(path: Path) -> bool:
    """Return True when `path` is a ROS 2 bag folder (a folder with a ``metadata.yaml``)."""
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _storage_names(folder: Path) -> list[str]:
    """Return the storage files the ``metadata.yaml`` of the ROS 2 bag `folder` names.

    As rosbags takes them: the last component of each of ``relative_file_paths``, in `folder`.
    The YAML is read through the one way in (a regular file, at most MAX_METADATA_BYTES);
    what does not have that shape gives no names, left to rosbags to refuse.
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    text = read_input(folder / "metadata.yaml", MAX_METADATA_BYTES)
    try:
        info = YAML(typ="safe").load(text.decode("utf-8"))
    except (YAMLError, UnicodeDecodeError, RecursionError):
        return []
    bag = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    names = bag.get("relative_file_paths") if isinstance(bag, dict) else None
    if not isinstance(names, list):
        return []
    return [PurePath(n).name for n in names if isinstance(n, str)]


def check_files(path: Path) -> None:
    """Refuse (BadFileError) a bag `path` of which rosbags would open what is no regular file.

    Call it before rosbags opens the bag: it opens files by name, so a FIFO among them would
    make it wait forever. The lone file, or each storage file a ROS 2 bag folder's metadata
    names (which must lie inside the folder), is opened and checked as
    :func:`dmt22._paths.open_input` checks any input. A missing file is left to rosbags, which
    names it.
    """
    files = [path]
    if path.is_dir():
        try:
            names = _storage_names(path)
        except FileNotFoundError:  # no metadata.yaml: not a bag folder, as rosbags says
            return
        files = [inside(path, name) for name in names]
    for f in files:
        with contextlib.suppress(FileNotFoundError):
            open_input(f).close()


class Bag:
    """An open bag: its topics, the event topic chosen and its messages as events.

    Use as a context manager. `topic` picks the event topic (default: the only one).
    """

    def __init__(self, path: Path, topic: str | None = None) -> None:
        rb = _rosbags()
        self.path = path
        check_files(path)
        try:
            self._reader = rb.highlevel.AnyReader([path], default_typestore=typestore())
            self._reader.open()
        except Exception as e:  # rosbags' errors: not a bag, a bag of an unknown version...
            raise BadFileError(f"{path}: not a readable ROS bag ({e})", path=str(path)) from None
        #: topic -> (message type, message count), every topic of the bag.
        self.topics = {c.topic: (c.msgtype, c.msgcount) for c in self._reader.connections}
        events = {t: v for t, v in self.topics.items() if _normal(v[0]) in ARRAYS}
        refused = {t: v for t, v in self.topics.items() if _normal(v[0]) in REFUSED}
        shown = ", ".join(f"{t} ({v[0]})" for t, v in self.topics.items()) or "none"
        if topic is None:
            if len(events) != 1:
                if not events and refused:
                    t, (kind, _) = next(iter(refused.items()))
                    self.close()
                    raise BadFileError(
                        f"{path}: topic {t} holds {kind}: {REFUSED[_normal(kind)]}", path=str(path)
                    )
                self.close()
                many = f"{len(events)} topics of event arrays; give topic=" if events else ""
                raise BadFileError(
                    f"{path}: {many or 'no topic of event arrays'} (dvs_msgs or "
                    f"prophesee_event_msgs EventArray, event_camera_msgs EventPacket); the "
                    f"topics are: {shown}",
                    path=str(path),
                )
            topic = next(iter(events))
        elif topic not in self.topics:
            self.close()
            raise BadFileError(f"{path}: no topic {topic}; the topics are: {shown}", path=str(path))
        elif topic not in events:
            kind = self.topics[topic][0]
            self.close()
            why = REFUSED.get(_normal(kind), "not an event array dmt22 reads")
            raise BadFileError(f"{path}: topic {topic} holds {kind}: {why}", path=str(path))
        self.topic = topic
        self._connections = [c for c in self._reader.connections if c.topic == topic]
        #: True for a topic of encoded event packets (``event_camera_msgs/EventPacket``).
        self.packets = _normal(self.topics[topic][0]) == PACKET

    def close(self) -> None:
        """Close the bag (idempotent)."""
        self._reader.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _raw(self) -> Iterator[tuple[int, Any, Any]]:
        """Yield (index, connection, bytes) of the topic's messages, in bag order.

        rosbags' parsers trust the bag: a damaged index or record raises whatever they meet
        (AssertionError, struct.error, KeyError, IndexError...). The one way from rosbags to
        messages, so each of those is a BadFileError naming the bag and the message, and a
        MemoryError (a size the bag claims) a LimitError.
        """
        it = iter(self._reader.messages(connections=self._connections))
        k = 0
        while True:
            try:
                conn, _stamp, raw = next(it)
            except StopIteration:
                return
            except Exception as e:
                raise self._damaged(k, e) from None
            yield k, conn, raw
            k += 1

    def _message(self, k: int, conn: Any, raw: Any) -> Any:
        """Message `k` deserialized by rosbags (its errors named, as in :meth:`_raw`)."""
        try:
            return self._reader.deserialize(raw, conn.msgtype)
        except Exception as e:
            raise self._damaged(k, e) from None

    def _damaged(self, k: int, e: Exception) -> Exception:
        where = f"{self.path}: topic {self.topic}, message {k}"
        if isinstance(e, MemoryError):
            return LimitError(f"{where}: cannot allocate what the bag claims", what="message")
        what = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        return BadFileError(f"{where}: damaged, rosbags cannot read it ({what})", str(self.path))

    def encoding(self) -> str:
        """Return the encoding of the topic's first EventPacket ("" for a topic without any).

        BadFileError for an encoding dmt22 does not decode.
        """
        for k, conn, raw in self._raw():
            encoding = str(self._message(k, conn, raw).encoding)
            if encoding not in ENCODINGS:
                raise BadFileError(
                    f"{self.path}: topic {self.topic} holds EventPackets of encoding "
                    f"{encoding!r}, not one dmt22 decodes ({', '.join(ENCODINGS)})",
                    path=str(self.path),
                )
            return encoding
        return ""

    def packet_bytes(self, encoding: str = "evt3") -> Iterator[tuple[bytes, int, int, int]]:
        """Yield each EventPacket of the topic as (its bytes, width, height, time_base in ns).

        Every packet must be in `encoding`.
        """
        for k, conn, raw in self._raw():
            msg = self._message(k, conn, raw)
            if msg.encoding != encoding:
                raise BadFileError(
                    f"{self.path}: topic {self.topic}: packet {msg.seq} is encoded as "
                    f"{msg.encoding!r}, not {encoding!r}, the encoding of the topic's first packet",
                    path=str(self.path),
                )
            data = np.asarray(msg.events, np.uint8).tobytes()
            if encoding == "evt3" and len(data) % 2:
                raise BadFileError(
                    f"{self.path}: topic {self.topic}: packet {msg.seq} holds {len(data)} bytes, "
                    "not whole 16-bit EVT 3.0 words",
                    path=str(self.path),
                )
            yield data, int(msg.width), int(msg.height), int(msg.time_base)

    def messages(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]]:
        """Yield each message of the topic as (x, y, t in us, p, width, height), in bag order.

        Messages are read straight from their bytes (:func:`ros1_array`, :func:`ros2_array`);
        ROS 2 ones of another layout (big-endian CDR) through rosbags' deserializer.
        """
        from rosbags.interfaces import ConnectionExtRosbag1

        for k, conn, raw in self._raw():
            if isinstance(conn.ext, ConnectionExtRosbag1):
                try:
                    yield ros1_array(bytes(raw))
                except ValueError as e:
                    raise _named(
                        e, f"{self.path}: topic {self.topic}, message {k}", self.path
                    ) from None
                continue
            try:
                yield ros2_array(bytes(raw))
                continue
            except ValueError:  # not the layout ros2_array reads: rosbags' deserializer
                pass
            msg = self._message(k, conn, raw)
            evs = msg.events
            n = len(evs)
            x = np.fromiter((e.x for e in evs), np.uint16, n)
            y = np.fromiter((e.y for e in evs), np.uint16, n)
            t = np.fromiter((e.ts.sec * 1_000_000 + e.ts.nanosec // 1000 for e in evs), np.int64, n)
            p = np.fromiter((bool(e.polarity) for e in evs), np.bool_, n)
            yield x, y, t, p, int(msg.width), int(msg.height)


#: One event of a ROS 1 dvs_msgs / prophesee_event_msgs EventArray as serialized: x, y (u16),
#: ts (u32 sec, u32 nsec), polarity (u8), packed, little-endian.
ROS1_EVENT = np.dtype(
    {
        "names": ["x", "y", "sec", "nsec", "p"],
        "formats": ["<u2", "<u2", "<u4", "<u4", "u1"],
        "offsets": [0, 2, 4, 8, 12],
        "itemsize": 13,
    }
)


def _named(e: ValueError, where: str, path: Path) -> Dmt22Error:
    """Return `e` (raised making a message's events) as the error to raise, saying `where`.

    A LimitError (a sensor past 8192) keeps its class; anything else is a BadFileError.
    """
    if isinstance(e, Dmt22Error) and not isinstance(e, BadFileError):
        return prefixed(e, where)
    return BadFileError(f"{where}: {e}", path=str(path))


def ros1_array(raw: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Return (x, y, t in us, p, width, height) of a ROS 1 EventArray message's bytes.

    The ROS 1 layout: the header (u32 seq, u32 sec, u32 nsec, u32 length + frame_id), u32
    height, u32 width, u32 count and the packed events (:data:`ROS1_EVENT`). ValueError when
    the sizes do not add up.
    """
    if len(raw) < 16:
        raise ValueError(f"{len(raw)} bytes are too few for an EventArray")
    (n_id,) = struct.unpack_from("<I", raw, 12)
    at = 16 + n_id
    if at + 12 > len(raw):
        raise ValueError(f"the frame_id of {n_id} bytes runs past the message's {len(raw)}")
    height, width, n = struct.unpack_from("<III", raw, at)
    at += 12
    if at + n * ROS1_EVENT.itemsize != len(raw):
        raise ValueError(
            f"{n} events of {ROS1_EVENT.itemsize} bytes do not fill the message's "
            f"{len(raw) - at} bytes after its header"
        )
    a = np.frombuffer(raw, ROS1_EVENT, count=n, offset=at)
    t = a["sec"].astype(np.int64) * 1_000_000 + (a["nsec"] // 1000).astype(np.int64)
    return (
        a["x"].astype(np.uint16),
        a["y"].astype(np.uint16),
        t,
        a["p"] != 0,
        int(width),
        int(height),
    )


#: Events 1.. of a ROS 2 EventArray as CDR lays them out (each starts 2 bytes past a 4-byte
#: boundary, so 2 bytes of padding precede ts): x, y (u16), ts (i32 sec, u32 nanosec),
#: polarity (u8); 16 bytes apart, the last one's padding absent.
ROS2_EVENT = np.dtype(
    {
        "names": ["x", "y", "sec", "nsec", "p"],
        "formats": ["<u2", "<u2", "<i4", "<u4", "u1"],
        "offsets": [0, 2, 6, 10, 14],
        "itemsize": 15,
    }
)


def ros2_array(raw: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Return (x, y, t in us, p, width, height) of a ROS 2 EventArray message's CDR bytes.

    The layout (little-endian CDR, offsets aligned from the end of the 4-byte encapsulation
    header): the header (i32 sec, u32 nanosec, u32 length + frame_id with its NUL), u32
    height, width and count at the next 4-byte boundary, then the events: the first at a
    4-byte boundary (x, y, sec, nanosec, polarity: 13 bytes, then 1 of padding), the others
    :data:`ROS2_EVENT`. ValueError when the bytes are not that layout (big-endian CDR, sizes
    that do not add up).
    """
    if len(raw) < 16 or raw[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR message")
    (n_id,) = struct.unpack_from("<I", raw, 12)
    at = (8 + 4 + n_id + 3) & ~3  # from the end of the encapsulation header
    if 4 + at + 12 > len(raw):
        raise ValueError(f"the frame_id of {n_id} bytes runs past the message's {len(raw)}")
    height, width, n = struct.unpack_from("<III", raw, 4 + at)
    start = 4 + at + 12
    end = start + (0 if n == 0 else 13 if n == 1 else 16 * n - 3)
    if not end <= len(raw) < end + 4:  # at most the padding to a 4-byte boundary after it
        raise ValueError(f"{n} events do not fill the message's {len(raw) - start} bytes")
    x = np.empty(n, np.uint16)
    y = np.empty(n, np.uint16)
    sec = np.empty(n, np.int64)
    nsec = np.empty(n, np.int64)
    p = np.empty(n, np.bool_)
    if n:
        x[0], y[0], sec[0], nsec[0], p0 = struct.unpack_from("<HHiIB", raw, start)
        p[0] = p0 != 0
    if n > 1:
        a = np.ndarray((n - 1,), ROS2_EVENT, buffer=raw, offset=start + 14, strides=(16,))
        x[1:], y[1:], sec[1:], nsec[1:], p[1:] = a["x"], a["y"], a["sec"], a["nsec"], a["p"] != 0
    t = sec * 1_000_000 + nsec // 1000
    return x, y, t, p, int(width), int(height)


def _packet_chunks(
    bag: Bag, width: int | None, height: int | None, step_us: int | None, max_events: int | None
) -> Iterator[Events]:
    """Decode the EVT 3.0 packets of `bag` with the core, as one stream.

    Whole (`max_events` None: one item) or in the core's chunks.
    """
    with tempfile.TemporaryDirectory(prefix="dmt22-ros-") as tmp:
        spool = Path(tmp) / "packets.raw"
        w = h = 0
        with spool.open("wb") as f:
            f.write(b"% evt 3.0\n% end\n")
            for data, mw, mh, _ in bag.packet_bytes():
                f.write(data)
                w, h = max(w, mw), max(h, mh)
        w, h = (width or w), (height or h)
        if w <= 0 or h <= 0:
            raise BadFileError(
                f"{bag.path}: the packets give no sensor size (width, height are 0); give "
                "width= and height=",
                path=str(bag.path),
            )
        try:
            opened = _core.OpenFile(spool)
            try:
                core = _core.EventReader(
                    opened,
                    format="evt",
                    chip=None,
                    width=w,
                    height=h,
                    stream=None,
                    step_us=step_us,
                    max_events=max_events or 1 << 20,
                )
            finally:
                opened.close()  # the core reader keeps its own descriptor
            if max_events is None:
                yield Events._from_core(core.read_all())
            else:
                while (out := core.next_chunk()) is not None:
                    yield Events._from_core(out)
        except BadFileError as e:
            where = str(e).replace(str(spool), f"{bag.path}: topic {bag.topic}'s EVT 3.0 data")
            raise BadFileError(where, path=str(bag.path)) from None


def _array_blocks(bag: Bag, width: int | None, height: int | None) -> Iterator[Events]:
    """Yield each EventArray message of `bag` as events.

    The sensor is the one given, else that of the first message with a size.
    """
    size = (width, height) if width is not None and height is not None else None
    for k, (x, y, t, p, mw, mh) in enumerate(bag.messages()):
        if size is None and mw > 0 and mh > 0:
            size = (width or mw, height or mh)
        if size is None:
            if len(t):
                raise BadFileError(
                    f"{bag.path}: topic {bag.topic}: the messages give no sensor size (width, "
                    "height are 0); give width= and height=",
                    path=str(bag.path),
                )
            continue
        try:
            yield Events(x, y, t, p, *size)
        except ValueError as e:
            raise _named(e, f"{bag.path}: topic {bag.topic}, message {k}", bag.path) from None


#: The encodings of EventPacket decoded one message at a time by the core (evt3 is spooled).
LIBCAER = ("libcaer", "libcaer_cmp")


def _libcaer_blocks(
    bag: Bag, width: int | None, height: int | None, encoding: str
) -> Iterator[Events]:
    """Yield each libcaer or libcaer_cmp EventPacket of `bag` as events, decoded by the core.

    libcaer_cmp's decoder state (x, vector base y and polarity) carries from packet to packet.
    """
    last: int | None = None
    state = (0, 0, False)
    for k, (data, mw, mh, base) in enumerate(bag.packet_bytes(encoding)):
        w, h = (width or mw), (height or mh)
        what = f"{bag.path}: topic {bag.topic}, packet {k}"
        if encoding == "libcaer_cmp":
            cols, state = _core.decode_libcaer_cmp(
                data, base, width=w, height=h, state=state, what=what
            )
        else:
            cols = _core.decode_libcaer(data, [len(data)], [base], width=w, height=h, what=what)
        events = Events._from_core(cols)
        if len(events) and last is not None and int(events.t[0]) < last:
            raise BadFileError(
                f"{bag.path}: topic {bag.topic}, packet {k}: timestamp decreases from {last} "
                f"to {int(events.t[0])} us",
                path=str(bag.path),
            )
        if len(events):
            last = int(events.t[-1])
        yield events


def iter_chunks(
    path: Path,
    topic: str | None,
    width: int | None,
    height: int | None,
    step_us: int | None,
    max_events: int,
) -> Iterator[Events]:
    """Yield chunks of the bag's event topic as :func:`dmt22.io.iter_chunks` cuts them.

    One message (EventArray) or one block of the spooled packets (EventPacket) is held in
    memory at a time.
    """
    with Bag(path, topic) as bag:
        encoding = bag.encoding() if bag.packets else ""
        if encoding in LIBCAER:
            blocks = _libcaer_blocks(bag, width, height, encoding)
            yield from rechunk(path, blocks, step_us, max_events)
        elif bag.packets:
            yield from _packet_chunks(bag, width, height, step_us, max_events)
        else:
            yield from rechunk(path, _array_blocks(bag, width, height), step_us, max_events)


def read(path: Path, topic: str | None, width: int | None, height: int | None) -> Events:
    """Read every event of the bag's event topic (see the module's description)."""
    with Bag(path, topic) as bag:
        encoding = bag.encoding() if bag.packets else ""
        if encoding in LIBCAER:
            blocks = list(_libcaer_blocks(bag, width, height, encoding))
        elif bag.packets:
            return next(_packet_chunks(bag, width, height, None, None))
        else:
            blocks = list(_array_blocks(bag, width, height))
    if not blocks:
        if width is None or height is None:
            raise BadFileError(
                f"{path}: topic {bag.topic} holds no events, so no sensor size; give width= "
                "and height=",
                path=str(path),
            )
        return Events([], [], [], [], width, height)
    return _joined(path, blocks)


def _joined(path: Path, blocks: list[Events]) -> Events:
    """Join the blocks; time going back from one message to the next is an error."""
    if len(blocks) == 1:
        return blocks[0]
    x, y, t, p = (np.concatenate([getattr(b, k) for b in blocks]) for k in "xytp")
    try:
        return Events(x, y, t, p, *blocks[0].sensor)
    except ValueError as e:
        raise _named(e, str(path), path) from None


def rechunk(
    path: Path, blocks: Iterator[Events], step_us: int | None, max_events: int
) -> Iterator[Events]:
    """Cut a stream of event blocks into the chunks of the core's one chunk rule.

    Chunks end at ``t0 + k * step_us`` (``t0`` the first time; an interval without events is
    an empty chunk) and after at most `max_events` events (a full chunk keeps its end time for
    the next), as ``dmt22_core::io::chunks::ChunkPlan`` cuts; at most one block beyond a chunk
    is held.
    """
    buf: Events | None = None
    end_t: int | None = None
    done = False
    while True:
        if buf is not None and len(buf):
            if end_t is None and step_us is not None:
                end_t = int(buf.t[0]) + step_us
            cut = None
            if end_t is not None and int(buf.t[-1]) >= end_t:
                cut = int(np.searchsorted(buf.t, end_t, side="left"))
                if cut == 0 and step_us is not None:  # a pause: empty chunks, bounded
                    _core.check_pause(end_t, int(buf.t[0]), step_us)
            if len(buf) >= max_events:
                cut = max_events if cut is None else min(cut, max_events)
            if cut is None and done:
                cut = len(buf)
            if cut is not None:
                yield buf[:cut]
                if cut < max_events and end_t is not None and step_us is not None:
                    end_t += step_us
                buf = buf[cut:]
                continue
        elif done:
            return
        block = next(blocks, None)
        if block is None:
            done = True
        elif buf is None or not len(buf):
            buf = block
        else:
            buf = _joined(path, [buf, block])


def topics(path: Path) -> dict[str, tuple[str, int]]:
    """Return every topic of the bag: topic -> (message type, message count)."""
    rb = _rosbags()
    check_files(path)
    try:
        with rb.highlevel.AnyReader([path], default_typestore=typestore()) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except Exception as e:
        raise BadFileError(f"{path}: not a readable ROS bag ({e})", path=str(path)) from None
