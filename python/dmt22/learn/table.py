"""The paper's results table: accuracy and macro F1 per method x protocol x filters, mean ± std.

Runs of the same (method, protocol, filters) (a grid's seeds) are pooled: every (seed, fold)
is one sample of the mean and the (population) std, as the per-run figures are over folds. Rows
are method x protocol in the paper's order; columns are filters on / off. Needs numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmt22.learn.config import METHODS
from dmt22.learn.corpus import PROTOCOLS
from dmt22.learn.evaluate import RunResult

PROTOCOL_NAMES = {
    "loso": "leave one subject out",
    "random": "random 85/15 of recordings",
    "s5-left": "subject 5 left-sided",
    "s5-right": "subject 5 right-sided",
}


@dataclass(frozen=True)
class Entry:
    """One cell of the table: mean and std over (seed, fold) samples of one configuration."""

    method: str
    protocol: str
    filters: bool
    runs: int
    samples: int
    accuracy_mean: float
    accuracy_std: float
    macro_f1_mean: float
    macro_f1_std: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dict(self.__dict__)


def entries(results: Sequence[RunResult]) -> list[Entry]:
    """Pool the runs of each (method, protocol, filters); sorted in the paper's order."""
    groups: dict[tuple[str, str, bool], list[RunResult]] = {}
    for r in results:
        groups.setdefault((r.method, r.protocol, r.filters), []).append(r)
    out = []
    for (method, protocol, filters), runs in groups.items():
        acc = np.array([m.accuracy for r in runs for m in r.per_fold])
        mf1 = np.array([m.macro_f1 for r in runs for m in r.per_fold])
        out.append(
            Entry(
                method,
                protocol,
                filters,
                len(runs),
                len(acc),
                float(acc.mean()),
                float(acc.std()),
                float(np.nanmean(mf1)),
                float(np.nanstd(mf1)),
            )
        )

    def order(e: Entry) -> tuple[int, int, int]:
        m = list(METHODS).index(e.method) if e.method in METHODS else len(METHODS)
        p = PROTOCOLS.index(e.protocol) if e.protocol in PROTOCOLS else len(PROTOCOLS)
        return m, p, 0 if e.filters else 1

    return sorted(out, key=order)


def markdown(table: Sequence[Entry]) -> list[str]:
    """Format the table as markdown: a row per method x protocol, filters on / off columns."""

    def cell(e: Entry | None, key: str) -> str:
        if e is None:
            return "-"
        mean, std = getattr(e, f"{key}_mean"), getattr(e, f"{key}_std")
        return f"{100 * mean:.2f} ± {100 * std:.2f}"

    by = {(e.method, e.protocol, e.filters): e for e in table}
    rows = list(dict.fromkeys((e.method, e.protocol) for e in table))
    lines = [
        "| method | protocol | runs x folds | accuracy %, filters on | accuracy %, filters off "
        "| macro F1 %, filters on | macro F1 %, filters off |",
        "|---|---|---|---|---|---|---|",
    ]
    for method, protocol in rows:
        on, off = by.get((method, protocol, True)), by.get((method, protocol, False))
        counts = " / ".join(f"{e.runs} x {e.samples // max(e.runs, 1)}" for e in (on, off) if e)
        lines.append(
            f"| {method} | {PROTOCOL_NAMES.get(protocol, protocol)} | {counts} | "
            f"{cell(on, 'accuracy')} | {cell(off, 'accuracy')} | "
            f"{cell(on, 'macro_f1')} | {cell(off, 'macro_f1')} |"
        )
    return lines
