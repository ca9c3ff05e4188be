"""Regressions of the fifth review's findings on what the commands write (B1, B2, B5, B6, B8).

- B8: two outputs of one command that name one file (``--publish jsonl:X`` twice under two
  spellings, ``mcap:`` twice, ``-o X`` with ``--publish jsonl:X``, ``features -o F --plot F``)
  are refused in one line before anything starts (each writer said it wrote everything and
  the file held neither copy whole). ``/dev/null`` twice still works.
- B6: a file name that is not UTF-8 is refused in one line ("file names must be UTF-8") at
  the one way in and out (``io.open``, ``_paths``, ``_atomic``) in every command (``view`` and
  ``denoise-bench`` ended in exit 70); denoise-bench writes its outputs all or none (it left
  results.json without report.md).
- B1: ``synth --duration-s`` below 1 ms per scripted primitive is refused by the option's type
  (it failed half-way); every duration the type accepts gives non-empty label segments; a synth
  that fails over an old corpus leaves it as it was (it left a manifest over other files).
- B2: synth never writes through a planted symlinked subject or setup folder.
- B5: denoise-bench refuses a recording given twice (by resolved path) and a method, subsample
  or shot rate given twice (each was scored and counted twice); two files of one name are
  told apart in results.json.

CLI cases run in a child under an address-space limit (``RLIMIT_AS``, 2 GiB).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.events import Events
from dmt22.synth import write_corpus
from helpers import edat24_path, one_error_line, require, run_cli

BAD = "r06\udcff"  # the name b"r06\xff" as Python gives it (a legal Linux file name)


def _recording(path: Path) -> Path:
    """A two-event recording at `path` (1 s long)."""
    dmt22.io.write(
        path,
        Events(
            x=np.zeros(2, np.uint16),
            y=np.zeros(2, np.uint16),
            t=np.array([0, 1_000_000]),
            p=np.ones(2, bool),
        ),
    )
    return path


# ---------------------------------------------------------------- B8: two outputs, one file


@pytest.mark.parametrize(
    "outputs",
    [
        ["--publish", "jsonl:o.jsonl", "--publish", "jsonl:./o.jsonl"],
        ["--publish", "mcap:o.mcap", "--publish", "mcap:o.mcap"],
        ["-o", "o.csv", "--publish", "jsonl:o.csv"],
        ["-o", "o.csv", "--publish", "jsonl:sub/../o.csv"],
    ],
)
def test_classify_outputs_naming_one_file_are_refused(tmp_path: Path, outputs: list[str]) -> None:
    require("onnxruntime", "dmt22[onnx]")
    (tmp_path / "sub").mkdir()
    args = ["classify", "builtin:rn-roi", str(edat24_path("pick")), "--stream", *outputs]
    proc = run_cli(args, tmp_path)
    assert "name the same file" in one_error_line(proc, "classify")  # before: "sent 47 of 47"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sub"]  # nothing written


def test_live_outputs_naming_one_file_are_refused_before_listening(tmp_path: Path) -> None:
    args = ["live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "0.1"]
    proc = run_cli([*args, "-o", "x.csv", "--publish", "jsonl:./x.csv"], tmp_path)
    assert "name the same file" in one_error_line(proc, "live")
    proc = run_cli([*args, "--view-save", "v.rrd", "--publish", "jsonl:v.rrd"], tmp_path)
    assert "name the same file" in one_error_line(proc, "live")


def test_features_output_and_plot_naming_one_file_are_refused(tmp_path: Path) -> None:
    args = ["features", str(edat24_path("pick")), "--kind", "roi", "-o", "f.png"]
    proc = run_cli([*args, "--plot", "./f.png"], tmp_path)
    assert "name the same file" in one_error_line(proc, "features")
    assert not (tmp_path / "f.png").exists()


def test_outputs_through_a_linked_folder_are_one_file_and_dev_null_is_many(
    tmp_path: Path,
) -> None:
    from dmt22.cli.options import distinct_outputs, publish_files

    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(Dmt22Error, match="name the same file"):
        distinct_outputs(("-o", tmp_path / "real" / "a.csv"), ("--plot", tmp_path / "link/a.csv"))
    # a symlink AT a name is replaced, not followed: it is a file of its own
    (tmp_path / "b.csv").symlink_to(tmp_path / "a.csv")
    distinct_outputs(("-o", tmp_path / "a.csv"), ("--plot", tmp_path / "b.csv"))
    distinct_outputs(("-o", "/dev/null"), *publish_files(["jsonl:/dev/null", "jsonl:-"]))
    distinct_outputs(*publish_files(["jsonl:-", "jsonl:-", "udp://h:1"]))


# ---------------------------------------------------------------- B6: names that are not UTF-8


@pytest.mark.parametrize(
    "case",
    [
        "view BAD.npz --save ok.rrd",
        "view ok.npz --save BAD.rrd",
        "denoise-bench BAD.npz -o dn --methods chain --no-figures --quiet --shot-hz 1",
        "denoise-bench ok.npz -o BAD.dn --methods chain --no-figures --quiet --shot-hz 1",
        "info BAD.npz",
        "filter ok.npz -o BAD.npz",
        "filter BAD.npz -o out.npz",
        "features ok.npz --kind roi -o BAD.f.npz",
        "render ok.npz -o BAD.mp4",
        "synth BAD.s --subjects 1 --takes 1 --duration-s 0.1",
        "synth --preview BAD.png --duration-s 0.1",
    ],
)
def test_a_name_that_is_not_utf8_is_one_line_in_every_command(tmp_path: Path, case: str) -> None:
    if case.startswith(("view", "render")):
        require("rerun" if case.startswith("view") else "imageio_ffmpeg", "dmt22[view]")
    if "--preview" in case:
        require("matplotlib", "matplotlib")
    _recording(tmp_path / "ok.npz")
    os.link(tmp_path / "ok.npz", tmp_path / f"{BAD}.npz")
    before = set(os.listdir(tmp_path))
    args = [a.replace("BAD", BAD) for a in case.split()]
    proc = run_cli(args, tmp_path)
    line = one_error_line(proc, args[0])  # before: exit 70 (view, denoise-bench)
    assert "r06\\xff" in line, line
    assert "file names must be UTF-8" in line, line
    assert set(os.listdir(tmp_path)) == before  # nothing written


def test_the_api_refuses_a_name_that_is_not_utf8(tmp_path: Path) -> None:
    _recording(tmp_path / "ok.npz")
    with pytest.raises(BadFileError, match="file names must be UTF-8"):
        dmt22.io.read(tmp_path / f"{BAD}.npz")
    with pytest.raises(BadFileError, match="file names must be UTF-8"):
        dmt22.io.write(tmp_path / f"{BAD}.npz", dmt22.io.read(tmp_path / "ok.npz"))
    with pytest.raises(BadFileError, match="file names must be UTF-8"):
        dmt22.io.read(os.fsencode(tmp_path) + b"/r06\xff.npz")  # type: ignore[arg-type]
    assert os.listdir(tmp_path) == ["ok.npz"]


def test_denoise_bench_writes_its_outputs_all_or_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dmt22.denoise import bench

    rec = _recording(tmp_path / "x.npz")
    out = tmp_path / "dn"
    kw = {"methods": ["chain"], "subsamples": [2], "shot_hz": [1.0], "figures": False}
    bench.run([rec], out, progress=False, **kw)  # type: ignore[arg-type]
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(old) == ["report.md", "results.json"]

    def broken(*args: object, **kwargs: object) -> str:
        raise RuntimeError("the report failed")

    monkeypatch.setattr(bench, "report", broken)
    with pytest.raises(RuntimeError):
        bench.run([rec], out, progress=False, seed=1, **kw)  # type: ignore[arg-type]
    # before: a new results.json beside the old report.md
    assert {p.name: p.read_bytes() for p in out.iterdir()} == old


# ---------------------------------------------------------------- B1: short synth recordings


@pytest.mark.parametrize("duration", ["0.01", "1e-6", "0.0125"])
def test_synth_refuses_a_duration_too_short_before_writing(tmp_path: Path, duration: str) -> None:
    proc = run_cli(["synth", "out", "--duration-s", duration, "--subjects", "1"], tmp_path)
    assert "--duration-s" in one_error_line(proc, "synth", status=2)  # before: half a corpus
    assert not (tmp_path / "out").exists()
    with pytest.raises(Dmt22Error, match="too short"):
        write_corpus(tmp_path / "api", subjects=1, duration_s=float(duration))
    assert not (tmp_path / "api").exists()


@pytest.mark.parametrize("duration", [0.013, 0.0135, 0.0149, 0.02, 0.051, 0.1])
def test_every_duration_the_type_accepts_gives_labels_the_writer_takes(duration: float) -> None:
    from dmt22.synth import scene

    assert duration >= scene.MIN_DURATION_S
    rng = np.random.default_rng(3)
    subject = scene.Subject.make(1, rng)
    for obj in scene.OBJECTS:
        for setup in scene.SETUPS:
            for bench in (None, scene.Bench.draw(1, 0)):
                rec = scene.make_recording(
                    subject, setup, obj, 1, seed=0, duration_s=duration, bench=bench
                )
                assert all(s.end_us > s.start_us for s in rec.labels), (obj, rec.labels)


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_a_synth_that_fails_over_an_old_corpus_leaves_it_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dmt22.synth import scene

    root = tmp_path / "c"
    scene.write_corpus(root, subjects=1, takes=1, duration_s=0.2, threads=1)
    old = _files(root)
    calls = []
    real = scene.write_labels

    def failing(*args: object, **kwargs: object) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise Dmt22Error("the third label file failed")
        real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(scene, "write_labels", failing)
    with pytest.raises(Dmt22Error, match="third"):
        scene.write_corpus(root, subjects=1, takes=1, duration_s=0.1, threads=1)
    assert _files(root) == old  # before: new recordings under the old corpus.json
    assert sorted(os.listdir(root)) == ["corpus.json", "subject1"]  # no staging folder left
    monkeypatch.setattr(scene, "write_labels", real)
    scene.write_corpus(root, subjects=1, takes=1, duration_s=0.1, threads=1)
    manifest = json.loads((root / "corpus.json").read_text())
    assert {r["duration_s"] for r in manifest["recordings"]} == {0.1}
    assert dmt22.io.read(root / manifest["recordings"][0]["path"]).t[-1] < 100_000


# ---------------------------------------------------------------- B2: planted synth folders


def test_synth_never_writes_through_a_planted_subject_folder(tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    root = tmp_path / "c"
    root.mkdir()
    (root / "subject1").symlink_to(outside)
    proc = run_cli(
        ["synth", "c", "--subjects", "1", "--takes", "1", "--duration-s", "0.1"], tmp_path
    )
    assert "a symlink" in one_error_line(proc, "synth")  # before: 12 files written outside
    assert os.listdir(outside) == []
    assert sorted(os.listdir(root)) == ["subject1"]


def test_synth_replaces_a_subject_folder_with_a_planted_setup_link(tmp_path: Path) -> None:
    from dmt22.learn.corpus import discover

    outside = tmp_path / "outside"
    outside.mkdir()
    root = tmp_path / "c"
    (root / "subject1").mkdir(parents=True)
    (root / "subject1" / "right").symlink_to(outside)
    write_corpus(root, subjects=1, takes=1, duration_s=0.1, threads=1)
    assert os.listdir(outside) == []  # before: written through the link
    assert not (root / "subject1" / "right").is_symlink()
    assert len(discover(root)) == 6


# ---------------------------------------------------------------- B5: one recording, counted once


@pytest.mark.parametrize(
    ("extra", "status", "message"),
    [
        (["./dA/x.npz"], 1, "recording dA/x.npz is given twice; give each recording once"),
        (["--methods", "chain,chain"], 1, "methods: 'chain' given twice"),
        (["--shot-hz", "1,1.0"], 2, "1.0 given twice"),
        (["--subsample", "2,2"], 2, "2 given twice"),
    ],
)
def test_denoise_bench_counts_each_recording_once(
    tmp_path: Path, extra: list[str], status: int, message: str
) -> None:
    (tmp_path / "dA").mkdir()
    _recording(tmp_path / "dA" / "x.npz")
    args = ["denoise-bench", "dA/x.npz", *extra, "-o", "dn", "--no-figures", "--quiet"]
    if "--methods" not in extra:
        args += ["--methods", "chain"]
    proc = run_cli(args, tmp_path)
    assert message in one_error_line(proc, "denoise-bench", status)  # before: "2 recordings"
    assert not (tmp_path / "dn").exists()


def test_a_link_to_a_recording_is_the_same_recording(tmp_path: Path) -> None:
    from dmt22.denoise import bench

    rec = _recording(tmp_path / "x.npz")
    (tmp_path / "y.npz").symlink_to(rec)
    with pytest.raises(Dmt22Error, match="the same as"):
        bench.plan([rec, tmp_path / "y.npz"])


def test_two_files_of_one_name_are_told_apart(tmp_path: Path) -> None:
    from dmt22.denoise import bench

    for d in ("dA", "dB"):
        (tmp_path / d).mkdir()
        _recording(tmp_path / d / "x.npz")
    names = [n for n, *_ in bench.plan([tmp_path / "dA/x.npz", tmp_path / "dB/x.npz"])]
    assert len(set(names)) == 2  # before: both "x"
    assert [n for n, *_ in bench.plan([tmp_path / "dA/x.npz"])] == ["x"]
