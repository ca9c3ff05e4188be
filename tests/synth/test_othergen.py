"""The independent generator (benches/othergen) writes a corpus dmt22 reads, deterministically."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.labels import CLASSES, read_labels
from dmt22.learn.corpus import discover

SCRIPT = Path(__file__).resolve().parents[2] / "benches" / "othergen" / "othergen.py"


def generate(out: Path, *extra: str) -> None:
    argv = [sys.executable, str(SCRIPT), str(out), "--takes", "1", "--duration-s", "1.5"]
    subprocess.run([*argv, "--jobs", "1", *extra], check=True, capture_output=True)


@pytest.mark.slow
def test_othergen_writes_a_corpus_that_dmt22_reads(tmp_path: Path) -> None:
    generate(tmp_path / "a", "--benches", "2")
    manifest = json.loads((tmp_path / "a" / "corpus.json").read_text())
    assert manifest["generator"] == "benches/othergen"
    assert sorted(manifest["benches"]) == ["1", "2"]
    found = discover(tmp_path / "a")
    assert len(found) == 6
    for r in manifest["recordings"]:
        events = dmt22.io.read(tmp_path / "a" / r["path"])
        assert len(events) == r["events"] > 1000
        assert np.all(np.diff(events.t) >= 0)
        assert events.t[0] >= 0
        assert events.t[-1] < 1_500_000
        segs = read_labels(tmp_path / "a" / r["labels"])
        assert segs[0].start_us == 0
        assert {s.label for s in segs} <= set(CLASSES)
        assert all(a.end_us == b.start_us for a, b in itertools.pairwise(segs))
    # the benches differ: the hand comes from different sides, the layouts differ
    b1, b2 = manifest["benches"]["1"], manifest["benches"]["2"]
    assert b1["side"] != b2["side"]
    assert b1["parts"] != b2["parts"]
    generate(tmp_path / "b", "--benches", "1")
    first = manifest["recordings"][0]["path"]
    assert dmt22.io.read(tmp_path / "b" / first).equals(dmt22.io.read(tmp_path / "a" / first))
