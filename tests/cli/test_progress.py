"""dmt22._progress: the bar's ETA, with skipped items (a resumed grid's) left out of the rate."""

from __future__ import annotations

import io

import pytest
from dmt22 import _progress
from dmt22._progress import Progress


def test_eta_from_timed_items_only(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [100.0]
    monkeypatch.setattr(_progress.time, "perf_counter", lambda: now[0])
    out = io.StringIO()
    bar = Progress(10, "cells", stream=out)
    assert bar.eta() is None  # nothing timed yet
    bar.skip(4)  # done before this start: no time spent here
    assert bar.eta() is None
    now[0] += 30.0
    bar.update(2)  # 2 timed items in 30 s: 15 s each, 4 left
    assert bar.eta() == pytest.approx(60.0)
    assert "6/10" in out.getvalue()
    assert "ETA 1 min" in out.getvalue()
    bar.update(4)
    assert bar.eta() is None  # done
    bar.close()


@pytest.mark.parametrize(
    ("seconds", "text"), [(3.14, "3.1 s"), (720, "12 min"), (5.2 * 3600, "5.2 h"), (2e5, "2.3 d")]
)
def test_durations(seconds: float, text: str) -> None:
    assert _progress._duration(seconds) == text
