"""The MCAP sink: decisions as a ROS 2 recording of vision_msgs (mcap).

Design notes: docs/design.md, Export and inference; docs/publishing.md shows the topics.

Each decision is a ``vision_msgs/msg/Classification`` on ``/dmt22/classification`` (one
hypothesis per class: its name and probability) and, for methods with a hand ROI, a
``vision_msgs/msg/Detection2D`` on ``/dmt22/hand`` (the ROI's square as the box, in sensor
pixels; ``id`` is the decision's seq). Both headers carry the decision's wall time as their
stamp and ``frame_id`` :data:`FRAME`; the MCAP log time is the same instant. The message
definitions below are the ROS 2 (Humble and later) ``vision_msgs`` 4 ones with their
dependencies, in the ``ros2msg`` text that ROS 2 tools, Foxglove and rosbags parse. The messages
are encoded as ROS 2 CDR (XCDR1, little-endian) here, field by field in the order of those
definitions (:func:`classification_cdr`, :func:`detection_cdr`): a decision's two messages in
tens of microseconds, as the sink sends on the classifying thread. The file is written through
the atomic writer: it appears, complete, when the run ends.
"""

from __future__ import annotations

import contextlib
import os
import struct
from typing import Any

from dmt22 import __version__
from dmt22._atomic import atomic_output, is_stream
from dmt22.run.decision import Decision
from dmt22.run.sinks import QUEUE, Sink, require_folder

CLASSIFICATION_TOPIC = "/dmt22/classification"
HAND_TOPIC = "/dmt22/hand"
#: The frame every header names: the event sensor's pixel grid.
FRAME = "dmt22_sensor"

_SEPARATOR = "=" * 80

_HEADER = """builtin_interfaces/Time stamp
string frame_id"""
_TIME = """int32 sec
uint32 nanosec"""
_HYPOTHESIS = """string class_id
float64 score"""

#: Each type's own fields, as in its public .msg file (comments left out).
DEFINITIONS = {
    "vision_msgs/msg/Classification": """std_msgs/Header header
vision_msgs/ObjectHypothesis[] results""",
    "vision_msgs/msg/Detection2D": """std_msgs/Header header
vision_msgs/ObjectHypothesisWithPose[] results
vision_msgs/BoundingBox2D bbox
string id""",
    "std_msgs/msg/Header": _HEADER,
    "builtin_interfaces/msg/Time": _TIME,
    "vision_msgs/msg/ObjectHypothesis": _HYPOTHESIS,
    "vision_msgs/msg/ObjectHypothesisWithPose": """vision_msgs/ObjectHypothesis hypothesis
geometry_msgs/PoseWithCovariance pose""",
    "geometry_msgs/msg/PoseWithCovariance": """geometry_msgs/Pose pose
float64[36] covariance""",
    "geometry_msgs/msg/Pose": """geometry_msgs/Point position
geometry_msgs/Quaternion orientation""",
    "geometry_msgs/msg/Point": """float64 x
float64 y
float64 z""",
    "geometry_msgs/msg/Quaternion": """float64 x 0
float64 y 0
float64 z 0
float64 w 1""",
    "vision_msgs/msg/BoundingBox2D": """vision_msgs/Pose2D center
float64 size_x
float64 size_y""",
    "vision_msgs/msg/Pose2D": """vision_msgs/Point2D position
float64 theta""",
    "vision_msgs/msg/Point2D": """float64 x
float64 y""",
}

#: The types each top-level message needs, in the order they are appended to its schema.
_DEPENDENCIES = {
    "vision_msgs/msg/Classification": [
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "vision_msgs/msg/ObjectHypothesis",
    ],
    "vision_msgs/msg/Detection2D": [
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "vision_msgs/msg/ObjectHypothesisWithPose",
        "vision_msgs/msg/ObjectHypothesis",
        "geometry_msgs/msg/PoseWithCovariance",
        "geometry_msgs/msg/Pose",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/Quaternion",
        "vision_msgs/msg/BoundingBox2D",
        "vision_msgs/msg/Pose2D",
        "vision_msgs/msg/Point2D",
    ],
}


def schema_text(msgtype: str) -> str:
    """Return the ``ros2msg`` schema of `msgtype`: its fields, then its dependencies'."""
    parts = [DEFINITIONS[msgtype]]
    for dep in _DEPENDENCIES[msgtype]:
        pkg, _, name = dep.split("/")
        parts.append(f"{_SEPARATOR}\nMSG: {pkg}/{name}\n{DEFINITIONS[dep]}")
    return "\n".join(parts) + "\n"


def _header(decision: Decision) -> dict[str, Any]:
    ns = _nanoseconds(decision)
    return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": FRAME}


def _nanoseconds(decision: Decision) -> int:
    return round((decision.wall_time or 0.0) * 1e9)


def classification(decision: Decision) -> dict[str, Any]:
    """Make a decision's ``vision_msgs/msg/Classification`` (one hypothesis per class)."""
    return {
        "header": _header(decision),
        "results": [{"class_id": k, "score": float(v)} for k, v in decision.scores.items()],
    }


