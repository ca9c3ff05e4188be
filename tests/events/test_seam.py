"""The Python-Rust seam: constants come from the core, the bindings' signatures agree
with them, events leave the core in one layout, and the core's one chunk rule equals a slow
reference of the rule ``dmt22.io.iter_chunks`` documents."""

from __future__ import annotations

import inspect
from pathlib import Path

import dmt22
import dmt22.synth.scene
import numpy as np
from dmt22 import _core
from helpers import random_stream
from hypothesis import given, settings
from hypothesis import strategies as st

LAYOUT = {"x", "y", "t", "p", "width", "height"}


def test_the_chain_signature_shows_the_core_defaults() -> None:
    params = inspect.signature(_core.FilterChain).parameters
    shown = {k: p.default for k, p in params.items() if k in dmt22.filters.DEFAULTS}
    assert shown == dict(dmt22.filters.DEFAULTS)
    assert dict(dmt22.filters.DEFAULTS) == _core.FilterChain().config()


def test_constants_are_the_papers_and_the_chips() -> None:
    # written out here, not copied from the package: a drifted core fails these
    assert _core.CLASSES == ("PickUp", "Place", "Screw", "Hold", "Idle")
    assert dmt22.labels.CLASSES == _core.CLASSES
    assert _core.ORIGINS == ("signal", "leak", "shot", "hot", "burst", "flicker")
    assert dmt22.events.ORIGINS == _core.ORIGINS
    chips = {"DAVIS240C": (240, 180), "DAVIS346": (346, 260), "DVS128": (128, 128)}
    assert dict(_core.CHIPS) == chips
    assert dmt22.io.CHIPS == _core.CHIPS
    assert _core.BASELINE_DEFAULTS == {
        "stcf": {"k": 2, "dt_us": 10_000},
        "baf": {"dt_us": 30_000},
        "dwf": {"window_len": 36, "dis_thr_px": 9, "k": 1, "double_window": True},
    }
    assert dmt22.filters.baselines.DEFAULTS == _core.BASELINE_DEFAULTS


def test_the_origin_names_cover_every_code_the_renderer_writes() -> None:
    subject = dmt22.synth.Subject.make(1, np.random.default_rng(0))
    obj = dmt22.synth.OBJECTS[0]
    rec = dmt22.synth.make_recording(subject, "right", obj, 1, seed=0, duration_s=2.0)
    codes = np.unique(rec.origin)
    assert codes.min() >= 0
    assert codes.max() < len(dmt22.events.ORIGINS)
    assert 0 in codes
    assert len(codes) > 1


def test_the_baseline_defaults_are_what_a_baseline_runs_with() -> None:
    events = random_stream(3000, seed=5)
    for method, defaults in dmt22.filters.baselines.DEFAULTS.items():
        implicit = dmt22.filters.keep_mask(events, method=method)
        explicit = dmt22.filters.keep_mask(events, method=method, **defaults)
        np.testing.assert_array_equal(implicit, explicit)


def test_events_leave_the_core_in_one_layout(tmp_path: Path) -> None:
    events = random_stream(5000, seed=3)
    path = tmp_path / "a.aedat"
    dmt22.io.write(path, events)
    out = _core.EventReader(path, format="aedat2").read_all()
    chunk = _core.EventReader(path, format="aedat2").next_chunk()
    kept = _core.FilterChain().push(events)
    quiet = ("leak_sigma", "hot_hz_min", "hot_hz_max", "flicker_hz", "burst_us", "burst_events")
    rates = {**dict.fromkeys(quiet, 0), "leak_hz": 1.0, "leak_on_fraction": 0.5, "shot_hz": 1e3}
    noise = _core.synth_noise(width=240, height=180, duration_us=999, hot_pixels=0, seed=1, **rates)
    decoded = _core.JaerUdpDecoder().decode(_core.jaer_udp_encode(events[:100]))
    for d in (out, chunk, kept, decoded):
        assert set(d) == LAYOUT
        assert (d["width"], d["height"]) == (240, 180)
    assert set(noise) == LAYOUT | {"origin"}
    assert dmt22.Events._from_core(out).equals(events)


def _reference_ends(t: list[int], step_us: int | None, max_events: int) -> list[int]:
    """The rule as dmt22.io wrote it in Python before the core held it."""
    ends: list[int] = []
    if not t:
        return ends
    if step_us is None:
        return [min(a + max_events, len(t)) for a in range(0, len(t), max_events)]
    arr = np.asarray(t)
    start, end_t = 0, t[0] + step_us
    while start < len(t):
        stop = min(int(np.searchsorted(arr, end_t, side="left")), start + max_events)
        ends.append(stop)
        if stop - start < max_events:
            end_t += step_us
        start = stop
    return ends


@settings(max_examples=200, deadline=None)
@given(
    gaps=st.lists(st.integers(0, 50), max_size=60),
    step_us=st.one_of(st.none(), st.integers(1, 120)),
    max_events=st.integers(1, 9),
)
def test_core_chunk_rule_equals_the_reference(
    gaps: list[int], step_us: int | None, max_events: int
) -> None:
    t = np.cumsum(np.asarray(gaps, np.int64)).astype(np.int64)
    got = _core.chunk_ends(t, step_us=step_us, max_events=max_events).tolist()
    assert got == _reference_ends(t.tolist(), step_us, max_events)
