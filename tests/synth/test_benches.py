"""Varied benches: the default corpus unchanged to the byte, benches deterministic and distinct."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22 import synth
from dmt22.cli import main
from dmt22.learn.corpus import discover
from dmt22.synth.bench import view
from hypothesis import given, settings
from hypothesis import strategies as st

# Hashes of the default corpus taken from the generator before benches existed (main at
# 7cb673e): the paper's table rests on this corpus, so it must not move by a byte.
DEFAULT_RECORDING = (933_802, "a544430b73c706d34486a535309044b272ffcb7d5a2f3a254d9ba5f9a1f98718")
SMALL_MANIFEST = "ba61fb36f388952c0324c5c2a1ddf5d921842e8debd726b217dc7cdfef325563"
SMALL_NPZ = "40b5457db1a64ef4e617f17ae70617348af6267568d7870f77ab2ae9a50963a3"
SMALL_LABELS = "de23ac9df0e5deb541a5efb73e15bde9737e58ffc8fecf6ba45483ec6312a6de"


def digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def files_digest(root: Path, suffix: str) -> str:
    files = sorted(p for p in root.rglob(f"*{suffix}") if p.is_file())
    return hashlib.sha256(b"".join(p.read_bytes() for p in files)).hexdigest()


@pytest.mark.slow
def test_the_default_recording_is_byte_for_byte_what_it_was() -> None:
    subject = synth.Subject.make(1, np.random.default_rng([0, 99]))
    rec = synth.make_recording(subject, "right", "wii_remote", 1, seed=0)
    e = rec.events
    assert (len(e), digest(e.x, e.y, e.t, e.p, rec.origin)) == DEFAULT_RECORDING


def test_the_default_corpus_files_are_byte_for_byte_what_they_were(tmp_path: Path) -> None:
    root = synth.write_corpus(tmp_path / "c", subjects=2, takes=1, duration_s=2, threads=2)
    assert hashlib.sha256((root / "corpus.json").read_bytes()).hexdigest() == SMALL_MANIFEST
    assert files_digest(root, ".npz") == SMALL_NPZ
    assert files_digest(root, ".csv") == SMALL_LABELS


def test_a_varied_corpus_names_each_recordings_bench_and_reads_back(tmp_path: Path) -> None:
    root = synth.write_corpus(
        tmp_path / "v", subjects=2, takes=1, duration_s=2, benches=2, seed=5, threads=2
    )
    manifest = json.loads((root / "corpus.json").read_text())
    recs = manifest["recordings"]
    # per bench: 2 subjects, the last also left-sided, 3 objects: 9 recordings
    assert len(recs) == 18
    assert sorted({r["bench"] for r in recs}) == [1, 2]
    assert {r["subject"] for r in recs if r["bench"] == 1} == {1, 2}
    assert {r["subject"] for r in recs if r["bench"] == 2} == {3, 4}
    assert {r["subject"] for r in recs if r["setup"] == "left"} == {2, 4}
    assert sorted(manifest["benches"]) == ["1", "2"]
    assert "noise" not in manifest
    assert manifest["benches"]["1"] == synth.Bench.draw(1, 5).to_dict()
    # every existing reader takes it: discover lists 18 distinct ids, each file reads
    found = discover(root)
    assert len(found) == 18
    for r in recs:
        events = dmt22.io.read(root / r["path"])
        assert len(events) == r["events"]
        assert events.t[-1] < 2_000_000
    # deterministic for the seed, another seed another corpus
    again = synth.write_corpus(
        tmp_path / "w", subjects=2, takes=1, duration_s=2, benches=2, seed=5, threads=1
    )
    assert (again / "corpus.json").read_bytes() == (root / "corpus.json").read_bytes()
    assert files_digest(again, ".npz") == files_digest(root, ".npz")
    other = synth.write_corpus(tmp_path / "x", subjects=1, takes=1, duration_s=2, benches=1)
    assert files_digest(other, ".npz") != files_digest(root, ".npz")
    with pytest.raises(ValueError, match="benches"):
        synth.write_corpus(tmp_path / "y", benches=-1)


def test_benches_differ_in_every_respect() -> None:
    a, b = synth.Bench.draw(1, 0), synth.Bench.draw(2, 0)
    assert synth.Bench.draw(1, 0) == a
    for f in dataclasses.fields(synth.Bench):
        if f.name not in ("index", "mirror"):
            assert getattr(a, f.name) != getattr(b, f.name), f.name
    drawn = [synth.Bench.draw(k, 3) for k in range(1, 41)]
    assert 5 < sum(d.mirror for d in drawn) < 35
    assert all(0.8 <= d.scale <= 1.25 and abs(d.rotation) <= 0.14 for d in drawn)
    assert all(0.02 <= d.noise["leak_hz"] <= 0.15 for d in drawn)


def identity(**changes: object) -> synth.Bench:
    base = synth.Bench.draw(1, 0)
    return dataclasses.replace(
        base, **{"shift": (0.0, 0.0), "scale": 1.0, "rotation": 0.0, "mirror": False, **changes}
    )


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-30, 30),
    st.floats(-30, 30),
    st.floats(0.5, 2.0),
    st.floats(-0.3, 0.3),
    st.booleans(),
)
def test_the_camera_moves_points_and_scales_lengths(
    sx: float, sy: float, scale: float, rotation: float, mirror: bool
) -> None:
    rng = np.random.default_rng(1)
    shapes = rng.uniform(0, 200, (5, 16)).astype(np.float32)
    moved = shapes.copy()
    bench = identity(shift=(sx, sy), scale=scale, rotation=rotation, mirror=mirror)
    view(moved, bench, 240, 180)
    # distances between the hand and the object scale by `scale`, whatever the rest
    d0 = np.hypot(shapes[:, 0] - shapes[:, 10], shapes[:, 1] - shapes[:, 11])
    d1 = np.hypot(moved[:, 0] - moved[:, 10], moved[:, 1] - moved[:, 11])
    np.testing.assert_allclose(d1, scale * d0, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(moved[:, 2], scale * shapes[:, 2], rtol=1e-6)
    # the centre of the sensor goes to centre + shift (the reference, one point by hand)
    centre = np.zeros((1, 16), np.float32)
    centre[0, [0, 1]] = 119.5, 89.5
    view(centre, bench, 240, 180)
    np.testing.assert_allclose(centre[0, [0, 1]], [119.5 + sx, 89.5 + sy], atol=1e-3)
    # an angle turns by the rotation (and mirrors to pi - angle)
    a = float(shapes[0, 4])
    want = (math.pi - a if mirror else a) + rotation
    assert math.isclose(float(moved[0, 4]), want, abs_tol=1e-4)


def test_a_mirrored_bench_flips_x_and_the_identity_leaves_shapes_alone() -> None:
    shapes = np.random.default_rng(2).uniform(0, 200, (4, 16)).astype(np.float32)
    same = shapes.copy()
    view(same, identity(), 240, 180)
    np.testing.assert_allclose(same, shapes, atol=1e-4)
    flipped = shapes.copy()
    view(flipped, identity(mirror=True), 240, 180)
    np.testing.assert_allclose(flipped[:, 0], 239 - shapes[:, 0], atol=1e-4)
    np.testing.assert_allclose(flipped[:, 1], shapes[:, 1], atol=1e-4)


def test_a_bench_recording_fires_across_its_hand_more_than_the_default(tmp_path: Path) -> None:
    bench = synth.Bench.draw(1, 0)
    subject = synth.Subject.make(1, np.random.default_rng(0))
    plain = synth.make_recording(subject, "right", "screwdriver", 1, seed=0, duration_s=5)
    rich = synth.make_recording(
        subject, "right", "screwdriver", 1, seed=0, duration_s=5, bench=bench
    )
    assert rich.meta["bench"] == 1
    assert "bench" not in plain.meta

    # the hand's texture passes over each pixel it sweeps: many more events per signal pixel
    # (measured 41 against 24 for this pair), not only the outline's few
    def per_pixel(r: synth.Recording) -> float:
        s = r.origin == 0
        pixels = r.events.y[s].astype(np.int64) * 240 + r.events.x[s]
        return float(s.sum()) / len(np.unique(pixels))

    assert per_pixel(rich) > 1.4 * per_pixel(plain)
    assert [s.label for s in rich.labels] == [s.label for s in plain.labels]


def test_the_cli_writes_a_varied_corpus(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "benches"
    argv = ["synth", str(out), "--benches", "1", "--subjects", "1", "--takes", "1"]
    assert main([*argv, "--duration-s", "2", "--threads", "1"]) == 0
    assert "wrote 6 recordings" in capsys.readouterr().out
    manifest = json.loads((out / "corpus.json").read_text())
    assert {r["bench"] for r in manifest["recordings"]} == {1}
    assert main(["synth", str(tmp_path / "bad"), "--benches", "-1"]) == 1
    assert "--benches" in capsys.readouterr().err
