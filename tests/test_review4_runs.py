"""Regressions of the fourth review (B1, B2, borderline 1): a run folder is read and written
only inside its root.

- Readers (``export``, ``train --init RUN``, ``train --resume``, ``evaluate``, a resumed
  ``grid``) take fold names only as plain names (no ``/``, no ``..``, not absolute) and open
  ``run.json``, ``best.pt``, ``last.pt`` and ``predictions.npz`` only inside the run folder: a
  name or a symlink that leads out is a BadFileError naming the file (before: ``export`` and
  ``train --init`` read a checkpoint outside the run).
- Writers (``train --resume``, a resumed ``grid``) refuse a fold or run folder that is a
  symlink or not a folder, before anything is trained (before: ``best.pt``, ``last.pt``,
  ``history.json`` and ``predictions.npz`` were written through the link).

The trained cases copy the session's RN-ROI run (``rn_roi_run``) and reuse its feature cache,
so nothing is trained anew: its folds are trained out, and a resume only predicts again.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from dmt22 import _paths
from dmt22.cli import main
from dmt22.errors import BadFileError
from dmt22.learn.checkpoint import fold_checkpoint
from dmt22.learn.evaluate import load_run

OUTSIDE_NAMES = ["../outside/seed0", "/tmp/outside/seed0", "a/../../outside/seed0", "seed0/.."]


def _copy_run(run: Path, to: Path) -> Path:
    """A copy of the run folder `run` at `to` (without its exported model)."""
    shutil.copytree(run, to, ignore=shutil.ignore_patterns("model.onnx"))
    return to


def _rename_fold(run: Path, name: str) -> None:
    """Make the first fold of `run`'s run.json be called `name`."""
    info = json.loads((run / "run.json").read_text())
    info["folds"][0]["name"] = name
    (run / "run.json").write_text(json.dumps(info))


def _fake_run(tmp_path: Path, fold: str) -> Path:
    """A run folder whose only fold is `fold`, with a best.pt planted outside beside it."""
    run = tmp_path / "run"
    run.mkdir()
    (tmp_path / "outside" / "seed0").mkdir(parents=True)
    (tmp_path / "outside" / "seed0" / "best.pt").write_bytes(b"not read")
    config = {"method": "rn-roi", "protocol": "s5-right"}
    (run / "run.json").write_text(json.dumps({"config": config, "folds": [{"name": fold}]}))
    return run


