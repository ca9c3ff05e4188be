"""hypothesis strategies that several test folders draw from: event streams and options."""

from __future__ import annotations

import dmt22
import numpy as np
from hypothesis import strategies as st
from reference import FILTERS

#: real sensors (DAVIS240C, DAVIS346, DVS128, Prophesee Gen3 VGA / IMX636): their maximum
#: coordinates and cell counts that do not divide by the subsample
SENSORS = [(240, 180), (346, 260), (128, 128), (640, 480), (1280, 720)]


@st.composite
def chain_streams(draw: st.DrawFn) -> dmt22.Events:
    """Small sensors so cells and pixels repeat, or a real sensor with events at its edges and
    corners; equal timestamps, hot pixels, bursts, and gaps up to and past a 32-bit wrap."""
    real = draw(st.booleans())
    if real:
        width, height = draw(st.sampled_from(SENSORS))
    else:
        width, height = draw(st.integers(1, 40)), draw(st.integers(1, 30))
    n = draw(st.integers(0, 250))
    hot = (draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1)))
    # on a real sensor, most events near the far corner so cells repeat there
    near_x = st.integers(max(0, width - 12), width - 1)
    near_y = st.integers(max(0, height - 12), height - 1)
    xs, ys, ts, ps = [], [], [], []
    t = draw(st.integers(0, 10**12))
    for _ in range(n):
        kind = draw(st.sampled_from(["noise", "hot", "burst", "gap", "wrap"]))
        if kind == "hot":
            x, y = hot
        elif real and draw(st.integers(0, 3)):
            x, y = draw(near_x), draw(near_y)
        else:
            x, y = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
        t += {
            "noise": draw(st.integers(0, 400)),
            "hot": draw(st.integers(0, 20)),
            "burst": 0,
            "gap": draw(st.integers(1000, 20000)),
            "wrap": draw(st.sampled_from([2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**33 + 7])),
        }[kind]
        xs.append(x)
        ys.append(y)
        ts.append(t)
        ps.append(draw(st.booleans()))
    return dmt22.Events(
        np.array(xs, dtype=np.int64),
        np.array(ys, dtype=np.int64),
        np.array(ts, dtype=np.int64),
        np.array(ps, dtype=bool),
        width,
        height,
    )


chain_configs = st.fixed_dictionaries(
    {
        "subsample": st.sampled_from([1, 2, 4, 8]),
        "dt_ba_us": st.sampled_from([0, 10, 300, 1500, 5000]),
        "dt_refr_us": st.sampled_from([0, 5, 10, 100]),
        "dt_pol_us": st.sampled_from([0, 50, 5000]),
        "hot_pixel_rule": st.sampled_from(["same-pixel", "paper-literal"]),
        "step_us": st.sampled_from([1, 700, 30000, None]),
        **{f: st.booleans() for f in FILTERS},
    }
)


@st.composite
def feature_streams(draw: st.DrawFn) -> dmt22.Events:
    width, height = draw(st.integers(3, 30)), draw(st.integers(3, 20))
    n = draw(st.integers(0, 250))
    one_pixel = draw(st.booleans())
    xs = [draw(st.integers(0, width - 1)) for _ in range(n)]
    ys = [draw(st.integers(0, height - 1)) for _ in range(n)]
    if one_pixel:
        xs, ys = [1] * n, [1] * n
    # long gaps make many empty windows: keep the total span to a few seconds
    gaps = [draw(st.sampled_from([0, 1, 7, 500, 3750, 30_000])) for _ in range(n)]
    t = np.cumsum(gaps) + draw(st.integers(0, 10**9))
    ps = [draw(st.booleans()) for _ in range(n)]  # features must not depend on polarity
    return dmt22.Events(xs, ys, t, ps, width, height)


#: the ROI options the hypothesis tests draw (tests/features)
ROI_OPTIONS = {
    "min_events": st.sampled_from([1, 5, 50]),
    "edge": st.integers(1, 3),
    "dt": st.sampled_from([1000, 30_000]),
}
