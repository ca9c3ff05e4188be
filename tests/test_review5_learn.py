"""Regressions of the third review's "noted, not counted" list (the learning side) and of a
review of ``dmt22 demo``.

- ``evaluate``: ``config.method`` and ``config.protocol`` of ``run.json`` are names training
  knows (others, such as a method ``"x | y\\n# pwned"``, broke report.md's table: a
  BadFileError naming run.json now); free text the report writes (a run's path) is escaped
  markdown, and figure titles (a test recording's id) are never parsed as matplotlib math.
- A run's ``predictions.npz``, ``best.pt``, ``last.pt`` or ``run.json`` that is a FIFO,
  socket or folder is a BadFileError naming it ("not a regular file"), not a fold "not
  finished" (``_paths.is_regular``, for evaluate, export, train --resume and a grid).
- ``train``: a ``classes`` list in corpus.json other than the classes trained (in their
  order) is a BadFileError naming corpus.json (it was ignored).
- ``evaluate RUN RUN`` (the same folder twice, by another spelling or a symlink) is refused
  in one line (it pooled the run twice).

The evaluate cases need no torch and run under an address-space limit (``RLIMIT_AS``,
2 GiB); the train and export cases use copies of the session's corpus and trained run.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dmt22.errors import BadFileError
from helpers import one_error_line, require, run_cli

_TESTS = {"subject1": ["s1_a", "s1_b"], "subject2": ["s2_a"]}


def _predictions(path: Path, ids: list[str], lengths: list[int]) -> None:
    """Write a predictions.npz as training does: steps 30 ms apart per recording."""
    n = sum(lengths)
    rng = np.random.default_rng(len(ids))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        ids=np.array(ids),
        offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        times=np.concatenate([np.arange(k, dtype=np.int64) * 30_000 for k in [0, *lengths]]),
        labels=rng.integers(0, 5, n).astype(np.int8),
        probabilities=rng.dirichlet(np.ones(5), n).astype(np.float32),
    )


def _run(root: Path, tests: dict[str, list[str]] | None = None, **config: Any) -> Path:
    """A run folder of two folds, as training leaves it (run.json and predictions.npz)."""
    tests = tests or _TESTS
    info = {
        "config": {"method": "rn-roi", "protocol": "loso", "filters": False, "seed": 0, **config},
        "folds": [{"name": n, "test": ids} for n, ids in tests.items()],
    }
    root.mkdir(parents=True, exist_ok=True)
    (root / "run.json").write_text(json.dumps(info))
    for name, ids in tests.items():
        _predictions(root / name / "predictions.npz", ids, [7] * len(ids))
    return root


# ---------------------------------------------------------------- 1. report.md injection

HOSTILE_NAMES = ["x | y\n# pwned", "<script>alert(1)</script>", "rn-roi\n", "RN-ROI", "", 7]


@pytest.mark.parametrize("key", ["method", "protocol"])
@pytest.mark.parametrize("value", HOSTILE_NAMES)
def test_a_method_or_protocol_training_does_not_know_is_refused(
    tmp_path: Path, key: str, value: Any
) -> None:
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "run", **{key: value})
    with pytest.raises(BadFileError, match=f"config.{key} must be one of") as e:
        load_run(run)  # before: written into report.md as it is
    assert e.value.path == str(run / "run.json")


def test_evaluate_of_a_markdown_method_is_one_line(tmp_path: Path) -> None:
    run = _run(tmp_path / "run", method="x | y\n# pwned")
    out = tmp_path / "out"
    proc = run_cli(["evaluate", str(run), "--no-plots", "-o", str(out)], tmp_path)
    assert "run.json: config.method must be one of rn-roi, lrcn-tbr" in one_error_line(
        proc, "evaluate"
    )
    assert not out.exists()


@pytest.mark.parametrize("protocol", ["loso", "random", "s5-left", "s5-right", "all"])
def test_every_protocol_training_writes_is_evaluated(tmp_path: Path, protocol: str) -> None:
    from dmt22.learn.evaluate import load_run

    assert load_run(_run(tmp_path / "run", method="lrcn-tbr", protocol=protocol)).per_fold


def test_md_text_shows_text_as_it_is() -> None:
    from dmt22.learn.report import md_text

    assert md_text("runs/seed0") == r"runs/seed0"
    assert md_text("a|b\n# c") == r"a\|b\u000a\# c"
    assert md_text("<b>&`x`") == r"&lt;b&gt;&amp;\`x\`"
    assert "\n" not in md_text("a\nb\r\tc")


def test_the_report_escapes_free_text(tmp_path: Path) -> None:
    require("matplotlib", "dmt22[plot]")
    tests = {"subject1": ["$\\frac$ <b>"], "subject2": ["s2_a"]}
    run = _run(tmp_path / "a|b`c` [x](y) #", tests)
    out = tmp_path / "out"
    proc = run_cli(["evaluate", str(run), "-o", str(out)], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]  # before: matplotlib's math parser, exit 70
    report = (out / "report.md").read_text()
    line = next(line for line in report.splitlines() if line.startswith("- rn-roi"))
    assert line.endswith(r"a\|b\`c\` \[x\]\(y\) \#"), line
    assert (out / "timeline.png").is_file()


# ---------------------------------------------------------------- 2. special files in a run


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _folder(path: Path) -> None:
    path.mkdir()


@pytest.fixture
def _socket_maker() -> Iterator[Callable[[Path], None]]:
    held: list[socket.socket] = []

    def make(path: Path) -> None:
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
        held.append(s)

    yield make
    for s in held:
        s.close()


@pytest.fixture(params=["fifo", "socket", "folder"])
def special(request: pytest.FixtureRequest, _socket_maker: Any) -> Callable[[Path], None]:
    """Make a special file (a FIFO, a bound socket, a folder) at a path."""
    return {"fifo": _fifo, "socket": _socket_maker, "folder": _folder}[request.param]  # type: ignore[no-any-return]


def _replace(path: Path, special: Callable[[Path], None]) -> None:
    path.unlink()
    special(path)


def test_predictions_that_are_not_a_regular_file_are_refused_by_name(
    tmp_path: Path, special: Callable[[Path], None]
) -> None:
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "r")
    path = run / "subject2" / "predictions.npz"
    _replace(path, special)
    with pytest.raises(BadFileError, match="not a regular file") as e:
        load_run(run)  # before: "fold(s) subject2 not finished"
    assert e.value.path == str(path)


def test_a_run_json_that_is_not_a_regular_file_is_refused(
    tmp_path: Path, special: Callable[[Path], None]
) -> None:
    from dmt22.learn.checkpoint import fold_checkpoint
    from dmt22.learn.evaluate import load_run

    run = _run(tmp_path / "r")
    _replace(run / "run.json", special)
    for read in (load_run, fold_checkpoint):
        with pytest.raises(BadFileError, match="not a regular file") as e:
            read(run)  # before: "not a run folder (no run.json)"
        assert e.value.path == str(run / "run.json")


def test_evaluate_of_a_fifo_fold_is_one_line(tmp_path: Path) -> None:
    run = _run(tmp_path / "r")
    path = run / "subject1" / "predictions.npz"
    _replace(path, _fifo)
    proc = run_cli(["evaluate", str(run), "--no-plots", "-o", str(tmp_path / "o")], tmp_path)
    line = one_error_line(proc, "evaluate")
    assert f"{path}: not a regular file" in line, line


def test_export_of_a_best_pt_that_is_not_a_regular_file_is_refused(
    tmp_path: Path, special: Callable[[Path], None]
) -> None:
    from dmt22.learn.checkpoint import fold_checkpoint

    run = _run(tmp_path / "r")
    path = run / "subject1" / "best.pt"
    special(path)
    with pytest.raises(BadFileError, match="not a regular file") as e:
        fold_checkpoint(run)  # before: "fold subject1 has no trained model yet"
    assert e.value.path == str(path)


def test_a_grid_cell_whose_files_are_not_regular_is_refused(
    tmp_path: Path, special: Callable[[Path], None]
) -> None:
    from dmt22.learn.grid import Cell, _fold_done

    root = tmp_path / "grid"
    fold = root / "run0" / "subject1"
    fold.mkdir(parents=True)
    special(fold / "predictions.npz")
    with pytest.raises(BadFileError, match="not a regular file") as e:
        _fold_done(root, Cell("run0", "subject1", {}), 10, 3)  # before: "not done", trained over
    assert e.value.path == str(fold / "predictions.npz")


@pytest.fixture
def run_copy(rn_roi_run: Path, tmp_path: Path) -> Path:
    """A copy of the session's trained run, without its exported model."""
    return Path(
        shutil.copytree(rn_roi_run, tmp_path / "run", ignore=shutil.ignore_patterns("*.onnx"))
    )