def _one_error_line(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith(f"dmt22 {command}: error: "), err
    assert err.count("\n") == 1, err
    return err


# ---------------------------------------------------------------- the shared checks


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", "/abs", "a\\b", "a\x00b"])
def test_a_name_that_is_not_one_plain_name_is_refused(name: str, tmp_path: Path) -> None:
    with pytest.raises(BadFileError, match="not a plain name"):
        _paths.plain_name(name, tmp_path)
    with pytest.raises(BadFileError, match="not a plain name"):
        _paths.inside_names(tmp_path, name, "best.pt")
    with pytest.raises(BadFileError, match="not a plain name"):
        _paths.real_folder(tmp_path, name, create=True)


def test_a_folder_to_write_in_is_never_a_symlink_or_a_file(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "link").symlink_to(tmp_path / "out")
    (tmp_path / "run" / "inner").symlink_to("real")  # even one inside the run
    (tmp_path / "run" / "file").write_text("")
    for name, kind in (("link", "a symlink"), ("inner", "a symlink"), ("file", "not a folder")):
        with pytest.raises(BadFileError, match=kind) as e:
            _paths.real_folder(tmp_path / "run", name, "sub", create=True)
        assert e.value.path == str(tmp_path / "run" / name)
    assert list((tmp_path / "out").iterdir()) == []
    made = _paths.real_folder(tmp_path / "run", "new", "sub", create=True)
    assert made == tmp_path / "run" / "new" / "sub"
    assert made.is_dir()
    assert _paths.real_folder(tmp_path / "run", "missing") == tmp_path / "run" / "missing"


# ---------------------------------------------------------------- B1: fold names from run.json


@pytest.mark.parametrize("name", OUTSIDE_NAMES)
def test_a_fold_name_leading_out_of_the_run_is_refused_by_every_reader(
    name: str, tmp_path: Path
) -> None:
    run = _fake_run(tmp_path, name.replace("/tmp/outside", str(tmp_path / "outside")))
    with pytest.raises(BadFileError, match="not a plain name") as e:  # before: outside best.pt
        fold_checkpoint(run)
    assert e.value.path == str(run / "run.json")
    with pytest.raises(BadFileError, match="not a plain name"):  # --fold NAME too
        fold_checkpoint(run, "../outside/seed0")
    with pytest.raises(BadFileError, match="not a plain name"):
        load_run(run)


def test_export_of_a_run_whose_fold_leads_out_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _fake_run(tmp_path, "../outside/seed0")
    out = tmp_path / "m.onnx"
    assert main(["export", str(run), "-o", str(out)]) == 1
    assert "not a plain name" in _one_error_line(capsys, "export")
    assert main(["export", str(run), "--fold", "../outside/seed0", "-o", str(out)]) == 1
    assert "not a plain name" in _one_error_line(capsys, "export")
    assert not out.exists()


# ---------------------------------------------------------------- trained runs (torch)


@pytest.fixture
def run_copy(rn_roi_run: Path, tmp_path: Path) -> Path:
    """A copy of the session's RN-ROI run (one fold, ``seed0``, trained out)."""
    return _copy_run(rn_roi_run, tmp_path / "run")


@pytest.mark.torch
def test_export_and_init_refuse_a_checkpoint_outside_the_run(
    run_copy: Path, tmp_path: Path
) -> None:
    from dmt22.learn.finetune import load_start

    shutil.copytree(run_copy / "seed0", tmp_path / "outside" / "seed0")
    shutil.rmtree(run_copy / "seed0")
    _rename_fold(run_copy, "../outside/seed0")
    with pytest.raises(BadFileError, match="not a plain name"):  # before: the outside model
        fold_checkpoint(run_copy)
    with pytest.raises(BadFileError, match="not a plain name"):  # train --init RUN
        load_start(run_copy)


@pytest.mark.torch
def test_a_fold_folder_leading_out_of_the_run_is_not_read(run_copy: Path, tmp_path: Path) -> None:
    from dmt22.learn.finetune import load_start

    (run_copy / "seed0").rename(tmp_path / "elsewhere")
    (run_copy / "seed0").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(BadFileError, match="leads outside it"):  # before: read through it
        fold_checkpoint(run_copy)
    with pytest.raises(BadFileError, match="leads outside it"):
        load_start(run_copy)


@pytest.mark.torch
def test_run_json_and_best_pt_symlinked_out_are_refused(
    run_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Borderline 1: before, evaluate and export read both through the link."""
    ext = tmp_path / "ext"
    ext.mkdir()
    (run_copy / "run.json").rename(ext / "run.json")
    (run_copy / "run.json").symlink_to(ext / "run.json")
    with pytest.raises(BadFileError, match="leads outside it") as e:
        load_run(run_copy)
    assert e.value.path == str(run_copy / "run.json")
    with pytest.raises(BadFileError, match="leads outside it"):
        fold_checkpoint(run_copy)
    assert main(["evaluate", str(run_copy), "--no-plots", "-o", str(tmp_path / "rep")]) == 1
    assert "leads outside it" in _one_error_line(capsys, "evaluate")
    (run_copy / "run.json").unlink()
    (ext / "run.json").rename(run_copy / "run.json")

    (run_copy / "seed0" / "best.pt").rename(ext / "best.pt")
    (run_copy / "seed0" / "best.pt").symlink_to(ext / "best.pt")
    with pytest.raises(BadFileError, match="leads outside it") as e:
        fold_checkpoint(run_copy)
    assert e.value.path == str(run_copy / "seed0" / "best.pt")
    out = tmp_path / "m.onnx"
    assert main(["export", str(run_copy), "-o", str(out)]) == 1
    assert "leads outside it" in _one_error_line(capsys, "export")
    assert not out.exists()


def _resume(run: Path, tiny_corpus: Path, rn_roi_run: Path) -> None:
    """Resume the session's run (same config) in `run`, with the session's feature cache."""
    from conftest import RN_ROI_CONFIG
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.train import Trainer

    cfg = TrainConfig(**RN_ROI_CONFIG)  # type: ignore[arg-type]
    cache = rn_roi_run.parent / "cache"
    Trainer(tiny_corpus, run, cfg, resume=True, cache=cache, progress=False).run()


@pytest.mark.torch
@pytest.mark.parametrize("planted", ["symlink out", "symlink inside", "file"])
def test_resume_refuses_a_fold_folder_that_is_not_a_real_folder(
    planted: str, run_copy: Path, tmp_path: Path, tiny_corpus: Path, rn_roi_run: Path
) -> None:
    fold = run_copy / "seed0"
    (fold / "predictions.npz").unlink()  # so a resume predicts again: it writes
    outside = tmp_path / "outside"
    if planted == "file":
        shutil.rmtree(fold)
        fold.write_text("")
    else:
        target = outside if planted == "symlink out" else run_copy / "other"
        fold.rename(target)
        fold.symlink_to(target)
    before = sorted(p.name for p in outside.iterdir()) if outside.exists() else []
    run_json = (run_copy / "run.json").read_bytes()
    with pytest.raises(BadFileError, match=r"a symlink|not a folder") as e:
        _resume(run_copy, tiny_corpus, rn_roi_run)  # before: predictions.npz written through
    assert e.value.path == str(fold)
    after = sorted(p.name for p in outside.iterdir()) if outside.exists() else []
    assert after == before  # nothing written outside
    assert (run_copy / "run.json").read_bytes() == run_json  # refused before writing anything


@pytest.mark.torch
def test_resume_reads_no_last_pt_leading_out(
    run_copy: Path, tmp_path: Path, tiny_corpus: Path, rn_roi_run: Path
) -> None:
    fold = run_copy / "seed0"
    (fold / "predictions.npz").unlink()
    (fold / "last.pt").rename(tmp_path / "last.pt")
    (fold / "last.pt").symlink_to(tmp_path / "last.pt")
    with pytest.raises(BadFileError, match="leads outside it") as e:
        _resume(run_copy, tiny_corpus, rn_roi_run)  # before: the outside checkpoint resumed
    assert e.value.path == str(fold / "last.pt")
    assert not (fold / "predictions.npz").exists()


@pytest.mark.torch
def test_resume_still_writes_into_a_real_fold_folder(
    run_copy: Path, tiny_corpus: Path, rn_roi_run: Path
) -> None:
    (run_copy / "seed0" / "predictions.npz").unlink()
    _resume(run_copy, tiny_corpus, rn_roi_run)
    assert (run_copy / "seed0" / "predictions.npz").is_file()
    assert load_run(run_copy).per_fold


def _grid_options() -> dict[str, object]:
    from conftest import RN_ROI_CONFIG

    return {k: v for k, v in RN_ROI_CONFIG.items() if k not in ("method", "protocol")}


@pytest.mark.torch
@pytest.mark.parametrize("where", ["run folder", "fold folder"])
def test_a_resumed_grid_refuses_a_planted_symlink_before_training(
    where: str, rn_roi_run: Path, tmp_path: Path, tiny_corpus: Path
) -> None:
    """B2 for ``dmt22 grid``: the grid's run (cell) folder or a fold folder is a symlink out."""
    from dmt22.learn.grid import plan, run_name

    grid = tmp_path / "grid"
    grid.mkdir()
    name = run_name("rn-roi", "s5-right", True, 0)
    outside = tmp_path / "outside"
    run = _copy_run(rn_roi_run, outside if where == "run folder" else grid / name)
    (run / "seed0" / "predictions.npz").unlink()  # so the cell is not finished: it would train
    if where == "run folder":
        (grid / name).symlink_to(outside)
        planted = grid / name
    else:
        (grid / name / "seed0").rename(outside)
        (grid / name / "seed0").symlink_to(outside)
        planted = grid / name / "seed0"
    before = sorted(p.name for p in outside.rglob("*"))
    with pytest.raises(BadFileError, match="a symlink") as e:  # before: planned, then trained
        plan(
            tiny_corpus,
            grid,
            methods=["rn-roi"],
            protocols=["s5-right"],
            filters=[True],
            seeds=1,
            options=_grid_options(),
            cache=rn_roi_run.parent / "cache",
        )
    assert e.value.path == str(planted)
    assert sorted(p.name for p in outside.rglob("*")) == before
