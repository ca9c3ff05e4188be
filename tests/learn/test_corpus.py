"""Corpus discovery, protocols, the pipeline and the feature cache; metrics (numpy only)."""

from __future__ import annotations

import itertools
import json
import math
import shutil
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.errors import BadFileError
from dmt22.features.pipeline import Pipeline
from dmt22.labels import segments_of
from dmt22.learn.corpus import FeatureStore, discover, folds
from dmt22.learn.evaluate import metrics
from hypothesis import given, settings
from hypothesis import strategies as st


def test_discover_reads_the_manifest_and_the_layout_alike(
    tiny_corpus: Path, tmp_path: Path
) -> None:
    from_manifest = discover(tiny_corpus)
    copy = tmp_path / "copy"
    shutil.copytree(tiny_corpus, copy)
    (copy / "corpus.json").unlink()
    from_layout = discover(copy)
    assert [r.id for r in from_manifest] == [r.id for r in from_layout]
    assert len(from_manifest) == 12
    assert {r.setup for r in from_manifest if r.subject == 3} == {"left", "right"}
    # a recording without its labels is an error naming it
    next(copy.glob("subject1/right/*_labels.csv")).unlink()
    with pytest.raises(ValueError, match="no labels file"):
        discover(copy)
    with pytest.raises(ValueError, match="no recordings"):
        discover(tmp_path / "copy" / "subject1" / "right")


def test_protocols_never_leak(tiny_corpus: Path) -> None:
    recs = {r.id: r for r in discover(tiny_corpus)}
    loso = folds(list(recs.values()), "loso")
    assert [f.name for f in loso] == ["subject1", "subject2", "subject3"]
    for f in loso:
        k = int(f.name.removeprefix("subject"))
        assert {recs[i].subject for i in f.test} == {k}
        assert k not in {recs[i].subject for i in (*f.train, *f.val)}
        assert all(recs[i].setup == "right" for i in (*f.train, *f.val, *f.test))
        assert set(f.train).isdisjoint(f.val)
        assert f.val
    for f in folds(list(recs.values()), "random", repeats=3):
        assert set(f.train).isdisjoint(f.test)
        assert set(f.val).isdisjoint(f.test)
        assert set(f.train).isdisjoint(f.val)
        assert len(f.train) + len(f.val) + len(f.test) == 9
    left = folds(list(recs.values()), "s5-left", repeats=2)
    assert len(left) == 2
    for f in left:
        assert {(recs[i].subject, recs[i].setup) for i in f.test} == {(3, "left")}
        assert 3 not in {recs[i].subject for i in (*f.train, *f.val)}
    right = folds(list(recs.values()), "s5-right", repeats=1)[0]
    assert {(recs[i].subject, recs[i].setup) for i in right.test} == {(3, "right")}
    # seeded
    assert folds(list(recs.values()), "random", seed=4) == folds(
        list(recs.values()), "random", seed=4
    )
    with pytest.raises(ValueError, match="protocol must be"):
        folds(list(recs.values()), "kfold")


def test_pipeline_round_trip_and_bad_input() -> None:
    p = Pipeline("tbr", tbr_crop=(227, 227)).with_normalisation([12.5], [30.0])
    q = Pipeline.from_dict(json.loads(json.dumps(p.to_dict())))
    assert q == p
    assert Pipeline("roi", filters=None).feature_shape == (4,)
    assert p.feature_shape == (227, 227)
    with pytest.raises(ValueError, match="version"):
        Pipeline.from_dict({**p.to_dict(), "version": 99})
    with pytest.raises(ValueError, match="unknown pipeline field"):
        Pipeline.from_dict({**p.to_dict(), "colour": 1})
    with pytest.raises(ValueError, match="kind"):
        Pipeline("hog")
    with pytest.raises(ValueError, match="divide"):
        Pipeline("tbr", step_us=30_001)
    with pytest.raises(ValueError, match="subsample"):
        Pipeline("roi", filters={"subsample": 3})


@settings(max_examples=25, deadline=None)
@given(
    kind=st.sampled_from(["roi", "tbr"]),
    filters=st.booleans(),
    cuts=st.lists(st.integers(0, 300_000), max_size=8),
)
def test_pipeline_stream_equals_steps(kind: str, filters: bool, cuts: list[int]) -> None:
    """Any packet split gives the whole recording's steps, with or without filters."""
    events = _place()
    pipe = Pipeline(kind) if filters else Pipeline(kind, filters=None)
    times, feats = pipe.steps(events)
    assert times[0] == events.t[0]
    assert len(times) == (events.t[-1] - events.t[0]) // 30_000 + 1
    assert np.array_equal(np.diff(times), np.full(len(times) - 1, 30_000))
    stream = pipe.stream()
    bounds = sorted({0, len(events), *(min(c, len(events)) for c in cuts)})
    parts = [stream.push(events[a:b]) for a, b in itertools.pairwise(bounds)]
    parts.append(stream.finish())
    np.testing.assert_array_equal(np.concatenate([a for a, _ in parts]), times)
    np.testing.assert_array_equal(np.concatenate([b for _, b in parts]), feats)


def _place() -> dmt22.Events:
    from helpers import EDAT24

    return dmt22.io.read(EDAT24 / "place_example_events.npy")