@pytest.mark.torch
def test_resume_refuses_a_last_pt_that_is_not_a_regular_file(
    run_copy: Path, tiny_corpus: Path, rn_roi_run: Path
) -> None:
    from conftest import RN_ROI_CONFIG
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.train import Trainer

    fold = run_copy / "seed0"
    _replace(fold / "last.pt", _fifo)
    cfg = TrainConfig(**RN_ROI_CONFIG)  # type: ignore[arg-type]
    trainer = Trainer(
        tiny_corpus, run_copy, cfg, resume=True, cache=rn_roi_run.parent / "cache", progress=False
    )
    with pytest.raises(BadFileError, match="not a regular file") as e:
        trainer.run()  # before: trained the fold again from scratch
    assert e.value.path == str(fold / "last.pt")


# ---------------------------------------------------------------- 3. corpus.json classes


def _corpus_with(tiny_corpus: Path, tmp_path: Path, classes: Any) -> Path:
    root = Path(shutil.copytree(tiny_corpus, tmp_path / "corpus"))
    manifest = root / "corpus.json"
    info = json.loads(manifest.read_text())
    if classes is None:
        del info["classes"]
    else:
        info["classes"] = classes
    manifest.write_text(json.dumps(info))
    return root


def test_corpus_json_classes_are_the_classes_trained(tiny_corpus: Path, tmp_path: Path) -> None:
    from dmt22.labels import CLASSES
    from dmt22.learn.corpus import discover

    assert json.loads((tiny_corpus / "corpus.json").read_text())["classes"] == list(CLASSES)
    assert discover(tiny_corpus)  # as synth writes it
    assert discover(_corpus_with(tiny_corpus, tmp_path, None))  # none named: read


