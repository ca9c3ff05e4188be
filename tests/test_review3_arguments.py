"""Regressions of review 3 (findings 02, 10-14): every argument a user can get wrong is checked.

As docs/robustness.md promises, a bad argument of the public API is a dmt22.errors class naming
it (LimitError for a size past a limit), never a plain TypeError, ValueError, OverflowError,
ZeroDivisionError, MemoryError, IndexError or KeyError, and never a Rust panic. The panics
(``FilterChain.push_into`` with read-only or aliased output arrays) and the allocation that
numpy refused (a synthetic recording of 10^12 s) run in their own process under an
address-space limit (``RLIMIT_AS``, 2 GiB) and print what they ended in.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import dmt22
import numpy as np
import pytest
from dmt22 import features, filters, labels
from dmt22.errors import BadFileError, BadModelError, Dmt22Error, LimitError
from dmt22.features import Pipeline
from dmt22.synth import Subject, inject_noise, make_recording, write_corpus
from helpers import edat24_path, require, run_isolated

ROOT = Path(__file__).resolve().parents[1]
AEDAT4 = ROOT / "fuzz" / "corpus" / "aedat4" / "lz4.aedat4"
AEDAT2 = ROOT / "fuzz" / "corpus" / "aedat2" / "small.aedat"


@pytest.fixture(scope="module")
def events() -> dmt22.Events:
    ev = dmt22.io.read(edat24_path("pick"))[:2000]
    # own, writeable columns (a memory map of the sample is read-only)
    return dmt22.Events(ev.x.copy(), ev.y.copy(), ev.t.copy(), ev.p.copy(), ev.width, ev.height)


def _subject(**changes: Any) -> Subject:
    fields = {
        "index": 1,
        "left_handed": False,
        "speed": 1.0,
        "hand_scale": 1.0,
        "offset": (0.0, 0.0),
        "tremor_px": 0.5,
    }
    return Subject(**{**fields, **changes})


# ---------------------------------------------------------------- 02: push_into outputs


_PUSH_INTO = """
ev = dmt22.io.read({path!r})[:2000]
n = len(ev)
dt = (np.uint16, np.uint16, np.int64, bool)
{setup}
report(lambda: dmt22.filters.FilterChain().push_into(ev, out))
"""


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (
            "out = tuple(np.zeros(n, d) for d in dt)\nfor a in out: a.setflags(write=False)",
            r"out\[0\] must be contiguous, aligned and writeable",
        ),
        (
            "a = np.zeros(n, np.uint16)\nout = (a, a, np.zeros(n, np.int64), np.zeros(n, bool))",
            r"out\[0\] and out\[1\] share memory",
        ),
        (
            "b = np.zeros(2 * n, np.uint16)\n"
            "out = (b[:n], b[n:], np.zeros(n, np.int64), np.zeros(n, bool))",
            None,  # separate halves of one buffer are fine
        ),
        (
            "x = np.array(ev.x)\nev = dmt22.Events(x, ev.y.copy(), ev.t.copy(), ev.p.copy())\n"
            "out = (x, np.zeros(n, np.uint16), np.zeros(n, np.int64), np.zeros(n, bool))",
            r"out\[0\] shares memory with the input's x",
        ),
    ],
    ids=["read-only", "same-array-twice", "halves-of-one-buffer", "aliases-the-input"],
)
def test_push_into_refuses_outputs_the_core_cannot_borrow(
    setup: str, message: str | None, tmp_path: Path
) -> None:
    code = _PUSH_INTO.format(path=str(edat24_path("pick")), setup=setup)
    got = run_isolated(code, tmp_path)
    if message is None:
        assert "result" in got, got
        return
    assert got.get("module") == "dmt22.errors", got
    assert got["raised"] == "Dmt22Error", got
    assert re.search(message, got["message"]), got


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (
            lambda n: tuple(
                np.zeros(2 * n, d)[::2] for d in (np.uint16, np.uint16, np.int64, bool)
            ),
            r"out\[0\] must be contiguous",
        ),
        (
            lambda n: (
                np.zeros(n),
                np.zeros(n, np.uint16),
                np.zeros(n, np.int64),
                np.zeros(n, bool),
            ),
            r"out\[0\] must be a 1-D array of uint16, got 1-D float64",
        ),
        (lambda n: (np.zeros(n, np.uint16),) * 3, r"out must be a tuple of 4 arrays, got 3"),
        (
            lambda n: tuple(np.zeros((n, 1), d) for d in (np.uint16, np.uint16, np.int64, bool)),
            r"out\[0\] must be a 1-D array",
        ),
        (
            lambda n: tuple(np.zeros(n - 1, d) for d in (np.uint16, np.uint16, np.int64, bool)),
            r"out\[0\] holds \d+ slots, fewer than",
        ),
        (lambda n: ([0] * n, [0] * n, [0] * n, [0] * n), r"out\[0\] must be a numpy array"),
        (lambda n: None, r"out must be a tuple of 4 arrays"),
    ],
    ids=["strided", "float64-x", "three", "2-D", "short", "lists", "None"],
)
def test_push_into_checks_its_outputs(events: dmt22.Events, make: Any, message: str) -> None:
    with pytest.raises(Dmt22Error, match=message):
        filters.FilterChain().push_into(events, make(len(events)))


def test_push_into_still_fills_good_outputs(events: dmt22.Events) -> None:
    n = len(events)
    out = tuple(np.empty(n, d) for d in (np.uint16, np.uint16, np.int64, np.bool_))
    k = filters.FilterChain().push_into(events, out)  # type: ignore[arg-type]
    want = filters.apply(events)
    np.testing.assert_array_equal(out[2][:k], want.t)


# ---------------------------------------------------------------- 10: labels

_SEG = [labels.Segment("PickUp", 0, 1000)]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: labels.step_labels([0, 1, 2], 0, _SEG), r"step_us must be in 1\.\."),
        (lambda: labels.step_labels([0, 1, 2], -1, _SEG), r"step_us must be in 1\.\."),
        (lambda: labels.step_labels([0, 1], 1.5, _SEG), r"step_us must be a whole number"),
        (lambda: labels.step_labels([0, np.nan], 30000, _SEG), r"times_us\[1\] = nan"),
        (lambda: labels.step_labels([0.5], 30000, _SEG), r"times_us\[0\] = 0\.5"),
        (lambda: labels.step_labels([2**63], 30000, _SEG), r"times_us"),
        (lambda: labels.step_labels(["a"], 30000, _SEG), r"times_us must hold whole numbers"),
        (lambda: labels.step_labels([[1], [1, 2]], 30000, _SEG), r"times_us must be an array"),
        (lambda: labels.step_labels(np.zeros((2, 2)), 30000, _SEG), r"times_us must be 1-dim"),
        (
            lambda: labels.step_labels([0], 30000, [labels.Segment("Dance", 0, 10)]),
            r"labels\[0\]: unknown class 'Dance'",
        ),
        (
            lambda: labels.step_labels([0], 30000, [labels.Segment("PickUp", 10**30, 0)]),
            r"labels\[0\]\.start_us must be in",
        ),
        (lambda: labels.step_labels([0], 30000, [("PickUp", 0, 1)]), r"must be a Segment"),
        (lambda: labels.segments_of([0, 1, 2], [0, 30000], 30000), r"differ in length: 3 and 2"),
        (lambda: labels.segments_of([0, 1], [0, 30000], 0), r"step_us must be in 1\.\."),
        (lambda: labels.segments_of(np.zeros((2, 2)), np.zeros((2, 2)), 30000), r"1-dimensional"),
        (lambda: labels.segments_of([0, 1], [0, np.inf], 30000), r"times\[1\] = inf"),
    ],
)
def test_step_labels_and_segments_of_check_their_arguments(call: Any, message: str) -> None:
    with pytest.raises(Dmt22Error, match=message):
        call()


def test_step_labels_still_takes_whole_float_times() -> None:
    np.testing.assert_array_equal(labels.step_labels(np.array([0.0, 500.0]), 1000, _SEG), [0, 0])
    assert labels.segments_of([0, 0, 1], [0, 10, 20], 10) == [(0, 0, 20), (1, 20, 30)]


# ---------------------------------------------------------------- 11: synth


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda ev: inject_noise(ev, seed=-1), r"seed must be in 0\.\."),
        (lambda ev: inject_noise(ev, seed=2**70), r"seed must be in 0\.\."),
        (lambda ev: inject_noise(ev, seed=1.5), r"seed must be a whole number"),
        (lambda ev: inject_noise(ev, leak_hz="a"), r"leak_hz must be a finite number"),
        (lambda ev: inject_noise(ev, shot_hz=math.inf), r"shot_hz must be a finite number"),
        (lambda ev: inject_noise(ev, leak_on_fraction="a"), r"leak_on_fraction must be a finite"),
        (
            lambda ev: inject_noise(dmt22.Events([1, 2], [1, 2], [-(2**62), 2**62], [1, 0])),
            r"the events span \d+ us, more than the 2\^62 us",
        ),
    ],
)
def test_inject_noise_checks_its_arguments(events: dmt22.Events, call: Any, message: str) -> None:
    with pytest.raises(Dmt22Error, match=message):
        call(events)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"duration_s": math.nan}, r"duration_s must be a finite number"),
        ({"duration_s": -1}, r"duration_s must be > 0"),
        ({"duration_s": 0}, r"duration_s must be > 0"),
        ({"duration_s": "1"}, r"duration_s must be a finite number"),
        ({"setup": "up"}, r"setup must be one of right, left, got 'up'"),
        ({"obj": "hammer"}, r"obj must be one of wii_remote, hard_disk_drive, screwdriver"),
        ({"seed": -1}, r"seed must be in 0\.\."),
        ({"seed": 0.5}, r"seed must be a whole number"),
        ({"take": -1}, r"take must be in 0\.\."),
    ],
)
def test_make_recording_checks_its_arguments(kw: dict[str, Any], message: str) -> None:
    args = {"setup": "right", "obj": "screwdriver", "take": 1, "seed": 0, "duration_s": 1, **kw}
    with pytest.raises(Dmt22Error, match=message):
        make_recording(_subject(), args.pop("setup"), args.pop("obj"), args.pop("take"), **args)


def test_a_huge_duration_is_a_limit_error_before_allocating(tmp_path: Path) -> None:
    code = """
