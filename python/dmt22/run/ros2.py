"""The MCAP sink: decisions as a ROS 2 recording of vision_msgs (mcap + mcap-ros2-support).

Design notes: docs/design.md, Export and inference; docs/publishing.md shows the topics.

Each decision is a ``vision_msgs/msg/Classification`` on ``/dmt22/classification`` (one
hypothesis per class: its name and probability) and, for methods with a hand ROI, a
``vision_msgs/msg/Detection2D`` on ``/dmt22/hand`` (the ROI's square as the box, in sensor
pixels; ``id`` is the decision's seq). Both headers carry the decision's wall time as their
stamp and ``frame_id`` :data:`FRAME`; the MCAP log time is the same instant. The message
definitions below are the ROS 2 (Humble and later) ``vision_msgs`` 4 ones with their
dependencies, in the ``ros2msg`` text that ROS 2 tools, Foxglove and rosbags parse. The file is
written through the atomic writer: it appears, complete, when the run ends.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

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


class McapSink(Sink):
    """Write decisions to a ROS 2 MCAP file at `path` (complete when the sink closes)."""

    def __init__(self, path: str | os.PathLike[str], *, queue: int = QUEUE) -> None:
        try:
            from mcap_ros2.writer import Writer
        except ImportError:
            raise ImportError(
                "the MCAP sink needs mcap-ros2-support: pip install 'dmt22[mcap]'"
            ) from None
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
        self._writer = self._writer_type(f)
        self._schemas = {t: self._writer.register_msgdef(t, schema_text(t)) for t in _DEPENDENCIES}

    def _send(self, decision: Decision) -> None:
        ns = _nanoseconds(decision)
        w, s = self._writer, self._schemas
        w.write_message(
            CLASSIFICATION_TOPIC,
            s["vision_msgs/msg/Classification"],
            classification(decision),
            log_time=ns,
            publish_time=ns,
            sequence=decision.seq,
        )
        if decision.roi is not None:
            w.write_message(
                HAND_TOPIC,
                s["vision_msgs/msg/Detection2D"],
                detection(decision),
                log_time=ns,
                publish_time=ns,
                sequence=decision.seq,
            )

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
