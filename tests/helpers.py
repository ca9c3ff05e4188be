"""Test helpers: the real EDAT24 samples, seeded synthetic streams, and hostile cases run in a
child under an address-space limit (:func:`run_limited`, :func:`run_isolated`, :func:`run_cli`)."""

from __future__ import annotations

import importlib
import json
import os
import resource
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol, TypeVar

import dmt22
import numpy as np
import pytest

EDAT24 = Path(__file__).resolve().parents[1] / "data" / "edat24"
SAMPLES = ("idle", "pick", "place", "screw")


#: CI's ``DMT22_REQUIRE_ALL=1``: every optional package must be there, no test skips for one.
REQUIRE_ALL = bool(os.environ.get("DMT22_REQUIRE_ALL"))


def require(module: str, extra: str) -> Any:
    """Import `module` for a test, or skip it naming the extra that has it.

    Under ``DMT22_REQUIRE_ALL=1`` (CI) nothing skips: a missing module fails with its
    ImportError, so the torch, onnxruntime and peer tests always run there.
    """
    if REQUIRE_ALL:
        return importlib.import_module(module)
    return pytest.importorskip(module, reason=f"needs {extra}")


#: The filter chain's lean loops by the DMT22_KERNEL value that forces each, and their names.
FILTER_KERNELS = {"portable": "portable", "avx2": "AVX2", "avx512": "AVX-512"}


@contextmanager
def forced_filter_kernel(key: str) -> Iterator[None]:
    """Chains made inside run the lean loop `key` (a DMT22_KERNEL value, see FILTER_KERNELS).

    Where the CPU lacks it, the test is skipped with a reason naming the CPU and what it lacks,
    after checking that the chain falls back and says so (a CPU feature cannot be installed, so
    this skips under ``DMT22_REQUIRE_ALL=1`` too). The outer DMT22_KERNEL is restored after.
    """
    from dmt22 import _core
    from dmt22.run.bench import cpu_model

    name = FILTER_KERNELS[key]
    before = os.environ.get("DMT22_KERNEL")
    os.environ["DMT22_KERNEL"] = key
    try:
        if name not in _core.filter_kernels():
            note = _core.filter_kernel_note()
            assert note is not None
            assert "lacks" in note, note
            assert _core.filter_kernel() in _core.filter_kernels()
            pytest.skip(f"the {name} loop is not tested here: {cpu_model()}: {note}")
        assert _core.filter_kernel() == name
        assert _core.filter_kernel_note() is None
        yield
    finally:
        if before is None:
            os.environ.pop("DMT22_KERNEL", None)
        else:
            os.environ["DMT22_KERNEL"] = before


#: Keys of an exported model's ``metadata_props`` (dmt22.learn.export.model_metadata).
MODEL_KEYS = {"dmt22", "classes", "step_us", "feature_kind", "sensor", "filters", "normalisation"}


def assert_no_machine_traces(model: str | os.PathLike[str]) -> None:
    """Assert that an exported ONNX file holds nothing of the machine that made it.

    No stack trace or path (the exporter's node ``metadata_props`` hold both), no node or
    value doc strings, no metadata but dmt22's own.
    """
    onnx = require("onnx", "dmt22[onnx]")
    data = Path(model).read_bytes()
    root = str(Path(__file__).resolve().parents[1]).encode()
    for text in (b"/work/", b'File "', b"site-packages", b"pkg.torch", root):
        assert text not in data, f"{model} holds {text!r}"
    proto = onnx.load_from_string(data)
    assert {e.key for e in proto.metadata_props} == MODEL_KEYS
    graphs = [proto.graph, *proto.functions]
    for g in graphs:
        values = [*getattr(g, "input", []), *getattr(g, "output", []), *g.value_info]
        for item in [*g.node, *values]:
            assert not item.doc_string, f"{model}: {item.name} has a doc string"
            assert not item.metadata_props, f"{model}: {item.name} has metadata"


def edat24_path(name: str) -> Path:
    path = EDAT24 / f"{name}_example_events.npy"
    if not path.exists():
        pytest.fail(f"EDAT24 sample missing: {path} (the repository's data/edat24 holds them)")
    return path


class _Splits(Protocol):
    def _set_min_events_per_thread(self, n: int) -> None: ...


S = TypeVar("S", bound=_Splits)


def split_everywhere(acc: S) -> S:
    """`acc` (a core accumulator) with its pushes split across threads from one event per
    piece, so that small test streams take the threaded path."""
    acc._set_min_events_per_thread(1)
    return acc