def detection(decision: Decision) -> dict[str, Any]:
    """Make a decision's hand ROI a ``vision_msgs/msg/Detection2D`` (score 1: an ROI, 0: none)."""
    roi = decision.roi
    assert roi is not None
    pose = {
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "covariance": [0.0] * 36,
    }
    hyp = {"class_id": "hand", "score": 1.0 if roi.side > 0 else 0.0}
    return {
        "header": _header(decision),
        "results": [{"hypothesis": hyp, "pose": pose}],
        "bbox": {
            "center": {"position": {"x": roi.x, "y": roi.y}, "theta": 0.0},
            "size_x": roi.side,
            "size_y": roi.side,
        },
        "id": str(decision.seq),
    }


class _Cdr:
    """A little-endian CDR (XCDR1) buffer: each value aligned to its size from the data start."""

    def __init__(self) -> None:
        self.parts: list[bytes] = [b"\x00\x01\x00\x00"]  # encapsulation: CDR, little-endian
        self.size = 0  # bytes after the encapsulation header (alignment counts from there)

    def _put(self, align: int, data: bytes) -> None:
        pad = -self.size % align
        if pad:
            self.parts.append(b"\x00" * pad)
        self.parts.append(data)
        self.size += pad + len(data)

    def u32(self, v: int) -> None:
        self._put(4, struct.pack("<I", v))

    def i32(self, v: int) -> None:
        self._put(4, struct.pack("<i", v))

    def f64(self, *v: float) -> None:
        self._put(8, struct.pack(f"<{len(v)}d", *v))

    def string(self, v: str) -> None:
        data = v.encode() + b"\x00"
        self.u32(len(data))
        self._put(1, data)

    def header(self, decision: Decision) -> None:
        """Put a ``std_msgs/Header``: the decision's wall time and :data:`FRAME`."""
        ns = _nanoseconds(decision)
        self.i32(ns // 10**9)
        self.u32(ns % 10**9)
        self.string(FRAME)

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def classification_cdr(decision: Decision) -> bytes:
    """Encode :func:`classification` of `decision` as CDR (what ROS 2 puts on the wire)."""
    c = _Cdr()
    c.header(decision)
    c.u32(len(decision.scores))
    for name, score in decision.scores.items():
        c.string(name)
        c.f64(float(score))
    return c.bytes()


_IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, *([0.0] * 36))


def detection_cdr(decision: Decision) -> bytes:
    """Encode :func:`detection` of `decision` (it must have an ROI) as CDR."""
    roi = decision.roi
    assert roi is not None
    c = _Cdr()
    c.header(decision)
    c.u32(1)  # one hypothesis: the hand
    c.string("hand")
    c.f64(1.0 if roi.side > 0 else 0.0)
    c.f64(*_IDENTITY_POSE)  # pose (position, orientation) and covariance
    c.f64(float(roi.x), float(roi.y), 0.0, float(roi.side), float(roi.side))
    c.string(str(decision.seq))
    return c.bytes()


#: Bytes of messages per MCAP chunk: each chunk is compressed when full, on the classifying
#: thread (the sink is inline), so small ones keep every decision's send short.
CHUNK_BYTES = 64 * 1024


class McapSink(Sink):
    """Write decisions to a ROS 2 MCAP file at `path` (complete when the sink closes).

    Inline (:mod:`dmt22.run.sinks`): each decision is encoded and written into the buffered
    temporary file on the offering thread; a chunk of :data:`CHUNK_BYTES` is compressed (zstd)
    as it fills.
    """

    inline = True

    def __init__(self, path: str | os.PathLike[str], *, queue: int = QUEUE) -> None:
        try:
            from mcap.writer import Writer
        except ImportError:
            raise ImportError("the MCAP sink needs mcap: pip install 'dmt22[mcap]'") from None
        super().__init__(queue=queue)
        require_folder(path)
        is_stream(path)  # a folder, socket or block device: refused now, not in the thread
        self.path = os.fspath(path)
        self.name = f"mcap:{self.path}"
        self._writer_type = Writer
        self._stack = contextlib.ExitStack()
        self._writer: Any = None

    def _open(self) -> None:
        f = self._stack.enter_context(atomic_output(self.path))
        w = self._writer_type(f, chunk_size=CHUNK_BYTES)
        w.start(profile="ros2", library=f"dmt22 {__version__}")
        self._channels = {}
        for topic, msgtype in (
            (CLASSIFICATION_TOPIC, "vision_msgs/msg/Classification"),
            (HAND_TOPIC, "vision_msgs/msg/Detection2D"),
        ):
            schema = w.register_schema(msgtype, "ros2msg", schema_text(msgtype).encode())
            self._channels[topic] = w.register_channel(topic, "cdr", schema)
        self._writer = w

    def _send(self, decision: Decision) -> None:
        ns = _nanoseconds(decision)
        w, ch = self._writer, self._channels
        w.add_message(ch[CLASSIFICATION_TOPIC], ns, classification_cdr(decision), ns, decision.seq)
        if decision.roi is not None:
            w.add_message(ch[HAND_TOPIC], ns, detection_cdr(decision), ns, decision.seq)

    def _close(self) -> None:
        if self._writer is None:
            self._stack.close()
            return
        try:
            self._writer.finish()
        except BaseException as e:  # the temporary file goes, the target stays as it was
            self._stack.__exit__(type(e), e, e.__traceback__)
            raise
        self._stack.close()
