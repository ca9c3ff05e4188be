"""Evaluation, table and protocols on values that tell the right formula from its neighbours.

Expected numbers are worked out here by hand from the definitions: macro F1 as scikit-learn's
``f1_score(average="macro")`` (the mean over every class that occurs or is predicted, a class
predicted but absent counting F1 = 0), the std over folds as the population std (numpy's
default, ``ddof=0``), the protocols as the module docs of :mod:`dmt22.learn.corpus` state them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dmt22.learn import table
from dmt22.learn.corpus import Recording, folds
from dmt22.learn.evaluate import FoldPredictions, RunResult, metrics


def test_macro_f1_counts_a_class_predicted_but_absent_as_zero() -> None:
    t = [0, 0, 1, 1, 1]
    p = [0, 2, 1, 1, 0]
    m = metrics(t, p)
    # class 0: tp 1, predicted 2, true 2 -> P = R = F1 = 1/2
    # class 1: tp 2, predicted 2, true 3 -> P 1, R 2/3, F1 = 2 * 2/3 / (5/3) = 4/5
    # class 2: predicted once, never true -> P 0, R undefined, F1 0; classes 3 and 4: absent
    assert m.f1[:3] == pytest.approx((0.5, 0.8, 0.0))
    assert m.precision[:3] == pytest.approx((0.5, 1.0, 0.0))
    assert m.recall[:2] == pytest.approx((0.5, 2 / 3))
    assert math.isnan(m.recall[2])
    assert all(math.isnan(v) for v in m.f1[3:])
    assert m.macro_f1 == pytest.approx((0.5 + 0.8 + 0.0) / 3)
    assert m.accuracy == pytest.approx(3 / 5)
    # rows true, columns predicted: the wrong step of class 1 was predicted 0
    assert m.confusion[1][0] == 1
    assert m.confusion[0][1] == 0
    assert m.confusion[0][2] == 1
    assert m.support[:3] == (2, 3, 0)


def test_unlabelled_steps_are_left_out_and_bad_indices_refused() -> None:
    m = metrics([-1, 0, 1, -1], [3, 0, 0, 4])
    assert m.accuracy == pytest.approx(1 / 2)
    assert m.support == (1, 1, 0, 0, 0)
    assert math.isnan(m.f1[3])  # predicted only on unlabelled steps
    with pytest.raises(ValueError, match="class indices"):
        metrics([5], [0])
    with pytest.raises(ValueError, match="class indices"):
        metrics([0], [-1])
    assert math.isnan(metrics([-1], [0]).accuracy)


def _fold(name: str, labels: list[int], predicted: list[int]) -> FoldPredictions:
    probs = np.full((len(labels), 5), 0.1, np.float32)
    probs[np.arange(len(labels)), predicted] = 0.6
    return FoldPredictions(
        name, ("r",), [np.arange(len(labels), dtype=np.int64)], [np.array(labels, np.int8)], [probs]
    )


def test_run_summary_is_mean_and_population_std_over_two_folds() -> None:
    a = _fold("a", [0, 0, 0, 0], [0, 0, 0, 1])  # accuracy 3/4
    b = _fold("b", [1, 1, 1, 1, 1], [1, 0, 0, 0, 0])  # accuracy 1/5
    run = RunResult(Path("run"), "rn-roi", "loso", True, [a, b])
    run.per_fold = [a.metrics(), b.metrics()]
    s = run.summary()
    assert s["accuracy_mean"] == pytest.approx((0.75 + 0.2) / 2)
    # population std of two values: half their distance (the sample std would be 0.389)
    assert s["accuracy_std"] == pytest.approx(0.275)
    # fold a: F1 of class 0 = 2 * 3/4 / (7/4) = 6/7, class 1 predicted but absent: 0
    # fold b: F1 of class 1 = 2 * 1/5 / (6/5) = 1/3, class 0 predicted but absent: 0
    fa, fb = (6 / 7 + 0) / 2, (1 / 3 + 0) / 2
    assert s["macro_f1_mean"] == pytest.approx((fa + fb) / 2)
    assert s["macro_f1_std"] == pytest.approx(abs(fa - fb) / 2)
    assert s["f1_mean"][:2] == pytest.approx([(6 / 7 + 0) / 2, (0 + 1 / 3) / 2])
    assert s["f1_std"][:2] == pytest.approx([6 / 7 / 2, 1 / 3 / 2])
    assert s["f1_mean"][2:] == [None, None, None]
    # pooled: the 9 steps together, 4 right
    assert s["pooled"]["accuracy"] == pytest.approx(4 / 9)
    assert s["folds"] == ["a", "b"]


def _run(method: str, filters: bool, accuracies: list[float]) -> RunResult:
    r = RunResult(Path(f"{method}-{filters}"), method, "loso", filters, [])
    for acc in accuracies:
        right = round(20 * acc)
        r.per_fold.append(metrics(np.zeros(20, np.int64), np.r_[[0] * right, [1] * (20 - right)]))
    return r


def test_table_std_is_the_population_std_of_two_samples() -> None:
    (e,) = table.entries([_run("rn-roi", True, [0.9]), _run("rn-roi", True, [0.6])])
    assert (e.runs, e.samples) == (2, 2)
    assert e.accuracy_mean == pytest.approx(0.75)
    assert e.accuracy_std == pytest.approx(0.15)
    # macro F1 of a fold with accuracy a (20 steps of class 0, the rest predicted 1):
    # class 0 F1 = 2a / (1 + a), class 1 predicted but absent F1 = 0, so macro = a / (1 + a)
    f = [0.9 / 1.9, 0.6 / 1.6]
    assert e.macro_f1_mean == pytest.approx(sum(f) / 2)
    assert e.macro_f1_std == pytest.approx(abs(f[0] - f[1]) / 2)
    line = table.markdown([e])[2]
    assert line.startswith("| rn-roi | leave one subject out | 2 x 1 | 75.00 ± 15.00")


def _corpus() -> list[Recording]:
    """3 subjects with 7 right-sided takes each; subject 3 also 4 left-sided ones, subject 1 2.

    Subject 1's left-sided takes belong to no protocol: LOSO and random use the right-sided
    setups only, s5-* train on the other subjects' right-sided ones.
    """
    recs = []
    for subject in (1, 2, 3):
        for setup, takes in (("right", 7), ("left", {1: 2, 3: 4}.get(subject, 0))):
            for take in range(takes):
                path = Path(f"subject{subject}/{setup}/box_{take}.npz")
                recs.append(Recording(subject, setup, "box", take, path, path.with_suffix(".csv")))
    return recs


def test_random_repeats_are_different_splits_of_the_right_hand() -> None:
    recs = _corpus()
    byid = {r.id: r for r in recs}
    got = folds(recs, "random", repeats=3, seed=2)
    assert [f.name for f in got] == ["split0", "split1", "split2"]
    tests = [frozenset(f.test) for f in got]
    assert len(set(tests)) == 3  # every repeat its own split
    assert len({frozenset(f.val) for f in got}) == 3
    assert len({f.seed for f in got}) == 3
    for f in got:
        # 21 right-sided recordings: round(0.15 * 21) = 3 tested; of the 18 left,
        # round(0.15 * 18) = 3 validate and 15 train
        assert (len(f.train), len(f.val), len(f.test)) == (15, 3, 3)
        assert all(byid[i].setup == "right" for i in (*f.train, *f.val, *f.test))
        assert len({*f.train, *f.val, *f.test}) == 21
    # another seed, other splits; the same seed, the same
    assert [f.test for f in folds(recs, "random", repeats=3, seed=3)] != [f.test for f in got]
    assert folds(recs, "random", repeats=3, seed=2) == got


def test_loso_and_s5_protocols_by_their_definition() -> None:
    recs = _corpus()
    byid = {r.id: r for r in recs}
    loso = folds(recs, "loso")
    assert [f.name for f in loso] == ["subject1", "subject2", "subject3"]
    for k, f in enumerate(loso, start=1):
        assert {byid[i].subject for i in f.test} == {k}
        assert len(f.test) == 7  # the left-sided setups are left out
        assert all(byid[i].setup == "right" for i in (*f.train, *f.val, *f.test))
        assert k not in {byid[i].subject for i in (*f.train, *f.val)}
        assert (len(f.train), len(f.val)) == (12, 2)  # round(0.15 * 14) = 2
    for setup, n in (("left", 4), ("right", 7)):
        got = folds(recs, f"s5-{setup}", repeats=2)
        assert [f.name for f in got] == ["seed0", "seed1"]
        for f in got:
            assert {(byid[i].subject, byid[i].setup) for i in f.test} == {(3, setup)}
            assert len(f.test) == n
            # trained on the other subjects' right-sided recordings only
            assert {byid[i].subject for i in (*f.train, *f.val)} == {1, 2}
            assert all(byid[i].setup == "right" for i in (*f.train, *f.val))
            assert (len(f.train), len(f.val)) == (12, 2)
        assert got[0].val != got[1].val  # the seeds hold out other recordings
        assert got[0].seed != got[1].seed