def random_stream(n: int, seed: int = 0, width: int = 240, height: int = 180) -> dmt22.Events:
    """A seeded stream with noise, one hot pixel and bursts of equal timestamps."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, width, n)
    y = rng.integers(0, height, n)
    hot = rng.random(n) < 0.1
    x[hot], y[hot] = 7, 9
    t = np.cumsum(rng.integers(0, 3, n))
    p = rng.random(n) < 0.5
    return dmt22.Events(x, y, t, p, width, height)


def assert_chunks_join_to(chunks: list[dmt22.Events], expected: dmt22.Events) -> None:
    """Every chunk is on the expected sensor and the chunks joined are the stream, all columns."""
    for i, c in enumerate(chunks):
        assert c.sensor == expected.sensor, f"chunk {i} is on {c.sensor}, not {expected.sensor}"
    if not chunks:
        assert len(expected) == 0
        return
    joined = dmt22.Events(
        np.concatenate([c.x for c in chunks]),
        np.concatenate([c.y for c in chunks]),
        np.concatenate([c.t for c in chunks]),
        np.concatenate([c.p for c in chunks]),
        expected.width,
        expected.height,
    )
    for name in ("x", "y", "t", "p"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(expected, name), name)


def socketless_queue(limit: int, max_events: int) -> Any:
    """A live receiver without a socket (:class:`dmt22.run.live._Receiver`): items are
    ``(tag, n)`` and hold ``n`` events, so the queue's bounds and counts can be driven by hand."""
    from dmt22 import _core
    from dmt22.run import live

    class Closed:
        def close(self) -> None:
            pass

    class Queue(live._Receiver):
        def __init__(self) -> None:
            self._decoder = _core.JaerUdpDecoder()
            self._sock = Closed()
            self._start("test", limit, max_events, [])

        def _receive(self) -> None:
            pass

        @staticmethod
        def _events_in(item: Any) -> int:
            return int(item[1])

    return Queue()


def run_limited(
    code: str, cwd: Path, limit: int, timeout: float
) -> subprocess.CompletedProcess[str]:
    """Run Python `code` in a child under an address-space limit of `limit` bytes.

    Few malloc arenas and threads, so the limit measures the data, not them; a hang past
    `timeout` (s) fails the test (TimeoutExpired), never the suite.
    """
    env = {**os.environ, "MALLOC_ARENA_MAX": "2", "RAYON_NUM_THREADS": "2"}
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)),
        env=env,
        cwd=cwd,
        check=False,
    )


#: Bytes of address space a hostile case runs under (``RLIMIT_AS``, 2 GiB).
HOSTILE_LIMIT = 2 << 30

#: Code :func:`run_isolated` runs before a case: ``report(work)`` prints one JSON line of what
#: ``work()`` ended in, ``{"result": repr(out)}`` or ``{"raised": class name, "module": its
#: module, "message": str(e)}``. ``json``, ``sys``, ``numpy as np`` and ``dmt22`` are imported.
REPORT = r"""
import json, sys
import numpy as np
import dmt22

def report(work):
    try:
        out = work()
    except BaseException as e:
        print(json.dumps({"raised": type(e).__name__, "module": type(e).__module__,
                          "message": str(e)}))
    else:
        print(json.dumps({"result": repr(out)}))
"""


def run_isolated(
    code: str, cwd: Path, timeout: float = 120, limit: int = HOSTILE_LIMIT
) -> dict[str, Any]:
    """Run `code` (after :data:`REPORT`, ending in ``report(...)``) in a child under `limit`
    bytes of address space, and return what it reported.

    A signal or crash (a non-zero exit) fails the test; so does a hang past `timeout` (s).
    """
    proc = run_limited(REPORT + code, cwd, limit, timeout)
    assert proc.returncode == 0, f"signal or crash ({proc.returncode}): {proc.stderr[-2000:]}"
    got: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return got


def run_cli(
    args: list[str], cwd: Path, limit: int | None = HOSTILE_LIMIT
) -> subprocess.CompletedProcess[str]:
    """Run ``dmt22 ARGS`` in a child (under `limit` bytes of address space when given; torch
    cannot map under it, so its commands pass None); a hang past 240 s fails the test."""
    code = f"import sys; from dmt22.cli import main; sys.exit(main({args!r}))"
    if limit is not None:
        return run_limited(code, cwd, limit, 240)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=240
    )


def one_error_line(proc: subprocess.CompletedProcess[str], command: str, status: int = 1) -> str:
    """The one line ``dmt22 COMMAND: error: ...`` a user error of `proc` printed (exit `status`:
    1, or 2 for argparse's; no traceback, no other line naming an error)."""
    assert proc.returncode == status, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.replace("\r", "\n").splitlines() if "error" in line]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"dmt22 {command}: error: "), proc.stderr
    return lines[0]


def fifo_reader(fifo: Path, got: list[bytes]) -> threading.Thread:
    """Start a thread that reads `fifo` to its end into `got`."""

    def read() -> None:
        with open(fifo, "rb") as f:
            got.append(f.read())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t
