"""``dmt22 denoise-bench`` end to end on tiny inputs (one synthetic recording, one EDAT24
sample with injected noise), its numbers checked against dmt22.denoise.metrics directly."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from dmt22.denoise import bench as denoise_bench
from dmt22.denoise import metrics
from dmt22.synth import inject
from helpers import REQUIRE_ALL, edat24_path, require

PNG = b"\x89PNG\r\n\x1a\n"


def test_bench_on_tiny_inputs(tiny_corpus: Path, tmp_path: Path) -> None:
    if REQUIRE_ALL:
        assert denoise_bench.dv_available(), "dv-processing (dev extra) must be installed"
    rec = tiny_corpus / "subject1" / "right" / "wii_remote_1.npz"
    sample = edat24_path("place")
    out = tmp_path / "bench"
    argv = [str(rec), str(sample), "--out", str(out), "--shot-hz", "1", "--quiet"]
    assert main(["denoise-bench", *argv]) == 0
    results = json.loads((out / "results.json").read_text())
    names = [m["name"] for m in results["config"]["methods"]]
    want = ["chain s=2", "chain s=4", "stcf", "baf", "dwf"]
    assert names == want + (["dv-ba"] if denoise_bench.dv_available() else [])
    cases = {(r["case"], r["variant"]): r for r in results["cases"]}
    # the synthetic recording, the real one without labels, and the real one with 1 Hz shot
    assert len(cases) == 3 * len(names)
    for f in ("roc.png", "mesr.png", "throughput.png"):
        assert (out / f).read_bytes().startswith(PNG)
    report = (out / "report.md").read_text()
    for n in names:
        assert f"| {n} |" in report

    # the bench's numbers are the metrics' numbers
    ev = dmt22.io.read(rec)
    origin = np.load(rec)["origin"]
    row = cases[("wii_remote_1", "stcf")]
    mask = dmt22.filters.keep_mask(ev, method="stcf")
    assert row["kept"] == int(mask.sum())
    assert row["scores"] == metrics.scores(mask, origin).to_dict()
    r = metrics.roc(ev, origin, "stcf")
    assert row["roc"]["auc"] == pytest.approx(r.auc)
    assert row["mesr_kept"] == pytest.approx(metrics.mesr(ev[mask]))
    real = dmt22.io.read(sample)
    inj = inject.inject_noise(real, leak_hz=0.2, shot_hz=1.0, seed=0)
    row = cases[("place_example_events +noise 1 Hz", "chain s=2")]
    mask = dmt22.filters.keep_mask(inj.events, subsample=2)
    assert row["scores"] == metrics.scores(mask, inj.origin).to_dict()
    assert "roc" not in cases[("place_example_events", "baf")]
    assert cases[("place_example_events", "baf")]["mesr_raw"] == pytest.approx(metrics.mesr(real))
    for r in results["cases"]:
        assert 0 <= r["kept"] <= r["events"]
        if "roc" in r:
            assert 0.0 <= r["roc"]["auc"] <= 1.0


def test_dv_mask_matches_its_own_output() -> None:
    if not denoise_bench.dv_available():
        if REQUIRE_ALL:
            pytest.fail("dv-processing (dev extra) must be installed")
        pytest.skip("dv-processing not installed")
    ev = dmt22.io.read(edat24_path("pick"))[:20_000]
    mask = denoise_bench._dv_mask(ev, 2000)
    assert 0 < mask.sum() < len(ev)
    # re-running on the kept events alone gives a subset (a consistency check of the match)
    again = denoise_bench._dv_mask(ev[mask], 2000)
    assert again.sum() <= mask.sum()


def test_bad_input_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "o")
    assert main(["denoise-bench", str(tmp_path / "missing.npz"), "--out", out]) == 1
    assert "missing.npz" in capsys.readouterr().err
    sample = str(edat24_path("idle"))
    assert main(["denoise-bench", sample, "--out", out, "--methods", "median"]) == 1
    assert "unknown method" in capsys.readouterr().err
    assert main(["denoise-bench", sample, "--out", out, "--shot-hz", "-1"]) == 1
    assert "shot_hz" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["denoise-bench", "--help"])
    assert e.value.code == 0
    assert "--shot-hz" in capsys.readouterr().out


def test_bench_on_aedat2_whose_timestamps_wrap(tmp_path: Path) -> None:
    """An AEDAT 2.0 recording whose 32-bit timestamps wrap 0.2 s in (written with struct from
    the documented layout) is scored as the same events read from an npz: the reader unwraps
    the times, and the noise injected over its 1 s span is the same noise."""
    from hostile_cases import aedat2, davis_address

    ev = dmt22.io.read(edat24_path("pick"))[:30_000]
    start = (1 << 32) - 200_000
    records = [
        (davis_address(int(x), int(y), bool(p)), (start + int(t)) % (1 << 32))
        for x, y, t, p in zip(ev.x, ev.y, ev.t, ev.p, strict=True)
    ]
    assert any(b < a for (_, a), (_, b) in itertools.pairwise(records))  # it wraps
    wrapped = aedat2(tmp_path / "wrapped.aedat", records)
    back = dmt22.io.read(wrapped)
    np.testing.assert_array_equal(back.t, ev.t + start)
    plain = tmp_path / "plain.npz"
    dmt22.io.write(plain, ev)
    runs = []
    for rec in (wrapped, plain):
        out = tmp_path / rec.stem
        argv = [str(rec), "--out", str(out), "--methods", "chain,stcf", "--shot-hz", "1"]
        assert main(["denoise-bench", *argv, "--no-figures", "--quiet"]) == 0
        cases = json.loads((out / "results.json").read_text())["cases"]
        for c in cases:
            del c["case"], c["throughput_ev_s"]
        runs.append(cases)
    assert runs[0] == runs[1]
    assert any("scores" in c and c["scores"]["tp"] > 0 for c in runs[0])


def test_negative_times_dv_refuses_are_one_line_not_an_internal_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """dv-processing's store refuses negative times: the dv-ba variant names the event."""
    require("dv_processing", "dmt22[dev]")
    ev = dmt22.Events([1, 2, 3], [1, 2, 3], [-(2**40), -10, 2**40], [True, False, True])
    path = tmp_path / "negative.npz"
    dmt22.io.write(path, ev)
    status = main(
        ["denoise-bench", str(path), "--out", str(tmp_path / "out"), "--no-figures", "--quiet"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1, err
    assert err[-1].startswith(
        "dmt22 denoise-bench: error: dv-processing (the dv-ba variant) refused event 0"
    )
