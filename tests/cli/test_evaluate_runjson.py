"""``dmt22 evaluate`` on a malformed ``run.json``: one line naming the file, exit 1, never 70.

Every value of ``run.json`` that evaluating reads (the folds' names, ``config.method``,
``config.protocol``, ``config.seed``, ``config.filters``) is checked, NaN and integers past any
bound (5000 digits: past what Python's int() converts) included.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from dmt22.cli import main
from dmt22.errors import BadFileError
from dmt22.learn.evaluate import MAX_FOLDS, load_run, run_folds

BIG = "1" + "0" * 5000
GOOD_CONFIG = '{"method": "rn-roi", "protocol": "loso", "filters": true, "seed": 0}'


def _run(tmp_path: Path, text: str) -> Path:
    run = tmp_path / "run"
    (run / "fold0").mkdir(parents=True)
    (run / "run.json").write_text(text)
    return run


def _folds(config: str = GOOD_CONFIG, folds: str = '[{"name": "fold0"}]') -> str:
    return f'{{"config": {config}, "folds": {folds}}}'


MALFORMED = {
    "folds NaN": '{"folds": NaN}',
    "folds 5000 digits": '{"folds": ' + BIG + "}",
    "5000 digits elsewhere": '{"folds": [{"name": "fold0"}], "x": [' + BIG + "]}",
    "folds Infinity": '{"folds": Infinity}',
    "folds a string": '{"folds": "fold0"}',
    "fold name NaN": _folds(folds='[{"name": NaN}]'),
    "fold name a number": _folds(folds='[{"name": ' + BIG + "}]"),
    "fold name too long": _folds(folds=json.dumps([{"name": "f" * 300}])),
    "fold name with NUL": _folds(folds='[{"name": "fold\\u0000"}]'),
    "too many folds": _folds(folds=json.dumps([{"name": f"f{k}"} for k in range(MAX_FOLDS + 1)])),
    "no folds": _folds(folds="[]"),
    "a list": "[]",
    "null": "null",
    "NaN": "NaN",
    "not JSON": "{",
    "no config": '{"folds": [{"name": "fold0"}]}',
    "config NaN": _folds(config="NaN"),
    "method NaN": _folds(config='{"method": NaN, "protocol": "loso"}'),
    "protocol too long": _folds(config=json.dumps({"method": "rn-roi", "protocol": "p" * 300})),
    "seed NaN": _folds(config='{"method": "rn-roi", "protocol": "loso", "seed": NaN}'),
    "seed 2^70": _folds(config=json.dumps({"method": "rn-roi", "protocol": "loso", "seed": 2**70})),
    "seed 5000 digits": _folds(config='{"method": "rn-roi", "protocol": "loso", "seed": ' + BIG),
    "seed true": _folds(config='{"method": "rn-roi", "protocol": "loso", "seed": true}'),
    "seed 1.5": _folds(config='{"method": "rn-roi", "protocol": "loso", "seed": 1.5}'),
    "filters a string": _folds(config='{"method": "rn-roi", "protocol": "loso", "filters": "no"}'),
    "filters NaN": _folds(config='{"method": "rn-roi", "protocol": "loso", "filters": NaN}'),
}


@pytest.mark.parametrize("text", MALFORMED.values(), ids=MALFORMED.keys())
def test_malformed_run_json_is_one_line_naming_the_file(
    text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run(tmp_path, text)
    assert main(["evaluate", str(run), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("dmt22 evaluate: error: "), err
    assert err.count("\n") == 1, err
    assert str(run / "run.json") in err, err
    assert len(err) < 500, err
    assert "set_int_max_str_digits" not in err
    with pytest.raises(BadFileError) as e:
        load_run(run)
    assert e.value.path == str(run / "run.json")


@pytest.mark.parametrize("key", ["folds NaN", "folds 5000 digits", "fold name too long"])
def test_run_folds_checks_the_same(key: str, tmp_path: Path) -> None:
    """``dmt22 export`` finds a run's folds the same way."""
    with pytest.raises(BadFileError, match=r"run\.json"):
        run_folds(_run(tmp_path, MALFORMED[key]))


def test_a_well_formed_run_json_gets_past_the_checks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run(tmp_path, _folds(config=GOOD_CONFIG))
    assert run_folds(run) == ["fold0"]
    assert main(["evaluate", str(run), "--no-plots"]) == 1  # its fold has no predictions yet
    err = capsys.readouterr().err
    assert "not finished" in err, err
    assert err.count("\n") == 1, err
    # no seed and no filters are fine (as before)
    run.joinpath("run.json").write_text(_folds(config='{"method": "rn-roi", "protocol": "loso"}'))
    assert main(["evaluate", str(run), "--no-plots"]) == 1
    assert "not finished" in capsys.readouterr().err