def test_stream_emits_steps_while_the_filters_remove_everything() -> None:
    """A quiet sensor (only noise the chain removes) still gives one step per 30 ms."""
    pipe = Pipeline("roi")
    stream = pipe.stream()
    # one isolated event per 10 ms on distant pixels: all removed by the chain
    t = np.arange(0, 300_000, 10_000)
    x = (t // 10_000 * 37) % 240
    y = (t // 10_000 * 53) % 180
    got = stream.push(dmt22.Events(x, y, t, np.ones(len(t), bool), 240, 180))
    assert stream.events_kept == 0
    assert got[0].tolist() == list(range(0, 270_000, 30_000))
    assert (got[1][:, 2] == 0).all()


def test_feature_cache(tiny_corpus: Path, tmp_path: Path) -> None:
    rec = discover(tiny_corpus)[0]
    store = FeatureStore(Pipeline("roi"), tmp_path / "cache")
    a = store.load(rec)
    assert len(list((tmp_path / "cache").iterdir())) == 1
    b = store.load(rec)
    np.testing.assert_array_equal(a.features, b.features)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert (a.labels >= 0).mean() > 0.95
    # another feature configuration is another entry, and gives other features
    c = FeatureStore(Pipeline("roi", filters=None), tmp_path / "cache").load(rec)
    assert len(list((tmp_path / "cache").iterdir())) == 2
    assert not np.array_equal(a.features, c.features)


def test_a_cache_entry_out_of_range_is_refused(tiny_corpus: Path, tmp_path: Path) -> None:
    from dmt22.errors import BadFileError
    from dmt22.labels import CLASSES

    rec = discover(tiny_corpus)[0]
    store = FeatureStore(Pipeline("roi"), tmp_path / "cache")
    good = store.entry(rec)
    labels = np.load(good.folder / "labels.npy")
    times = np.load(good.folder / "times.npy")
    # each entry broken one way, then restored
    broken = {
        "labels.npy": [
            np.where(np.arange(len(labels)) == 3, len(CLASSES), labels).astype(np.int8),
            np.where(np.arange(len(labels)) == 3, -2, labels).astype(np.int8),
            labels.astype(np.int64),
            labels[:-1],
        ],
        "times.npy": [times[::-1].copy(), times.astype(np.int32)],
    }
    for name, variants in broken.items():
        for bad in variants:
            np.save(good.folder / name, bad)
            with pytest.raises(BadFileError, match=name):
                store.entry(rec)
        np.save(good.folder / name, labels if name == "labels.npy" else times)
    np.testing.assert_array_equal(store.entry(rec).labels, labels)


def test_metrics_on_hand_made_predictions() -> None:
    t = [0, 0, 0, 1, 1, 2, -1, 4]
    p = [0, 0, 1, 1, 0, 2, 3, 4]
    m = metrics(t, p)
    assert m.accuracy == pytest.approx(5 / 7)
    # class 0: tp 2, predicted 3, true 3
    assert m.precision[0] == pytest.approx(2 / 3)
    assert m.recall[0] == pytest.approx(2 / 3)
    assert m.f1[0] == pytest.approx(2 / 3)
    assert m.precision[1] == pytest.approx(1 / 2)
    assert m.recall[1] == pytest.approx(1 / 2)
    assert m.f1[2] == 1.0
    assert m.f1[4] == 1.0
    # Hold (3) never occurs (its step had no label) and is never predicted on a labelled step
    assert math.isnan(m.f1[3])
    assert math.isnan(m.precision[3])
    assert math.isnan(m.recall[3])
    assert m.macro_f1 == pytest.approx((2 / 3 + 1 / 2 + 1 + 1) / 4)
    assert m.confusion[0] == (2, 1, 0, 0, 0)
    assert m.confusion[1] == (1, 1, 0, 0, 0)
    assert m.support == (3, 2, 1, 0, 1)
    # a class predicted but never true: precision 0, recall NaN, F1 0
    m2 = metrics([0, 0], [0, 1])
    assert m2.precision[1] == 0.0
    assert math.isnan(m2.recall[1])
    assert m2.f1[1] == 0.0
    with pytest.raises(ValueError, match="shape"):
        metrics([0], [0, 1])
    with pytest.raises(ValueError, match="class indices"):
        metrics([0], [7])


def test_segments_of() -> None:
    assert segments_of([1, 1, 2, 2, 2, 0], [0, 30, 60, 90, 120, 150], 30) == [
        (1, 0, 60),
        (2, 60, 150),
        (0, 150, 180),
    ]
    assert segments_of([], [], 30) == []


def test_a_layout_corpus_whose_subject_folder_leads_outside_is_refused(tmp_path: Path) -> None:
    """Without corpus.json, a symlinked subject folder out of the corpus is refused, as a
    corpus.json entry leading out is (it was read)."""
    ev = dmt22.Events([1, 2], [1, 2], [0, 10], [True, False])
    outside = tmp_path / "outside" / "right"
    outside.mkdir(parents=True)
    dmt22.io.write(outside / "place_1.npz", ev)
    (outside / "place_1_labels.csv").write_text("label,start_us,end_us\nPlace,0,10\n")
    root = tmp_path / "corpus"
    (root / "subject1" / "right").mkdir(parents=True)
    dmt22.io.write(root / "subject1" / "right" / "place_1.npz", ev)
    (root / "subject1" / "right" / "place_1_labels.csv").write_text(
        "label,start_us,end_us\nPlace,0,10\n"
    )
    assert len(discover(root)) == 1
    (root / "subject2").symlink_to(tmp_path / "outside")
    with pytest.raises(BadFileError, match="leads outside"):
        discover(root)
