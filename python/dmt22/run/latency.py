"""Latency statistics in fixed memory: a log-spaced histogram of durations (seconds).

Design notes: docs/design.md, Export and inference; docs/publishing.md says what is measured.

A live run decides a step every 30 ms for as long as it runs, so its latencies are kept as
counts in :data:`BINS` bins whose edges grow by :data:`RATIO` (1 %) from :data:`LOW` (100 ns)
to :data:`HIGH` (1000 s), plus one bin below and one above: 18.5 kB however long the run. The
count, sum (so the mean), minimum and maximum are exact. A percentile is the nearest-rank one
(the smallest value with at least q % of the values at or below it, numpy's
``method="inverted_cdf"``), read from the bin that holds it: within 1 % of the exact one for
any value between LOW and HIGH (within 100 ns below LOW), clamped to the exact minimum and
maximum, and exact for the lowest and the highest rank.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from dmt22.errors import Dmt22Error

#: Lowest and highest bin edges (s); durations outside fall in the first or the last bin.
LOW, HIGH = 1e-7, 1e3
#: Ratio of consecutive bin edges.
RATIO = 1.01
_LOG_RATIO = math.log(RATIO)
#: Bins between LOW and HIGH (then one below LOW and one at or above HIGH).
BINS = math.ceil(math.log(HIGH / LOW) / _LOG_RATIO)


class Latencies:
    """Durations (s) added one by one, kept as a histogram; see the module docs."""

    def __init__(self) -> None:
        self.counts: npt.NDArray[np.int64] = np.zeros(BINS + 2, np.int64)
        self.count = 0
        self.total_s = 0.0
        self.min_s = math.inf
        self.max_s = -math.inf

    def add(self, seconds: float) -> None:
        """Count one duration in seconds (a negative or NaN one is a caller's bug)."""
        if not seconds >= 0:
            raise Dmt22Error(f"a latency must be >= 0 s, got {seconds}")
        if seconds < LOW:
            i = 0
        elif seconds >= HIGH:
            i = BINS + 1
        else:
            i = min(BINS, 1 + int(math.log(seconds / LOW) / _LOG_RATIO))
        self.counts[i] += 1
        self.count += 1
        self.total_s += seconds
        self.min_s = min(self.min_s, seconds)
        self.max_s = max(self.max_s, seconds)

    def __len__(self) -> int:
        return self.count

    def percentile(self, q: float) -> float:
        """Return the nearest-rank `q`-th percentile (0-100) in seconds; NaN when empty."""
        if not 0 <= q <= 100:
            raise Dmt22Error(f"a percentile is in 0..100, got {q}")
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q / 100 * self.count))
        if rank == 1:
            return self.min_s
        if rank == self.count:
            return self.max_s
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        if i == 0:
            value = LOW / 2
        elif i == BINS + 1:
            value = HIGH
        else:  # the geometric middle of [LOW * RATIO**(i-1), LOW * RATIO**i)
            value = LOW * RATIO ** (i - 0.5)
        return min(self.max_s, max(self.min_s, value))

    def mean(self) -> float:
        """Return the mean in seconds (exact); NaN when empty."""
        return self.total_s / self.count if self.count else math.nan

    def summary_ms(self) -> dict[str, float]:
        """Return count, median, p99 and max, the durations in ms (NaN when empty)."""
        empty = not self.count
        return {
            "count": self.count,
            "median_ms": self.percentile(50) * 1e3,
            "p99_ms": self.percentile(99) * 1e3,
            "max_ms": math.nan if empty else self.max_s * 1e3,
        }
