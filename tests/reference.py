"""A slow, obvious pure-Python version of the filter chain, written from its table, for tests only.

Design notes: docs/design.md, Filters.

Nothing here is shared with the Rust core: dicts keyed by cell, one rule per line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

FILTERS = ("first_event", "background_activity", "hot_pixel", "refractory", "polarity")

DEFAULTS = {
    "subsample": 4,
    "dt_ba_us": 1500,
    "dt_refr_us": 10,
    "dt_pol_us": 5000,
    "first_event": True,
    "background_activity": True,
    "hot_pixel": True,
    "refractory": True,
    "polarity": False,
    "hot_pixel_rule": "same-pixel",
    "step_us": 30000,
}


@dataclass
class RefStats:
    events_in: int = 0
    events_kept: int = 0
    first_removed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FILTERS, 0))
    alone_removed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FILTERS, 0))
    # packet start (us) -> [events_in, events_kept]
    packets: dict[int, list[int]] = field(default_factory=dict)


def reference_filter(x, y, t, p, width=240, height=180, **config):
    """Return (keep list, RefStats) for one whole stream."""
    c = {**DEFAULTS, **config}
    s = c["subsample"]
    cells_w = -(-width // s)
    cells_h = -(-height // s)
    last_t: dict[tuple[int, int], int] = {}
    last_xy: dict[tuple[int, int], tuple[int, int]] = {}
    last_pol: dict[tuple[int, int, bool], int] = {}
    keep = []
    st = RefStats()
    t0 = t[0] if len(t) else 0
    for i in range(len(t)):
        xi, yi, ti, pi = int(x[i]), int(y[i]), int(t[i]), bool(p[i])
        cell = (xi // s, yi // s)
        seen = cell in last_t
        tests = {}
        # First Event: the cell has never seen an event
        tests["first_event"] = not seen
        # Background Activity: no support within dt_ba (a never-seen cell gives no support)
        tests["background_activity"] = (not seen) or (ti - last_t[cell] >= c["dt_ba_us"])
        # Hot Pixel
        if not seen:
            tests["hot_pixel"] = False
        elif c["hot_pixel_rule"] == "same-pixel":
            tests["hot_pixel"] = last_xy[cell] == (xi, yi)
        else:  # the paper's equation: pass only if C0 != x and C1 != y
            tests["hot_pixel"] = not (last_xy[cell][0] != xi and last_xy[cell][1] != yi)
        # Refractory
        tests["refractory"] = seen and (ti - last_t[cell] <= c["dt_refr_us"])
        # Polarity: an opposite-polarity event in the 3 x 3 cell neighbourhood within dt_pol
        support = False
        for cx in range(cell[0] - 1, cell[0] + 2):
            for cy in range(cell[1] - 1, cell[1] + 2):
                if not (0 <= cx < cells_w and 0 <= cy < cells_h):
                    continue
                key = (cx, cy, not pi)
                if key in last_pol and ti - last_pol[key] <= c["dt_pol_us"]:
                    support = True
        tests["polarity"] = not support

        removers = [f for f in FILTERS if c[f] and tests[f]]
        kept = not removers
        keep.append(kept)
        st.events_in += 1
        st.events_kept += kept
        if removers:
            st.first_removed[removers[0]] += 1
        for f in removers:
            st.alone_removed[f] += 1
        # step_us None: the call (here the whole stream) is one packet, from its first event
        every = c["step_us"]
        start = t0 if every is None else t0 + (ti - t0) // every * every
        row = st.packets.setdefault(start, [0, 0])
        row[0] += 1
        row[1] += kept

        # the state is updated whether the event passed or not
        last_t[cell] = ti
        last_xy[cell] = (xi, yi)
        last_pol[(cell[0], cell[1], pi)] = ti
    return keep, st


def assert_stats_match(stats, ref: RefStats) -> None:
    """Assert that a FilterChain's `stats` equal the reference's, total and per packet."""
    assert stats.total.events_in == ref.events_in
    assert stats.total.events_kept == ref.events_kept
    assert stats.total.first_removed == ref.first_removed
    assert stats.total.alone_removed == ref.alone_removed
    starts = sorted(ref.packets)
    assert stats.packets.start_us.tolist() == starts
    assert stats.packets.events_in.tolist() == [ref.packets[k][0] for k in starts]
    assert stats.packets.events_kept.tolist() == [ref.packets[k][1] for k in starts]
