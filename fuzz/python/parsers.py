"""Coverage-guided fuzzing of dmt22's Python-side parsers with atheris (docs/robustness.md).

Each target feeds one input to one parser and lets only the contract through: a result or a
``dmt22.errors`` class. Anything else (another exception, a hang, a crash) is a finding.

    python fuzz/python/parsers.py TARGET [libFuzzer options] [CORPUS ...]

Targets: npz, npy, hdf5, csv, labels, corpus_json, model_metadata, run_json, ros1 (a ROS 1
bag) and mcap (a lone ROS 2 MCAP file), the last two through rosbags. Without atheris,
``replay(TARGET, data)`` runs one input (tests/test_fuzz_replay.py replays every file of
``fuzz/python/corpus/TARGET/``, so a saved finding stays a regression test).
"""

from __future__ import annotations

import io
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

_SCRATCH = Path(tempfile.mkdtemp(prefix="dmt22-atheris-"))


def _file(name: str, data: bytes) -> Path:
    path = _SCRATCH / name
    path.write_bytes(data)
    return path


def npz(data: bytes) -> Any:
    """Read an npz with the checked reader."""
    from dmt22.io.npz import read_npz

    return read_npz(Path("fuzz.npz"), file=io.BytesIO(data))


def npy(data: bytes) -> Any:
    """Read an npy whole and memory-mapped."""
    from dmt22._paths import load_npy

    path = _file("fuzz.npy", data)
    return load_npy(path), load_npy(path, mmap=True)


def hdf5(data: bytes) -> Any:
    """Read an HDF5 event file in time chunks and whole."""
    from dmt22.io import h5

    n = 0
    for chunk in h5.iter_chunks(Path("fuzz.h5"), 10_000, 4096, file=io.BytesIO(data)):
        n += len(chunk)
        if n > 1 << 20:
            break
    return h5.read(Path("fuzz.h5"), file=io.BytesIO(data))


def csv(data: bytes) -> Any:
    """Read an event CSV."""
    from dmt22.io.codecs import read_memory

    return read_memory(Path("fuzz.csv"), "csv", None, None, io.BytesIO(data))


def labels(data: bytes) -> Any:
    """Read a labels CSV."""
    from dmt22.labels import read_labels

    return read_labels(_file("fuzz_labels.csv", data))


def corpus_json(data: bytes) -> Any:
    """Check a corpus.json."""
    from dmt22._schema import check_corpus_manifest

    root = _SCRATCH / "corpus"
    root.mkdir(exist_ok=True)
    (root / "corpus.json").write_bytes(data)
    return check_corpus_manifest(root)


def model_metadata(data: bytes) -> Any:
    """Check a model's dmt22 metadata and build its pipeline."""
    from dmt22 import _schema
    from dmt22.errors import BadModelError
    from dmt22.features.pipeline import Pipeline

    info = _schema.load_json(data, "fuzz", error=BadModelError)
    info = _schema.check_model_metadata(info, "fuzz", 1)
    return Pipeline.from_dict(info["pipeline"])


def run_json(data: bytes) -> Any:
    """Load a run folder from its run.json (its one fold has no predictions)."""
    from dmt22.learn.evaluate import load_run

    run = _SCRATCH / "run"
    (run / "f0").mkdir(parents=True, exist_ok=True)
    (run / "run.json").write_bytes(data)
    return load_run(run)


def _bag(name: str, data: bytes) -> Any:
    import dmt22

    path = _file(name, data)
    n = 0
    for chunk in dmt22.io.iter_chunks(path, step_us=30_000):
        n += len(chunk)
        if n > 1 << 20:
            break
    return dmt22.io.info(path), len(dmt22.io.read(path))


def ros1(data: bytes) -> Any:
    """Read a ROS 1 bag (rosbags' reader, then dmt22's message decoding) in chunks and whole."""
    return _bag("fuzz.bag", data)


def mcap(data: bytes) -> Any:
    """Read a lone ROS 2 MCAP file in chunks and whole."""
    return _bag("fuzz.mcap", data)


TARGETS: dict[str, Callable[[bytes], Any]] = {
    f.__name__: f
    for f in (npz, npy, hdf5, csv, labels, corpus_json, model_metadata, run_json, ros1, mcap)
}


def replay(target: str, data: bytes) -> None:
    """Run `data` through `target`; raise AssertionError unless it keeps the contract."""
    import warnings

    from dmt22.errors import Dmt22Error

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            TARGETS[target](data)
    except Dmt22Error:
        pass


def main() -> None:
    """Fuzz the target named by the first argument."""
    import atheris

    target = sys.argv.pop(1)
    with atheris.instrument_imports(include=["dmt22"]):
        import dmt22
        import dmt22._paths
        import dmt22._schema
        import dmt22.features.pipeline
        import dmt22.io.codecs
        import dmt22.io.h5
        import dmt22.io.npz
        import dmt22.io.ros
        import dmt22.labels
        import dmt22.learn.evaluate  # noqa: F401

    atheris.Setup(sys.argv, lambda data: replay(target, data))
    atheris.Fuzz()


if __name__ == "__main__":
    main()