@pytest.mark.parametrize(
    ("classes", "says"),
    [
        ("letters", "unknown"),
        ("reverse", "in another order"),
        ("fewer", "without"),
        ("more", "unknown"),
        ("twice", "6 classes"),
        ("text", "not a list"),
    ],
)
def test_corpus_json_with_other_classes_is_refused(
    tiny_corpus: Path, tmp_path: Path, classes: Any, says: str
) -> None:
    from dmt22.labels import CLASSES
    from dmt22.learn.corpus import discover

    c = list(CLASSES)
    given = {
        "letters": ["a", "b", "c", "d", "e"],
        "reverse": c[::-1],
        "fewer": c[:-1],
        "more": [*c, "wave"],
        "twice": [*c, c[0]],
        "text": ",".join(c),
    }.get(classes, classes)
    root = _corpus_with(tiny_corpus, tmp_path, given)
    with pytest.raises(BadFileError, match=f"classes must be .*{says}") as e:
        discover(root)  # before: ignored, trained as CLASSES
    assert e.value.path == str(root / "corpus.json")


@pytest.mark.torch
def test_train_on_a_corpus_of_other_classes_is_one_line(tiny_corpus: Path, tmp_path: Path) -> None:
    require("torch", "dmt22[train]")
    root = _corpus_with(tiny_corpus, tmp_path, ["a", "b"])
    out = tmp_path / "run"
    proc = run_cli(["train", str(root), "--out", str(out), "--no-cache"], tmp_path, None)
    assert "corpus.json: classes must be" in one_error_line(proc, "train")
    assert not out.exists()


# ---------------------------------------------------------------- 4. a run given twice


@pytest.mark.parametrize("spelling", ["same", "dot", "slash", "symlink"])
def test_evaluate_refuses_a_run_given_twice(tmp_path: Path, spelling: str) -> None:
    run = _run(tmp_path / "run")
    other = {
        "same": str(run),
        "dot": str(tmp_path / "." / "run"),
        "slash": str(run) + "/",
        "symlink": str(tmp_path / "link"),
    }[spelling]
    if spelling == "symlink":
        (tmp_path / "link").symlink_to(run)
    out = tmp_path / "out"
    proc = run_cli(["evaluate", str(run), other, "--no-plots", "-o", str(out)], tmp_path)
    assert "give each run once" in one_error_line(proc, "evaluate")  # before: pooled twice
    assert not out.exists()


