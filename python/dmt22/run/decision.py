"""The one decision message every sink publishes, and its one JSON encoder.

Design notes: docs/design.md, Export and inference. The message is documented field by field
in docs/publishing.md; its layout is versioned by :data:`SCHEMA` (a change of meaning or a
removed field gets a new version, an added field does not).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

from dmt22._schema import load_json
from dmt22.errors import Dmt22Error
from dmt22.run.infer import Prediction

#: The layout of a decision message, in every message's ``"schema"`` field.
SCHEMA = "dmt22.decision/1"


@dataclass(frozen=True)
class Roi:
    """The hand ROI of a step on the sensor, in pixels: its centre and the side of its square.

    ``side`` 0 means the step had too few events for an ROI (its centre is the last one held).
    """

    x: float
    y: float
    side: float


@dataclass(frozen=True)
class Decision:
    """One step's decision, as every sink publishes it.

    Fields: `seq` (consecutive from 0 within a run; a gap at a receiver is a lost message),
    `t_us` (the end of the step on the sensor clock, us), `label`, `scores` (class ->
    probability, summing to 1), `roi` (the hand ROI for methods with ROI features, else None),
    `received` (``time.perf_counter()`` s when the packet that decided it was received, None
    when no packet did: the end of a stream). `wall_time` (s since the Unix epoch) and
    `latency_ms` (received -> published) are stamped by each sink as it sends (see
    :meth:`stamped`), so they say when *that* sink published.
    """

    seq: int
    t_us: int
    label: str
    scores: dict[str, float]
    roi: Roi | None = None
    received: float | None = None
    wall_time: float | None = None
    latency_ms: float | None = None

    def stamped(self) -> Decision:
        """Return a copy with `wall_time` and `latency_ms` set to now (the moment of sending)."""
        now = time.perf_counter()
        latency = None if self.received is None else (now - self.received) * 1e3
        return replace(self, wall_time=time.time(), latency_ms=latency)

    def to_dict(self) -> dict[str, Any]:
        """Return the message as a JSON-ready dict (the layout of :data:`SCHEMA`)."""
        r = self.roi
        roi = None if r is None else {"x": r.x, "y": r.y, "side": r.side}
        return {
            "schema": SCHEMA,
            "seq": self.seq,
            "t_us": self.t_us,
            "wall_time": self.wall_time,
            "label": self.label,
            "scores": self.scores,
            "latency_ms": self.latency_ms,
            "roi": roi,
        }


def encode(decision: Decision) -> bytes:
    """Encode a decision as the one JSON message: UTF-8, one line, no trailing newline."""
    return json.dumps(decision.to_dict(), separators=(",", ":"), allow_nan=False).encode()


def decode(data: bytes | str) -> dict[str, Any]:
    """Parse a message; raises Dmt22Error when it is not JSON or not of :data:`SCHEMA`."""
    msg = load_json(data, "not a decision message", error=Dmt22Error)
    if not isinstance(msg, dict) or msg.get("schema") != SCHEMA:
        raise Dmt22Error(f"not a {SCHEMA} message")
    return msg


class Decisions:
    """Turns a stream's predictions into numbered decisions (seq consecutive from 0)."""

    def __init__(self) -> None:
        self.next_seq = 0

    def of(self, pred: Prediction, received: float | None) -> Iterator[Decision]:
        """Yield the decisions of the steps in `pred` (their packet was received at `received`)."""
        probs = pred.probabilities.tolist()
        rois = pred.rois.tolist() if pred.rois is not None else None
        for i, (t, k) in enumerate(zip(pred.times.tolist(), pred.labels.tolist(), strict=True)):
            roi = None
            if rois is not None:
                x, y, side = rois[i][:3]
                roi = Roi(_finite(x), _finite(y), _finite(side))
            yield Decision(
                seq=self.next_seq,
                t_us=t + pred.step_us,
                label=pred.classes[k],
                scores=dict(zip(pred.classes, probs[i], strict=True)),
                roi=roi,
                received=received,
            )
            self.next_seq += 1


def _finite(v: float) -> float:
    """ROI coordinates as JSON can hold them (a non-finite value becomes 0)."""
    return float(v) if math.isfinite(v) else 0.0
