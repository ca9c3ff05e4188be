"""The frame ROI features are given in, and their geometry: mirror, scale and shift.

Design notes: docs/design.md, Features.

Two frames (the pipeline's ``roi_frame``):

- ``sensor`` (the paper's): per step centre x, centre y, side (pixels) and % active, in sensor
  coordinates. A model of these learns where the objects stand on its bench.
- ``motion``: the same ROI relative to the hand's own motion, 6 values per step: the centre's
  change since the previous step (vx, vy, pixels per step), the centre's offset from its
  running mean (rx, ry, pixels; an exponential mean with :data:`MOTION_TAU_US`), side and
  % active. Moving the camera or the bench leaves vx, vy, rx, ry unchanged; only the scale
  (the camera's distance) still shows, which training covers by scale augmentation.

:class:`MotionFrame` turns sensor-frame steps into motion-frame steps one packet at a time,
so a stream cut anywhere gives the steps of the whole recording. Needs numpy only.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

#: The frames ROI features can be given in; ``sensor`` is the paper's.
ROI_FRAMES = ("sensor", "motion")
#: Time constant (us) of the running mean the motion frame measures offsets from.
MOTION_TAU_US = 2_000_000
#: Values per step of each frame.
ROI_WIDTH = {"sensor": 4, "motion": 6}


class MotionFrame:
    """Sensor-frame ROI steps -> motion-frame steps, statefully (see the module docs).

    `step_us` is the step (us), which sets the running mean's weight per step. The first step
    has no previous one: its vx, vy, rx, ry are 0.
    """

    def __init__(self, step_us: int) -> None:
        self.alpha = 1.0 - math.exp(-step_us / MOTION_TAU_US)
        self._last: tuple[float, float] | None = None
        self._mean = (0.0, 0.0)

    def push(self, roi: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Return the motion-frame steps (n, 6) of the next sensor-frame steps (n, 4)."""
        out = np.zeros((len(roi), 6), np.float32)
        a = self.alpha
        for i, (x, y, side, active) in enumerate(np.asarray(roi, np.float64)):
            if self._last is None:
                self._last, self._mean = (x, y), (x, y)
            mx = self._mean[0] + a * (x - self._mean[0])
            my = self._mean[1] + a * (y - self._mean[1])
            out[i] = (x - self._last[0], y - self._last[1], x - mx, y - my, side, active)
            self._last, self._mean = (x, y), (mx, my)
        return out


def to_motion(roi: npt.NDArray[np.float32], step_us: int) -> npt.NDArray[np.float32]:
    """Motion-frame steps of a whole recording's sensor-frame steps (n, 4) -> (n, 6)."""
    return MotionFrame(step_us).push(roi)


def mirror_steps(
    features: npt.NDArray[np.float32], frame: str, width: int
) -> npt.NDArray[np.float32]:
    """Return the ROI steps of the recording mirrored left-right (x -> width - 1 - x).

    Sensor frame: centre x -> width - 1 - centre x; motion frame: vx and rx change sign.
    """
    out = np.array(features, dtype=np.float32, copy=True)
    if frame == "sensor":
        out[..., 0] = width - 1 - out[..., 0]
    else:
        out[..., 0] = -out[..., 0]
        out[..., 2] = -out[..., 2]
    return out


def scale_shift(
    features: npt.NDArray[np.float32],
    frame: str,
    width: int,
    height: int,
    scale: float,
    shift: tuple[float, float],
) -> npt.NDArray[np.float32]:
    """ROI steps as if the camera saw the bench `scale` times larger and `shift` pixels moved.

    Sensor frame: centres scaled about the sensor's centre, then shifted; side scaled.
    Motion frame: vx, vy, rx, ry and side scaled; a shift changes nothing. % active is kept.
    Operates in place on `features` (float32, (..., 4) or (..., 6)) and returns it.
    """
    f = features
    if frame == "sensor":
        cx, cy = (width - 1) / 2, (height - 1) / 2
        f[..., 0] = cx + scale * (f[..., 0] - cx) + shift[0]
        f[..., 1] = cy + scale * (f[..., 1] - cy) + shift[1]
        f[..., 2] *= scale
    else:
        f[..., 0:5] *= scale
    return f
