"""DWF's fast kernel (fixed SIMD lanes, both windows up to 40 addresses) against the slow
reference at the window lengths the hypothesis test of test_baselines.py does not reach: the
default 36, the fast kernel's limits (40, 41) and past them (the general kernel), on random
streams and on real EDAT24 recordings. (Packets equal one call: the Rust tests of dwf.rs cut
streams at the fill boundary and elsewhere, and test_baselines.py streams the defaults.)"""

from __future__ import annotations

import dmt22
import numpy as np
import reference_baselines as ref
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import chain_streams as streams


@settings(max_examples=40, deadline=None)
@given(
    ev=streams(),
    window_len=st.sampled_from([13, 16, 17, 33, 36, 40, 41, 42, 64, 80, 129]),
    dis_thr_px=st.sampled_from([1, 2, 9, 30, 20_000]),
    k=st.integers(1, 5),
    double_window=st.booleans(),
)
def test_dwf_long_windows_match_reference(
    ev: dmt22.Events, window_len: int, dis_thr_px: int, k: int, double_window: bool
) -> None:
    x, y = ev.x.astype(np.int64), ev.y.astype(np.int64)
    params = {"window_len": window_len, "dis_thr_px": dis_thr_px, "k": k}
    want = ref.dwf(x, y, double_window=double_window, **params)
    got = dmt22.filters.keep_mask(ev, method="dwf", double_window=double_window, **params)
    np.testing.assert_array_equal(got, want)


def test_dwf_defaults_on_edat24_match_reference(edat24: tuple[str, dmt22.Events]) -> None:
    _, ev = edat24
    ev = ev[:6000]
    x, y = ev.x.astype(np.int64), ev.y.astype(np.int64)
    for double_window in (True, False):
        want = ref.dwf(x, y, window_len=36, dis_thr_px=9, k=1, double_window=double_window)
        got = dmt22.filters.keep_mask(ev, method="dwf", double_window=double_window)
        np.testing.assert_array_equal(got, want)
        assert 0 < want.sum() < len(ev)