def test_evaluate_of_two_runs_still_pools_both(tmp_path: Path) -> None:
    a, b = _run(tmp_path / "a"), _run(tmp_path / "b", filters=True)
    proc = run_cli(["evaluate", str(a), str(b), "--no-plots", "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert len(json.loads(proc.stdout)) == 2


# ---------------------------------------------------------------- 5. demo's output folder


@pytest.mark.parametrize("kind", ["file", "fifo"])
def test_demo_out_that_is_not_a_folder_is_refused(tmp_path: Path, kind: str) -> None:
    require("matplotlib", "dmt22[plot]")
    from dmt22.learn.demo import _prepare

    out = tmp_path / "out"
    if kind == "file":
        out.write_text("x")
    else:
        os.mkfifo(out)
    with pytest.raises(BadFileError, match="not a folder; choose another --out") as e:
        _prepare(out)  # before: a plain NotADirectoryError, "[Errno 20] Not a directory"
    assert e.value.path == str(out)


@pytest.mark.parametrize("name", ["corpus", "cache", "runs", "figures"])
@pytest.mark.parametrize("planted", ["symlink", "file"])
def test_a_demo_folder_with_a_planted_folder_is_refused_before_anything_is_removed(
    tmp_path: Path, name: str, planted: str
) -> None:
    require("matplotlib", "dmt22[plot]")
    from dmt22.learn.demo import _MARKER, _prepare

    out, outside = tmp_path / "demo", tmp_path / "outside"
    outside.mkdir()
    (outside / "keep").write_text("mine")
    out.mkdir()
    (out / _MARKER).write_text("written by dmt22 demo\n")
    (out / "report.md").write_text("the last report")
    if planted == "symlink":
        (out / name).symlink_to(outside)
    else:
        (out / name).write_text("a file")
    with pytest.raises(BadFileError, match=r"a symlink|not a folder") as e:
        _prepare(out)  # before: the cache and corpus were written (and read) through the link
    assert e.value.path == str(out / name)
    assert (outside / "keep").read_text() == "mine"
    assert (out / "report.md").is_file()  # refused before anything was removed


def test_demo_prepares_a_folder_it_wrote_again(tmp_path: Path) -> None:
    require("matplotlib", "dmt22[plot]")
    from dmt22.learn.demo import _prepare

    out = tmp_path / "demo"
    _prepare(out)
    (out / "runs").mkdir()
    (out / "report.md").write_text("old")
    _prepare(out)
    assert sorted(p.name for p in out.iterdir()) == [".dmt22-demo", "figures"]


def test_demo_with_a_fifo_out_is_one_line(tmp_path: Path) -> None:
    require("torch", "dmt22[train]")
    require("onnxruntime", "dmt22[onnx]")
    require("matplotlib", "dmt22[plot]")
    os.mkfifo(tmp_path / "fifo")
    proc = run_cli(["demo", "--quick", "-o", str(tmp_path / "fifo")], tmp_path, None)
    assert "fifo: not a folder; choose another --out" in one_error_line(proc, "demo")


def test_md_code_is_a_code_span_only_when_it_can_be_one() -> None:
    from dmt22.learn.report import md_code

    assert md_code("subject1/right/wii_remote_1") == "`subject1/right/wii_remote_1`"
    assert md_code("a`b\n# c") == r"a\`b\u000a\# c"


def test_demo_reads_the_held_out_recording_inside_its_corpus(tmp_path: Path) -> None:
    require("torch", "dmt22[train]")
    require("onnxruntime", "dmt22[onnx]")
    require("matplotlib", "dmt22[plot]")
    from dmt22.learn.demo import _stream_section

    (tmp_path / "outside.npz").write_bytes(b"not read")
    (tmp_path / "corpus").mkdir()
    with pytest.raises(BadFileError, match="not a relative path inside it"):
        # before: CORPUS/../outside.npz read (the id comes from a reused corpus.json)
        _stream_section(tmp_path / "none.onnx", tmp_path / "corpus", "../outside", tmp_path)
