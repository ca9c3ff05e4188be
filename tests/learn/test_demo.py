"""The main job, ``dmt22 demo``, end to end on a tiny plan (the real sizes are too slow for CI)."""

from __future__ import annotations

import io as _io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from dmt22.cli import main
from helpers import require

require("torch", "dmt22[train]")
require("onnxruntime", "dmt22[onnx]")

from dmt22.learn import demo

pytestmark = [pytest.mark.torch, pytest.mark.onnx, pytest.mark.slow]

TINY = demo.Plan(subjects=3, takes=1, duration_s=4.0, epochs=10, patience=10, lrcn=True)


def test_demo_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    log = _io.StringIO()
    report = demo.run(out, log=log, plan=TINY)
    text = report.read_text()
    for section in ("## Filters", "## Classification", "## Export", "live", "## Reproduce"):
        assert section in text
    assert "| rn-roi loso filtered | 3 |" in text
    assert "| rn-roi loso unfiltered | 3 |" in text
    assert "| lrcn-tbr s5-right filtered | 1 |" in text
    for fig in (
        "filter_curves",
        "comparison",
        "class_f1",
        "confusion",
        "timeline",
        "timeline_stream",
    ):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 1000, fig
    for ref in [line for line in text.split("\n") if line.startswith("![")]:
        assert (out / ref[ref.index("(") + 1 : ref.index(")")]).is_file()
    assert (out / "rn_roi.onnx").is_file()
    _check_the_numbers(out, text)
    # a second run reuses the corpus and replaces the rest
    demo.run(out, log=log, plan=TINY)
    assert "reusing" in log.getvalue()


def test_demo_never_overwrites_a_foreign_folder(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "mine.txt").write_text("keep me")
    assert main(["demo", "--out", str(tmp_path)]) == 1
    assert "not a dmt22 demo folder" in capsys.readouterr().err
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def _check_the_numbers(out: Path, text: str) -> None:
    """The report's figures are the measured ones, and they say something was learned."""
    # filters: % removed and TPR / TNR, each a percentage
    m = re.search(
        r"([\d.]+) % removed on average \(min ([\d.]+), max ([\d.]+) %\).*"
        r"signal kept \(TPR\) ([\d.]+) %, noise removed \(TNR\) ([\d.]+) %",
        text,
    )
    assert m, "the filter figures are missing"
    mean, lo, hi, tpr, tnr = (float(v) for v in m.groups())
    assert 0 < lo <= mean <= hi < 100
    assert tpr > 50
    assert tnr > 50
    # classification: every table row is metrics.json's, filtered and unfiltered both there
    summaries = json.loads((out / "runs" / "report" / "metrics.json").read_text())
    by_name = {
        f"{s['method']} {s['protocol']} {'filtered' if s['filters'] else 'unfiltered'}": s
        for s in summaries
    }
    assert set(by_name) == {
        "rn-roi loso filtered",
        "rn-roi loso unfiltered",
        "lrcn-tbr s5-right filtered",
    }
    for name, s in by_name.items():
        (row,) = [line for line in text.split("\n") if line.startswith(f"| {name} |")]
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[2] == f"{100 * s['accuracy_mean']:.2f} ± {100 * s['accuracy_std']:.2f}"
    # RN-ROI learned: above the majority-class share of its test steps, both with and without
    # the filters
    for run in ("rn-roi-filtered", "rn-roi-unfiltered"):
        labels = []
        for pred in sorted((out / "runs" / run).glob("*/predictions.npz")):
            with np.load(pred) as d:
                labels.append(d["labels"])
        y = np.concatenate(labels)
        y = y[y >= 0]
        majority = np.bincount(y).max() / len(y)
        s = by_name[f"rn-roi loso {run.split('-')[-1]}"]
        assert s["accuracy_mean"] > majority + 0.1, (run, s["accuracy_mean"], majority)
    # live: accuracy and a latency that was measured
    m = re.search(
        r"accuracy ([\d.]+) % \(([\d.]+) % offline.*?([\d.]+) % of steps labelled the same\); "
        r"per packet that decided steps ([\d.]+) ms median, ([\d.]+) ms p99",
        text,
        re.DOTALL,
    )
    assert m, "the live figures are missing"
    acc, offline, agree, median, p99 = (float(v) for v in m.groups())
    assert 0 < acc <= 100
    assert 0 < offline <= 100
    assert 0 < agree <= 100
    assert 0 < median <= p99
