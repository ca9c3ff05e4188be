"""The synthetic corpus: determinism, layout, labels, event counts, origins."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22 import synth
from dmt22.cli import main
from dmt22.labels import read_labels


def subject(k: int = 1) -> synth.Subject:
    return synth.Subject.make(k, np.random.default_rng(k))


def test_recordings_are_deterministic_and_seeds_differ() -> None:
    a = synth.make_recording(subject(), "right", "wii_remote", 1, seed=3, duration_s=4)
    b = synth.make_recording(subject(), "right", "wii_remote", 1, seed=3, duration_s=4)
    c = synth.make_recording(subject(), "right", "wii_remote", 1, seed=4, duration_s=4)
    assert a.events.equals(b.events)
    np.testing.assert_array_equal(a.origin, b.origin)
    assert not a.events.equals(c.events)


@pytest.mark.slow
def test_a_full_recording_lands_in_the_papers_range() -> None:
    rec = synth.make_recording(subject(2), "right", "hard_disk_drive", 1, seed=0)
    assert 500_000 <= len(rec.events) <= 900_000
    counts = np.bincount(rec.origin, minlength=6)
    assert counts[0] > 100_000  # the hand moves
    assert all(counts[1:] > 0)  # every kind of noise is there
    assert rec.events.duration_us <= 25_000_000
    # the signal is where the hand works, ON and OFF both
    sig = rec.origin == 0
    assert 0.25 < rec.events.p[sig].mean() < 0.75


def test_labels_cover_the_recording_and_follow_the_script() -> None:
    for obj in synth.OBJECTS:
        rec = synth.make_recording(subject(), "right", obj, 2, seed=1, duration_s=10)
        segs = rec.labels
        assert segs[0].start_us == 0
        assert segs[-1].end_us == 10_000_000
        assert all(a.end_us == b.start_us for a, b in itertools.pairwise(segs))
        assert [s.label for s in segs] == [p for p, _ in synth.SCRIPTS[obj]]
    assert len(synth.SCRIPTS["wii_remote"]) == 13


def test_idle_is_motionless_and_the_left_setup_mirrors() -> None:
    rec = synth.make_recording(subject(), "right", "wii_remote", 1, seed=2, duration_s=10)
    idle = rec.labels[0]
    # no signal while idle (the last step's events belong to the motion that starts after it)
    end = idle.end_us - synth.STEP_US
    window = (rec.events.t >= idle.start_us + 200_000) & (rec.events.t <= end)
    assert (rec.origin[window] == 0).sum() == 0
    left = synth.make_recording(subject(), "left", "wii_remote", 1, seed=2, duration_s=10)
    sig_r = rec.events.x[rec.origin == 0].mean()
    sig_l = left.events.x[left.origin == 0].mean()
    assert sig_r > 120 > sig_l


def test_corpus_layout_manifest_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "corpus"
    assert (
        main(
            [
                "synth",
                str(root),
                "--subjects",
                "2",
                "--takes",
                "1",
                "--duration-s",
                "2",
                "--threads",
                "2",
            ]
        )
        == 0
    )
    assert "wrote 9 recordings" in capsys.readouterr().out
    manifest = json.loads((root / "corpus.json").read_text())
    assert len(manifest["recordings"]) == 9  # 2 subjects, the last also left-sided, 3 objects
    assert manifest["classes"] == ["PickUp", "Place", "Screw", "Hold", "Idle"]
    assert sorted(p.name for p in (root / "subject2").iterdir()) == ["left", "right"]
    for entry in manifest["recordings"]:
        events = dmt22.io.read(root / entry["path"])
        assert len(events) == entry["events"]
        with np.load(root / entry["path"]) as data:
            assert data["origin"].shape == events.t.shape
            assert data["origin"].max() <= 5
        segs = read_labels(root / entry["labels"])
        assert segs[0].start_us == 0
        assert segs[-1].end_us == 2_000_000
    again = tmp_path / "again"
    synth.write_corpus(again, subjects=2, takes=1, duration_s=2, threads=1)
    first = manifest["recordings"][4]["path"]
    assert dmt22.io.read(again / first).equals(dmt22.io.read(root / first))


def test_preview_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fig = tmp_path / "p.png"
    assert main(["synth", "--preview", str(fig), "--duration-s", "6"]) == 0
    assert fig.read_bytes()[:4] == b"\x89PNG"
    assert fig.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out
    assert main(["synth"]) == 1
    assert "--preview" in capsys.readouterr().err


def test_aedat2_corpus_matches_the_npz_one(tmp_path: Path) -> None:
    a = synth.write_corpus(tmp_path / "a", subjects=1, takes=1, duration_s=2, format="aedat2")
    b = synth.write_corpus(tmp_path / "b", subjects=1, takes=1, duration_s=2)
    ma = json.loads((a / "corpus.json").read_text())["recordings"][0]
    mb = json.loads((b / "corpus.json").read_text())["recordings"][0]
    assert dmt22.io.read(a / ma["path"]).equals(dmt22.io.read(b / mb["path"]))
    with np.load(b / mb["path"]) as data:
        np.testing.assert_array_equal(np.load(a / ma["origin"]), data["origin"])
    with pytest.raises(ValueError, match="format must be"):
        synth.write_corpus(tmp_path / "c", subjects=1, takes=1, duration_s=1, format="csv")


def test_the_full_plan_is_72_recordings_with_subject_5_on_both_setups() -> None:
    plan = list(synth.corpus_plan())
    assert len(plan) == 72
    assert {setup for k, setup, _, _ in plan if k == 5} == {"right", "left"}
    assert {setup for k, setup, _, _ in plan if k < 5} == {"right"}
    assert len({(k, s, o, t) for k, s, o, t in plan}) == 72


def test_noise_statistics_within_the_documented_ranges() -> None:
    # the calibration table: an idle stretch gives ~14 k events/s, about 70 % ON, most pixels
    # silent (EDAT24 idle: 15.7 k events/s, 69 % ON)
    rec = synth.make_recording(subject(), "right", "wii_remote", 1, seed=0, duration_s=6)
    idle = rec.labels[0]
    sel = (rec.events.t >= 200_000) & (rec.events.t < idle.end_us - synth.STEP_US)
    rate = sel.sum() / ((idle.end_us - synth.STEP_US - 200_000) / 1e6)
    assert 11_000 < rate < 17_000
    assert 0.6 < rec.events.p[sel].mean() < 0.8
