"""The real EDAT24 recordings: the whole keep mask, the statistics and their packet rows checked
event by event against the reference, and % removed per sample against the expected ranges
(docs/design.md, Filters)."""

from __future__ import annotations

import dmt22
import numpy as np
import pytest
from reference import assert_stats_match, reference_filter

# The expected ranges (docs/design.md, Filters) of the "same pixel" rule on these samples, % removed
EXPECTED_RANGES = {
    (2, "motion"): (69, 83.5),
    (2, "idle"): (97.5, 99),
    (4, "motion"): (44, 64.5),
    (4, "idle"): (93.5, 95),
}


@pytest.mark.slow
@pytest.mark.parametrize("subsample", [2, 4])
@pytest.mark.parametrize("rule", ["same-pixel", "paper-literal"])
def test_percent_removed_matches_the_reference(
    edat24: tuple[str, dmt22.Events], subsample: int, rule: str
) -> None:
    name, events = edat24
    keep, ref = reference_filter(
        events.x, events.y, events.t, events.p, subsample=subsample, hot_pixel_rule=rule
    )
    chain = dmt22.filters.FilterChain(subsample=subsample, hot_pixel_rule=rule)
    mask = chain.push_mask(events)
    # the whole mask, event by event, and every count of the statistics
    np.testing.assert_array_equal(mask, np.array(keep, dtype=bool))
    assert int(mask.sum()) == ref.events_kept
    assert_stats_match(chain.stats, ref)
    expected = 100 * (1 - ref.events_kept / ref.events_in)
    assert chain.stats.total.percent_removed == pytest.approx(expected, abs=1e-9)
    if rule == "same-pixel":
        lo, hi = EXPECTED_RANGES[(subsample, "idle" if name == "idle" else "motion")]
        assert lo <= expected <= hi, f"{name} s={subsample}: {expected:.1f} %"
    else:  # expected: the literal rule removes 93-96 % (s=2) and 75-84 % (s=4) of motion samples
        if name != "idle":
            lo, hi = {2: (92.5, 96.5), 4: (74.5, 84.5)}[subsample]
            assert lo <= expected <= hi, f"{name} s={subsample} literal: {expected:.1f} %"


def test_filtering_keeps_the_hand_and_drops_idle_noise(edat24: tuple[str, dmt22.Events]) -> None:
    name, events = edat24
    kept = dmt22.filters.apply(events)
    rate_in = len(events) / (events.duration_us / 1e6)
    rate_kept = len(kept) / (events.duration_us / 1e6)
    if name == "idle":
        assert rate_kept < 0.1 * rate_in
    else:
        assert rate_kept > 0.3 * rate_in
