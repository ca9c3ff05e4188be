"""dmt22 grid on a local Ray with 2 CPUs: cells equal sequential dmt22 train runs, retries, resume.

Needs torch and ray (dmt22[train,cluster]); CI sets DMT22_REQUIRE_ALL=1 so a missing one fails
instead of skipping. Ray runs on loopback only, without its dashboard, and is shut down after.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dmt22.cli import main
from helpers import require

torch = require("torch", "dmt22[train]")
ray = require("ray", "dmt22[cluster]")

from dmt22.learn.evaluate import load_run
from dmt22.learn.grid import run_grid, run_name
from dmt22.learn.train import load_checkpoint

pytestmark = pytest.mark.torch

TINY = {
    "hidden": 8,
    "window_steps": 32,
    "batch_size": 4,
    "windows_per_recording": 2,
    "patience": 2,
    "repeats": 1,
}
TINY_FLAGS = ["--hidden", "8", "--window-steps", "32", "--batch-size", "4"]
TINY_FLAGS += ["--windows-per-recording", "2", "--patience", "2", "--repeats", "1"]


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(
        address="local",  # a Ray of its own, never a cluster running on the machine
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
        logging_level="WARNING",
    )
    yield
    ray.shutdown()
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def grid(
    local_ray: None, tiny_corpus: Path, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """A tiny grid through the CLI: rn-roi x (s5-left, s5-right) x filters on/off, 2 epochs."""
    root = tmp_path_factory.mktemp("grid")
    argv = ["grid", str(tiny_corpus), "--out", str(root / "grid"), "--methods", "rn-roi"]
    argv += ["--protocols", "s5-left,s5-right", "--filters", "on,off", "--seeds", "1"]
    argv += ["--epochs", "2", "--cache", str(root / "cache"), *TINY_FLAGS]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(argv) == 0
    return {"root": root, "grid": root / "grid", "cache": root / "cache", "out": printed}


def _train(corpus: Path, out: Path, cache: Path, protocol: str, filters: bool, seed: int) -> None:
    """``dmt22 train`` on one torch thread, as a grid cell trains (cpus_per_cell = 1): torch's
    CPU kernels may split a sum differently on more threads, which changes the last bits."""
    argv = ["train", str(corpus), "--out", str(out), "--method", "rn-roi", "--protocol", protocol]
    argv += ["--filters" if filters else "--no-filters", "--seed", str(seed), "--epochs", "2"]
    before = torch.get_num_threads()
    try:
        assert main([*argv, "--cache", str(cache), "--threads", "1", *TINY_FLAGS]) == 0
    finally:
        torch.set_num_threads(before)


def _same_fold(a: Path, b: Path) -> None:
    with np.load(a / "predictions.npz") as x, np.load(b / "predictions.npz") as y:
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            np.testing.assert_array_equal(x[k], y[k], err_msg=f"{a} {k}")
    assert json.loads((a / "history.json").read_text()) == json.loads(
        (b / "history.json").read_text()
    )


def _folds(run: Path) -> list[str]:
    return [f["name"] for f in json.loads((run / "run.json").read_text())["folds"]]


def test_cells_equal_sequential_train_runs(grid: dict[str, Any], tiny_corpus: Path) -> None:
    out = grid["out"].getvalue()
    assert "4 runs, 4 cells: 4 trained, 0 already done, 0 failed" in out
    runs = sorted(p.name for p in grid["grid"].iterdir())
    assert runs == [
        run_name("rn-roi", p, f, 0) for p in ("s5-left", "s5-right") for f in (True, False)
    ]
    assert runs[1] == "rn-roi-s5-left-no-filters-seed0"
    for protocol in ("s5-left", "s5-right"):
        for filters in (True, False):
            name = run_name("rn-roi", protocol, filters, 0)
            seq = grid["root"] / "sequential" / name
            _train(tiny_corpus, seq, grid["cache"], protocol, filters, 0)
            cell = grid["grid"] / name
            info = json.loads((cell / "run.json").read_text())
            assert info == json.loads((seq / "run.json").read_text())
            assert _folds(cell) == ["seed0"]
            _same_fold(cell / "seed0", seq / "seed0")
    # the filters change the features, so the runs differ: the comparison can fail
    filtered, unfiltered = (grid["grid"] / r / "seed0" / "predictions.npz" for r in runs[:2])
    with np.load(filtered) as a, np.load(unfiltered) as b:
        assert not np.array_equal(a["probabilities"], b["probabilities"])


def test_evaluate_writes_the_papers_table(
    grid: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    runs = sorted(str(p) for p in grid["grid"].iterdir())
    assert main(["evaluate", *runs]) == 0
    report = grid["grid"] / "report"
    text = (report / "report.md").read_text()
    assert "## Results table (the paper's layout)" in text
    assert (report / "results_table.png").stat().st_size > 1000
    table = json.loads((report / "table.json").read_text())
    assert [(e["protocol"], e["filters"]) for e in table] == [
        ("s5-left", True),
        ("s5-left", False),
        ("s5-right", True),
        ("s5-right", False),
    ]
    for e in table:
        r = load_run(grid["grid"] / run_name("rn-roi", e["protocol"], e["filters"], 0))
        s = r.summary()
        assert e["accuracy_mean"] == s["accuracy_mean"]
        assert e["macro_f1_mean"] == s["macro_f1_mean"]
        row = f"| rn-roi | subject 5 {e['protocol'][3:]}-sided | 1 x 1 / 1 x 1 |"
        assert row in text
    capsys.readouterr()
    # `dmt22 evaluate DIR/*` again: the report folder is now one of DIR/*, and is skipped
    again = sorted(str(p) for p in grid["grid"].iterdir())
    assert str(report) in again
    assert main(["evaluate", *again, "--no-plots"]) == 0
    assert f"skipping {report}" in capsys.readouterr().err


def test_killed_workers_are_retried_and_a_restart_resumes(
    grid: dict[str, Any], tiny_corpus: Path
) -> None:
    root = grid["root"] / "restarted"
    common: dict[str, Any] = {
        "methods": ["rn-roi"],
        "protocols": ["s5-right"],
        "filters": [True],
        "seeds": 2,
        "cache": grid["cache"],
        "progress": False,
    }
    # stopped after one epoch, and each cell's worker is killed once after its first checkpoint
    first = run_grid(
        tiny_corpus, root, options={**TINY, "epochs": 1}, _crash_dir=root / "crashes", **common
    )
    assert sorted(p.name for p in (root / "crashes").iterdir()) == [
        "rn-roi-s5-right-filters-seed0-seed0.crashed",
        "rn-roi-s5-right-filters-seed1-seed0.crashed",
    ]
    assert (len(first.trained), first.skipped, first.failed) == (2, [], {})
    for seed in (0, 1):
        last = root / run_name("rn-roi", "s5-right", True, seed) / "seed0" / "last.pt"
        assert load_checkpoint(last)["epoch"] == 1
    # started again with the full budget: both cells resume from epoch 1
    second = run_grid(tiny_corpus, root, options={**TINY, "epochs": 2}, **common)
    assert (len(second.trained), second.skipped, second.failed) == (2, [], {})
    assert [h["epoch"] for h in _history(root, 1)] == [1, 2]
    name = run_name("rn-roi", "s5-right", True, 0)
    _same_fold(root / name / "seed0", grid["grid"] / name / "seed0")
    # seed 1 is dmt22 train --seed 1
    seq = grid["root"] / "sequential-seed1"
    _train(tiny_corpus, seq, grid["cache"], "s5-right", True, 1)
    _same_fold(root / run_name("rn-roi", "s5-right", True, 1) / "seed0", seq / "seed0")
    # and once more: nothing left to do
    third = run_grid(tiny_corpus, root, options={**TINY, "epochs": 2}, **common)
    assert third.trained == []
    assert len(third.skipped) == 2


def test_bad_grids_are_refused(tiny_corpus: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="--protocols"):
        run_grid(tiny_corpus, tmp_path / "g", protocols=["lopo"], progress=False)
    with pytest.raises(ValueError, match="--seeds"):
        run_grid(tiny_corpus, tmp_path / "g", seeds=0, progress=False)
    with pytest.raises(ValueError, match="local Ray"):
        run_grid(tiny_corpus, tmp_path / "g", address="auto", num_cpus=2, progress=False)
    with pytest.raises(ValueError, match="grid axes"):
        run_grid(tiny_corpus, tmp_path / "g", options={"seed": 3}, progress=False)
    with pytest.raises(ValueError, match="--seeds"):
        run_grid(tiny_corpus, tmp_path / "g", seeds={"rn-roi": 2}, progress=False)  # lrcn none
    with pytest.raises(ValueError, match="--seeds"):
        run_grid(
            tiny_corpus, tmp_path / "g", methods=["rn-roi"], seeds={"lrcn-tbr": 2}, progress=False
        )
    with pytest.raises(SystemExit):
        main(["grid", str(tiny_corpus), "--out", str(tmp_path), "--methods", "rn"])
    for bad in ("rn=3", "rn-roi=3,rn-roi=2", "rn-roi=x", "three"):
        with pytest.raises(SystemExit):
            main(["grid", str(tiny_corpus), "--out", str(tmp_path), "--seeds", bad])


def test_seeds_per_method(tiny_corpus: Path, tmp_path: Path) -> None:
    from dmt22.learn.grid import plan

    trainers, cells = plan(
        tiny_corpus,
        tmp_path / "g",
        methods=["rn-roi", "lrcn-tbr"],
        protocols=["s5-right"],
        filters=[True],
        seeds={"rn-roi": 3, "lrcn-tbr": 2},
        options={"repeats": 1},
        cache=tmp_path / "cache",
    )
    assert sorted(t.out.name for t in trainers) == sorted(
        [run_name("rn-roi", "s5-right", True, k) for k in range(3)]
        + [run_name("lrcn-tbr", "s5-right", True, k) for k in range(2)]
    )
    assert len(cells) == 5


def _history(root: Path, seed: int) -> list[dict[str, Any]]:
    run = root / run_name("rn-roi", "s5-right", True, seed)
    out: list[dict[str, Any]] = json.loads((run / "seed0" / "history.json").read_text())
    return out
