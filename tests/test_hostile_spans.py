"""Sizes from time spans never take the process down (docs/design.md, Bad input).

Each case runs in its own process under an address-space limit (``RLIMIT_AS``, 2 GiB unless
the case says less) and prints what it ended in: a result (and its size) or the named
exception. A long pause is real data (a camera left running); every one of these cases used to
end in SIGABRT (an infallible allocation past the ``max_bytes`` check) or in a
``PanicException`` (numpy could not allocate inside ``TbrAccumulator.push``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import REPORT, require, run_limited

HOUR_US = 3600 * 1_000_000
DAY_US = 24 * HOUR_US

_PRELUDE = (
    REPORT
    + r"""
from dmt22 import Events

def two(t1, width=240, height=180):
    return Events(np.array([1, 2], np.uint16), np.array([1, 2], np.uint16),
                  np.array([0, t1], np.int64), np.array([True, False]), width, height)
"""
)

# case -> (code run after the prelude, ending in report(...); what it must end in, an exception
# class or the repr of the result; RLIMIT_AS)
CASES: dict[str, tuple[str, str, int]] = {
    # 39.6 M steps of 1 ms: 950 MB of steps plus their copy as arrays
    "roi_11_hours_at_1_ms": (
        f"report(lambda: len(dmt22.features.roi(two({11 * HOUR_US}), step_us=1000)[0]))",
        "LimitError",
        2 << 30,
    ),
    "roi_advance_40_m_steps": (
        "acc = dmt22.features.RoiAccumulator(240, 180, step_us=1000)\n"
        "acc.push(two(0)[:1])\n"
        "report(lambda: len(acc.advance(40_000_000 * 1000)[0]))",
        "LimitError",
        2 << 30,
    ),
    # 20,000 frames of 240 x 180: 864 MB, within max_bytes and the address space
    "tbr_advance_10_minutes": (
        "acc = dmt22.features.TbrAccumulator(240, 180)\n"
        "acc.push(two(0)[:1])\n"
        "report(lambda: len(acc.advance(600 * 1_000_000)[0]))",
        "20000",
        2 << 30,
    ),
    # max_bytes raised past memory: numpy cannot allocate the 864 MB of frames of the push
    "tbr_push_numpy_cannot_allocate": (
        "acc = dmt22._core.TbrAccumulator(240, 180, max_bytes=1 << 40)\n"
        "report(lambda: len(acc.push(two(600 * 1_000_000))[0]))",
        "LimitError",
        512 << 20,
    ),
    # about 3.7 G noise events at the default rates
    "noise_over_11_days": (
        "from dmt22.synth import inject_noise\n"
        f"report(lambda: len(inject_noise(two({11 * DAY_US})).events))",
        "LimitError",
        2 << 30,
    ),
    # 1.2 M steps through the BiLSTM at once: onnxruntime cannot get its 1.2 GB buffer
    "classify_batch_10_hours": (
        "from dmt22.run.infer import Classifier\n"
        f"report(lambda: len(Classifier('builtin:rn-roi').predict(two({10 * HOUR_US})).times))",
        "LimitError",
        2 << 30,
    ),
    # reading by time: one empty chunk per 30 ms of a 2^62 us pause would be 1.5 * 10^14 of
    # them (from memory: their ends, an abort; from a file: a read that never ends)
    "chunks_by_time_npz_2_62_us": (
        "np.savez('far.npz', **{k: getattr(two(1 << 62), k) for k in 'xytp'}, width=240,"
        " height=180)\n"
        "report(lambda: len(list(dmt22.io.iter_chunks('far.npz', step_us=30_000))))",
        "LimitError",
        2 << 30,
    ),
    "chunks_by_time_aedat4_2_62_us": (
        "dmt22.io.write('far.aedat4', two(1 << 62))\n"
        "report(lambda: len(list(dmt22.io.iter_chunks('far.aedat4', step_us=30_000))))",
        "LimitError",
        2 << 30,
    ),
    # (HDF5 times past +-2^62 us are refused as wrapping)
    "chunks_by_time_hdf5_2_61_us": (
        "import h5py\n"
        "e = two(1 << 61)\n"
        "with h5py.File('far.h5', 'w') as f:\n"
        "    [f.create_dataset(f'events/{k}', data=getattr(e, k)) for k in 'xytp']\n"
        "    f.attrs['width'], f.attrs['height'] = 240, 180\n"
        "report(lambda: len(list(dmt22.io.iter_chunks('far.h5', step_us=30_000))))",
        "LimitError",
        2 << 30,
    ),
    "chunks_by_time_ros_blocks_2_62_us": (
        "from dmt22.io.ros import rechunk\n"
        "e = two(1 << 62)\n"
        "report(lambda: len(list(rechunk('far.bag', iter([e[:1], e[1:]]), 30_000, 1 << 62))))",
        "LimitError",
        2 << 30,
    ),
    # the viewer and the videos step through a pause: 1.5 * 10^14 steps would never end
    "view_panels_2_62_us": (
        "from dmt22.view.panels import recording_panels\n"
        "report(lambda: len(list(recording_panels(two(1 << 62), None))))",
        "LimitError",
        2 << 30,
    ),
    # a crop is a frame size: past the largest sensor, or frames past max_bytes, before numpy
    "tbr_crop_2_31_pixels": (
        f"report(lambda: len(dmt22.features.tbr(two({10**7}), crop=(1 << 31, 1 << 31))[1]))",
        "LimitError",
        2 << 30,
    ),
    "tbr_crop_8192_over_max_bytes": (
        f"report(lambda: len(dmt22.features.tbr(two({10**7}), crop=(8192, 8192))[1]))",
        "LimitError",
        2 << 30,
    ),
    "crop_frames_2_20_pixels": (
        "frames = np.zeros((2, 10, 10), np.uint8)\n"
        "report(lambda: len(dmt22.features.crop_frames(frames, (1 << 20, 1 << 20))))",
        "LimitError",
        2 << 30,
    ),
    # AEDAT 2.0 keeps 32-bit times: a pause that its reader would unwrap to another time
    "aedat2_write_pause_2_32_us": (
        f"report(lambda: dmt22.io.write('p.aedat', two({(1 << 32) + 4})))",
        "BadEventsError",
        2 << 30,
    ),
    "cli_classify_stream_2_62_us": (
        "from dmt22.cli import main\n"
        "np.savez('far.npz', **{k: getattr(two(1 << 62), k) for k in 'xytp'}, width=240,"
        " height=180)\n"
        "report(lambda: main(['classify', 'builtin:rn-roi', 'far.npz', '--stream']))",
        "1",
        2 << 30,
    ),
    "cli_features_roi_14_days": (
        "import tempfile, os\n"
        "from dmt22.cli import main\n"
        "d = tempfile.mkdtemp()\n"
        "p = os.path.join(d, 'long.aedat4')\n"
        f"dmt22.io.write(p, two({14 * DAY_US}))\n"
        "report(lambda: main(['features', p, '--kind', 'roi', '-o', os.path.join(d, 'f.npz')]))",
        "1",
        2 << 30,
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_long_span_ends_in_a_result_or_a_limit_error(name: str, tmp_path: Path) -> None:
    code, want, limit = CASES[name]
    if "classify" in name:
        require("onnxruntime", "dmt22[onnx]")
    if "hdf5" in name:
        require("h5py", "dmt22[h5]")
    proc = run_limited(_PRELUDE + code, tmp_path, limit, timeout=300)
    assert proc.returncode == 0, f"signal or crash ({proc.returncode}): {proc.stderr[-2000:]}"
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    if want.isdigit():
        assert got.get("result") == want, (got, proc.stderr[-2000:])  # repr of the int
        if name.startswith("cli_"):
            err = proc.stderr.strip().splitlines()
            assert len(err) == 1, err
            assert "over the limit" in err[0], err
        return
    assert got.get("raised") == want, got
    assert got["module"] == "dmt22.errors", got