from dmt22.synth import Subject, make_recording
s = Subject(index=1, left_handed=False, speed=1.0, hand_scale=1.0, offset=(0, 0), tremor_px=0.5)
report(lambda: make_recording(s, 'right', 'screwdriver', 1, seed=0, duration_s=1e12))
"""
    got = run_isolated(code, tmp_path)
    assert got.get("raised") == "LimitError", got
    assert "duration_s 1e+12 s is over the limit" in got["message"]


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"speed": 0.0}, r"speed must be > 0"),
        ({"speed": math.nan}, r"speed must be a finite number"),
        ({"hand_scale": -1.0}, r"hand_scale must be > 0"),
        ({"tremor_px": "a"}, r"tremor_px must be a finite number"),
        ({"offset": (0.0,)}, r"offset must be \(dx, dy\)"),
        ({"offset": (0.0, math.inf)}, r"offset must be a finite number"),
        ({"index": -1}, r"index must be in 0\.\."),
        ({"left_handed": "no"}, r"left_handed must be True or False"),
    ],
)
def test_a_subject_is_checked_when_made(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(Dmt22Error, match=message):
        _subject(**kw)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"duration_s": math.nan}, r"duration_s must be a finite number"),
        ({"duration_s": 1e12}, r"duration_s 1e\+12 s is over the limit"),
        ({"seed": -1}, r"seed must be in 0\.\."),
        ({"subjects": 0}, r"subjects must be in 1\.\."),
        ({"takes": 1.5}, r"takes must be a whole number"),
        ({"benches": -1}, r"benches must be in 0\.\."),
        ({"threads": 0}, r"threads must be in 1\.\.1024"),
    ],
)
def test_write_corpus_checks_its_arguments_before_writing(
    kw: dict[str, Any], message: str, tmp_path: Path
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        write_corpus(tmp_path / "c", **{"subjects": 1, "takes": 1, "duration_s": 1, **kw})
    assert not (tmp_path / "c").exists()


# ---------------------------------------------------------------- 12: Pipeline, Classifier


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"step_us": 1.5}, r"step_us must be a whole number"),
        ({"step_us": 0}, r"step_us must be in 1\.\."),
        ({"roi_edge": -1}, r"roi_edge must be in 1\.\.8192"),
        ({"roi_edge": 2**40}, r"roi_edge must be in 1\.\.8192"),
        ({"roi_min_events": -5}, r"roi_min_events must be in 0\.\."),
        ({"filters": [1]}, r"filters must be a mapping"),
        ({"mean": (1.0,), "std": (1.0,)}, r"need 4 values each for roi"),
        ({"mean": (0.0,) * 4, "std": (math.nan, 1.0, 1.0, 1.0)}, r"std\[0\] must be a finite"),
        ({"mean": (0.0,) * 4, "std": (1e-320, 1.0, 1.0, 1.0)}, r"std\[0\] = \S+: need std > 0"),
        ({"mean": (1e308, 0.0, 0.0, 0.0), "std": (1.0,) * 4}, r"mean\[0\] must be in"),
        ({"kind": "tbr", "tbr_crop": (0, 5)}, r"tbr_crop must be in 1\.\."),
        ({"kind": "tbr", "tbr_crop": 5}, r"tbr_crop must be \(width, height\)"),
        ({"kind": "tbr", "tbr_bits": 1.5}, r"tbr_bits must be a whole number"),
    ],
)
def test_a_pipeline_is_checked_when_made(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(Dmt22Error, match=message):
        Pipeline(**{"kind": "roi", **kw})


@pytest.mark.parametrize(
    ("mean", "std", "message"),
    [
        ([1, 2], [1, 2], r"need 4 values each for roi features"),
        ("abcd", "abcd", r"mean must hold numbers"),
        ([1, 2, 3, 4], [math.nan, 1, 1, 1], r"std\[0\] = nan is not a finite number"),
        ([1, 2, 3, 4], [0, 1, 1, 1], r"std\[0\] = 0: need std > 0"),
        ([[1, 2], [3]], [1, 1, 1, 1], r"mean must be an array of numbers"),
    ],
)
def test_with_normalisation_checks_as_the_model_loader_does(
    mean: Any, std: Any, message: str
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        Pipeline("roi").with_normalisation(mean, std)


def test_normalise_checks_the_feature_shape() -> None:
    pipe = Pipeline("roi").with_normalisation([1, 2, 3, 4], [1, 1, 1, 1])
    with pytest.raises(Dmt22Error, match=r"features must be shaped \(\.\.\., 4\)"):
        pipe.normalise(np.zeros((2, 3)))
    with pytest.raises(Dmt22Error, match=r"features must hold numbers"):
        pipe.normalise([["a"] * 4])
    assert pipe.normalise(np.ones((2, 4))).shape == (2, 4)


def test_a_pipeline_stream_advance_checks_its_time() -> None:
    with pytest.raises(Dmt22Error, match=r"t_us must be a whole number"):
        Pipeline("roi").stream().advance("x")  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def classifier() -> Any:
    require("onnxruntime", "dmt22[onnx]")
    from dmt22.run.infer import Classifier

    return Classifier("builtin:rn-roi")


@pytest.mark.parametrize(
    ("threads", "message"),
    [
        (1.5, r"threads must be a whole number"),
        (2**40, r"threads must be in 1\.\.1024"),
        (0, r"threads must be in 1\.\.1024"),
        (-1, r"threads must be in 1\.\.1024"),
        (True, r"threads must be a whole number"),
    ],
)
def test_classifier_threads_are_checked(classifier: Any, threads: Any, message: str) -> None:
    from dmt22.run.infer import Classifier

    with pytest.raises(Dmt22Error, match=message):
        Classifier("builtin:rn-roi", threads=threads)


def test_classifier_logits_check_the_input_shape(classifier: Any) -> None:
    with pytest.raises(Dmt22Error, match=r"features must be shaped"):
        classifier.logits(np.zeros((1, 5, 3), np.float32))
    with pytest.raises(Dmt22Error, match=r"features must be shaped \(steps, 4\)"):
        classifier.logits(np.zeros((1, 5, 4), np.float32))
    assert classifier.logits(np.zeros((5, 4), np.float32)).shape == (5, len(classifier.classes))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((10.5, 2), r"context_steps must be a whole number"),
        ((10, 2.0), r"lookahead_steps must be a whole number"),
        ((10, -1), r"lookahead_steps must be in 0\.\."),
        ((2**40, 2), r"context_steps must be in"),
        (("10", 2), r"context_steps must be a whole number"),
    ],
)
def test_classifier_stream_checks_its_step_counts(
    classifier: Any, args: tuple[Any, Any], message: str
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        classifier.stream(*args)


def test_classifier_stream_advance_checks_its_time(classifier: Any) -> None:
    with pytest.raises(Dmt22Error, match=r"t_us must be a whole number"):
        classifier.stream().advance("x")


# ---------------------------------------------------------------- 13: other public APIs


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"method": "stcf", "k": 2**70}, r"k must be in 0\.\."),
        ({"method": "stcf", "dt_us": 1.5}, r"dt_us must be a whole number"),
        ({"method": "baf", "dt_us": 2**70}, r"dt_us must be in"),
        ({"method": "dwf", "window_len": 2**70}, r"window_len must be in 0\.\."),
        ({"method": "dwf", "dis_thr_px": -2}, r"dis_thr_px must be in 0\.\."),
        ({"method": "dwf", "double_window": "x"}, r"double_window must be True or False"),
        ({"method": "dwf", "double_window": 1}, r"double_window must be True or False"),
    ],
)
def test_baseline_options_are_checked(
    events: dmt22.Events, kw: dict[str, Any], message: str
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        filters.apply(events, **kw)


def test_ragged_event_columns_are_a_bad_events_error() -> None:
    from dmt22.errors import BadEventsError

    with pytest.raises(BadEventsError, match=r"x must be a 1-D array of numbers") as e:
        dmt22.Events.from_mapping({"x": [[1], [1, 2]], "y": [1], "t": [0], "p": [1]})
    assert e.value.column == "x"


@pytest.mark.parametrize(
    ("call", "message", "error"),
    [
        (
            lambda: features.crop_frames(np.zeros(10, np.uint8), (2, 2)),
            r"frames must be",
            Dmt22Error,
        ),
        (
            lambda: features.crop_frames(np.zeros((1, 4, 4), np.uint8), 2),
            r"size must be",
            Dmt22Error,
        ),
        (lambda: features.crop_frames("abc", (2, 2)), r"frames must be", Dmt22Error),
        (
            lambda: features.crop_frames(np.zeros((1, 4, 4), np.uint8), (2, 2), max_bytes=-1),
            r"max_bytes must be in 0\.\.",
            Dmt22Error,
        ),
        (lambda: features.mirror_roi(np.zeros(6, np.float32)), r"2-dimensional", Dmt22Error),
        (lambda: features.mirror_roi("abc"), r"features must be 2-dimensional", Dmt22Error),
        (lambda: features.mirror_roi(np.zeros((1, 3))), r"shaped \(steps, 4\)", Dmt22Error),
        (lambda: features.mirror_roi(np.zeros((1, 4)), width=0), r"width must be >= 1", Dmt22Error),
        (lambda: features.mirror_roi(np.zeros((1, 4)), width=2**20), r"width", LimitError),
        (lambda: features.mirror_roi(np.zeros((1, 4)), width=1.5), r"whole number", Dmt22Error),
    ],
)
def test_crop_frames_and_mirror_roi_check_their_arguments(
    call: Any, message: str, error: type[Exception]
) -> None:
    with pytest.raises(error, match=message):
        call()


@pytest.mark.parametrize(
    ("edge", "message"), [(2**40, r"edge must be in 1\.\.8192"), (0, r"edge must be in 1\.\.8192")]
)
def test_roi_edge_is_limited_as_the_model_metadata_limits_it(
    events: dmt22.Events, edge: int, message: str
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        features.roi(events, edge=edge)


@pytest.mark.parametrize(
    ("path", "kw", "message"),
    [
        (AEDAT4, {"stream": 1.5}, r"stream must be a whole number"),
        (AEDAT4, {"stream": 2**70}, r"stream must be in"),
        (AEDAT2, {"chip": 5}, r"chip must be a string or None, got 5"),
        (AEDAT2, {"topic": 5}, r"topic must be a string or None"),
        (AEDAT2, {"width": 2**70}, r"sensor width must be a whole number"),
        (AEDAT2, {"width": -1}, r"sensor width must be >= 1"),
        (AEDAT2, {"height": 1.5}, r"sensor height must be a whole number"),
        (AEDAT2, {"flip_x": "no"}, r"flip_x must be True or False"),
    ],
)
def test_read_options_are_checked_before_the_core(
    path: Path, kw: dict[str, Any], message: str
) -> None:
    with pytest.raises(Dmt22Error, match=message):
        dmt22.io.read(path, **kw)


# ---------------------------------------------------------------- 14: integers in JSON


def _corpus_with_long_seed(tmp_path: Path) -> Path:
    root = write_corpus(tmp_path / "syn", subjects=1, takes=1, duration_s=1)
    text = (root / "corpus.json").read_text()
    (root / "corpus.json").write_text(text.replace('"seed": 0', '"seed": ' + "9" * 5000, 1))
    return root


def test_a_long_integer_in_corpus_json_is_a_bad_file_error(tmp_path: Path) -> None:
    from dmt22.learn.corpus import discover

    root = _corpus_with_long_seed(tmp_path)
    with pytest.raises(BadFileError, match=r"corpus\.json: an integer of 5000 digits") as e:
        discover(root)
    assert e.value.path == str(root / "corpus.json")


def test_denoise_bench_on_a_long_integer_in_corpus_json_exits_1(tmp_path: Path) -> None:
    root = _corpus_with_long_seed(tmp_path)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dmt22.cli",
            "denoise-bench",
            str(root),
            "--out",
            str(tmp_path / "db"),
            "--no-figures",
            "--quiet",
            "--methods",
            "chain",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("dmt22 denoise-bench: error: ")
    assert "an integer of 5000 digits" in proc.stderr


@pytest.mark.parametrize(
    "error", [BadFileError, BadModelError, Dmt22Error], ids=lambda e: e.__name__
)
def test_every_json_read_bounds_integer_digits(error: type[Dmt22Error]) -> None:
    from dmt22._schema import load_json

    with pytest.raises(error, match=r"an integer of 5000 digits"):
        load_json('{"a": ' + "7" * 5000 + "}", "where", error=error)
    assert load_json('{"a": ' + "7" * 100 + "}", "where", error=error) == {"a": int("7" * 100)}


def test_a_decision_message_with_a_long_integer_is_a_dmt22_error() -> None:
    from dmt22.run.decision import decode

    with pytest.raises(Dmt22Error, match=r"not a decision message"):
        decode('{"schema": ' + "1" * 5000 + "}")


def test_run_json_with_a_long_integer_is_a_bad_file_error(tmp_path: Path) -> None:
    from dmt22.learn.evaluate import read_run_info

    (tmp_path / "run.json").write_text('{"seed": ' + "9" * 5000 + "}")
    with pytest.raises(BadFileError, match=r"run\.json: an integer of 5000 digits"):
        read_run_info(tmp_path)
