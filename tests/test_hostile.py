"""Hostile inputs never take the process down (docs/design.md, Bad input).

Each case of tests/hostile_cases.py runs in its own process under an address-space limit
(``RLIMIT_AS``, 2 GiB), so an allocation sized by the input fails there instead of paging the
machine, and must end in the named exception expected here (or the CLI's status 1 and one
line), never in a signal (SIGABRT from "memory allocation failed", SIGKILL), a hang or the
wrong kind of exception.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import REQUIRE_ALL
from hostile_cases import CASES, MODELS, prepare

LIMIT_AS = 2 << 30
HERE = Path(__file__).parent

try:
    import onnx  # noqa: F401
    import onnxruntime  # noqa: F401

    HAVE_ONNX = True
except ImportError:
    if REQUIRE_ALL:
        raise
    HAVE_ONNX = False

# case -> the exception class it must raise (dmt22.errors), or (CLI command, text in its line)
EXPECTED: dict[str, str | tuple[str, str]] = {
    "tbr_many_wraps": "LimitError",
    "cli_tbr_many_wraps": ("features", "max_bytes"),
    "tbr_71_minute_gap": "LimitError",
    "cli_tbr_71_minute_gap": ("features", "gap.aedat"),
    "cli_denoise_bench_aedat2_wrap_jump": ("denoise-bench", "inject noise into shorter pieces"),
    "csv_header_size_not_a_number": "BadFileError",
    "dat_huge_width": "LimitError",
    "dat_width_not_a_number": "BadFileError",
    "tbr_stream_advance_gap": "LimitError",
    "roi_gap_past_max_bytes": "LimitError",
    "aedat4_huge_sensor_read": "LimitError",
    "cli_filter_aedat4_huge_sensor": ("filter", "8192"),
    "cli_features_aedat4_huge_sensor": ("features", "8192"),
    "aedat4_inflated_packet": "BadFileError",
    "aedat4_read_ahead_of_bombs": "BadFileError",
    "dv_wire_inflated_packet": "BadFileError",
    "dv_wire_huge_sensor": "LimitError",
    "sparse_4gib_aedat2_read": "LimitError",
    "sparse_4gib_evt3_read": "LimitError",
    "sparse_4gib_aedat4_read": "LimitError",
    "user_sensor_filter_chain": "LimitError",
    "user_sensor_tbr": "LimitError",
    "user_sensor_events": "LimitError",
    "model_huge_sensor": "BadModelError",
    "model_1us_step": "BadModelError",
    "model_metadata_list": "BadModelError",
    "model_metadata_null": "BadModelError",
    "model_classes_int": "BadModelError",
    "model_classes_string": "BadModelError",
    "model_classes_repeat": "BadModelError",
    "model_classes_vs_outputs": "BadModelError",
    "model_nan_std": "BadModelError",
    "model_deep_nesting": "BadModelError",
    "model_step_bool": "BadModelError",
    "cli_classify_huge_sensor": ("classify", "pipeline.width"),
    "npz_directory_claims_2gb": "LimitError",
    "npz_header_claims_too_much": "BadFileError",
    "npz_object_member": "BadFileError",
    "npz_object_field": "BadFileError",
    "npz_not_a_zip": "BadFileError",
    "npz_too_many_members": "BadFileError",
    "npz_npy_version_3": "BadFileError",
    "npz_member_cut_short": "BadFileError",
    "label_end_1e30": "BadFileError",
    "label_negative_start": "BadFileError",
    "corpus_dotdot": "BadFileError",
    "corpus_absolute": "BadFileError",
    "corpus_symlink_out": "BadFileError",
    "corpus_not_a_list": "BadFileError",
    "corpus_deep_nesting": "BadFileError",
    "fifo_read": "BadFileError",
    "cli_info_fifo": ("info", "not a regular file"),
    "core_reader_fifo": "BadFileError",
    "labels_fifo": "BadFileError",
}
# the key or attribute each named error must carry
ATTRS = {
    "model_huge_sensor": {"key": "pipeline.width"},
    "model_1us_step": {"key": "pipeline.step_us"},
    "model_classes_int": {"key": "classes"},
    "model_classes_string": {"key": "classes"},
    "model_classes_vs_outputs": {"key": "classes"},
    "model_nan_std": {"key": "pipeline.std"},
    "aedat4_huge_sensor_read": {"size": 65534, "limit": 8192},
    "npz_directory_claims_2gb": {"size": 2_000_000_000},
    "user_sensor_events": {"size": 20000, "limit": 8192},
    "dat_huge_width": {"size": 100000, "limit": 8192},
}

# text the error's message must hold: the refusal that was meant, not another one on the way
MESSAGES = {
    "npz_header_claims_too_much": "but the zip directory holds",
    "npz_object_member": "member 't': object arrays are not read",
    "npz_object_field": "member 't': object arrays are not read",
    "npz_not_a_zip": "not a readable npz (zip) file",
    "npz_too_many_members": "1025 members, more than the 1024 read",
    "npz_npy_version_3": "npy version (3, 0) is not read",
    "npz_member_cut_short": "ends after 10 of 64 bytes",
    "csv_header_size_not_a_number": "'x@-1': the size after @ must be a whole number of pixels",
    "dat_width_not_a_number": "'% Width -5' is not a whole number of pixels",
}


# a smaller limit where the case would otherwise read gigabytes before reaching 2 GiB
LIMITS = {
    "sparse_4gib_aedat2_read": 512 << 20,
    "sparse_4gib_evt3_read": 512 << 20,
    "sparse_4gib_aedat4_read": 512 << 20,
}


def test_every_case_has_an_expectation() -> None:
    assert set(EXPECTED) == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_case_ends_in_a_named_error(name: str, tmp_path: Path) -> None:
    if name in MODELS and not HAVE_ONNX:
        pytest.skip("needs dmt22[onnx]")
    prepare(name, tmp_path)
    limit = LIMITS.get(name, LIMIT_AS)
    # few malloc arenas and threads, so the address-space limit measures the data, not them
    env = {**os.environ, "MALLOC_ARENA_MAX": "2", "RAYON_NUM_THREADS": "2"}
    proc = subprocess.run(
        [sys.executable, str(HERE / "hostile_cases.py"), name, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)),
        env=env,
        check=False,
    )
    assert proc.returncode == 0, f"signal or crash ({proc.returncode}): {proc.stderr[-2000:]}"
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    want = EXPECTED[name]
    if isinstance(want, tuple):
        result = got.get("cli")
        assert result is not None, got
        command, text = want
        err = result["stderr"]
        assert result["status"] == 1, got
        assert err.startswith(f"dmt22 {command}: error: "), err
        assert err.count("\n") == 1, err
        assert "Traceback" not in err, err
        assert text in err, err
        return
    assert got.get("raised") == want, got
    assert got["module"] == "dmt22.errors", got
    assert MESSAGES.get(name, "") in got["message"], got
    for key, value in ATTRS.get(name, {}).items():
        assert got["attrs"].get(key) == value, got


def test_checked_npz_reader_equals_numpy(tmp_path: Path) -> None:
    import numpy as np
    from dmt22.io.npz import read_npz

    cols = {
        "x": np.arange(50, dtype=np.uint16),
        "t": np.arange(50, dtype=np.int64) * 7,
        "f": np.asfortranarray(np.arange(12.0).reshape(3, 4)),
        "empty": np.zeros((0, 3), np.float32),
        "width": np.int64(240),
    }
    for save in (np.savez, np.savez_compressed):
        path = tmp_path / f"{save.__name__}.npz"
        save(path, **cols)
        got = read_npz(path)
        with np.load(path, allow_pickle=False) as ref:  # numpy's own reader
            assert sorted(got) == sorted(ref.files)
            for k in ref.files:
                assert got[k].dtype == ref[k].dtype
                np.testing.assert_array_equal(got[k], ref[k])
        assert got["x"].flags.writeable


def test_python_atomic_output_keeps_permissions(tmp_path: Path) -> None:
    from dmt22._atomic import atomic_output

    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    target.chmod(0o640)
    with atomic_output(target) as f:
        f.write(b"new")
    assert target.read_bytes() == b"new"
    assert target.stat().st_mode & 0o777 == 0o640

    def interrupted() -> None:
        with atomic_output(target) as f:
            f.write(b"half")
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        interrupted()
    assert target.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
