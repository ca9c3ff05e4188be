"""The paper's results table: runs of one configuration pooled over (seed, fold), in order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dmt22.learn import table
from dmt22.learn.evaluate import RunResult, metrics


def _run(method: str, protocol: str, filters: bool, accuracies: list[float]) -> RunResult:
    """A run whose folds have the given accuracies (100 steps of class 0, the rest wrong)."""
    r = RunResult(Path(f"{method}-{protocol}-{filters}"), method, protocol, filters, [])
    for a in accuracies:
        right = round(100 * a)
        r.per_fold.append(metrics(np.zeros(100, np.int64), np.r_[[0] * right, [1] * (100 - right)]))
    return r


def test_seeds_are_pooled_over_seed_and_fold() -> None:
    runs = [
        _run("rn-roi", "s5-right", True, [0.9, 0.8]),  # seed 0
        _run("lrcn-tbr", "loso", False, [0.5]),
        _run("rn-roi", "s5-right", True, [0.7, 0.6]),  # seed 1
        _run("rn-roi", "loso", False, [0.3, 0.4, 0.5]),
        _run("rn-roi", "loso", True, [0.95, 0.85, 0.9]),
    ]
    got = table.entries(runs)
    assert [(e.method, e.protocol, e.filters) for e in got] == [
        ("rn-roi", "loso", True),
        ("rn-roi", "loso", False),
        ("rn-roi", "s5-right", True),
        ("lrcn-tbr", "loso", False),
    ]
    s5 = got[2]
    assert (s5.runs, s5.samples) == (2, 4)
    assert np.isclose(s5.accuracy_mean, 0.75)
    assert np.isclose(s5.accuracy_std, np.std([0.9, 0.8, 0.7, 0.6]))
    # one class present and predicted: macro F1 over classes 0 and 1 of each fold
    f1 = [m.macro_f1 for r in (runs[0], runs[2]) for m in r.per_fold]
    assert np.isclose(s5.macro_f1_mean, np.mean(f1))
    lines = table.markdown(got)
    assert lines[2] == (
        "| rn-roi | leave one subject out | 1 x 3 / 1 x 3 | 90.00 ± 4.08 | 40.00 ± 8.16 | "
        f"{100 * got[0].macro_f1_mean:.2f} ± {100 * got[0].macro_f1_std:.2f} | "
        f"{100 * got[1].macro_f1_mean:.2f} ± {100 * got[1].macro_f1_std:.2f} |"
    )
    # a configuration without its filters-off half shows "-" there
    assert lines[3].startswith("| rn-roi | subject 5 right-sided | 2 x 2 | 75.00 ± 11.18 | - |")
    assert lines[4].startswith("| lrcn-tbr | leave one subject out | 1 x 1 | - | 50.00 ± 0.00 |")


def test_run_labels_name_the_seed_only_where_runs_share_a_name() -> None:
    from dmt22.learn.evaluate import run_labels

    runs = [
        _run("rn-roi", "s5-right", True, [0.9]),
        _run("rn-roi", "s5-right", True, [0.7]),
        _run("rn-roi", "loso", False, [0.3]),
    ]
    runs[0].seed, runs[1].seed, runs[2].seed = 0, 1, 0
    assert run_labels(runs) == [
        "rn-roi s5-right filtered seed 0",
        "rn-roi s5-right filtered seed 1",
        "rn-roi loso unfiltered",
    ]
