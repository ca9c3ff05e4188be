"""Which Ray a grid runs on: its own, unless --ray-address or RAY_ADDRESS names a cluster.

Ray's plain ``ray.init()`` joins the last cluster ``ray start`` started on the machine (another
user's grid, perhaps paused with SIGSTOP: then the run hung). Here a real ``ray start --head``
runs beside the test, in a temp dir of its own (``RAY_TMPDIR``, so the machine's /tmp/ray is
not touched) and its own process group, killed after. Needs ray (dmt22[cluster]), not torch.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from dmt22.errors import Dmt22Error
from helpers import require

require("ray", "dmt22[cluster]")

from dmt22.learn import grid

pytestmark = pytest.mark.slow

# A child that inits Ray as `dmt22 grid` does by default (no --num-cpus) and prints the GCS
# address it ended on.
_INIT = (
    "import json, ray\n"
    "from dmt22.learn import grid\n"
    "grid._init_ray(grid._cluster_address(None), None)\n"
    "print(json.dumps(ray.get_runtime_context().gcs_address))\n"
    "ray.shutdown()\n"
)


@pytest.fixture
def head() -> Iterator[tuple[str, dict[str, str]]]:
    """A Ray head started by ``ray start`` in a temp dir; yields its address and the
    environment (RAY_TMPDIR) under which ``ray.init()`` finds it."""
    tmp = tempfile.mkdtemp(prefix="rh", dir="/tmp")  # short: Ray's sockets live below it
    env = {**os.environ, "RAY_TMPDIR": tmp, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    argv = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--port=0"]
    argv += ["--num-cpus=1", "--include-dashboard=false", "--node-ip-address=127.0.0.1"]
    argv += ["--disable-usage-stats", "--block"]
    proc = subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its daemons stay in its process group
    )
    try:
        current = Path(tmp) / "ray" / "ray_current_cluster"
        deadline = time.monotonic() + 60
        while not current.exists() or not current.read_text().strip():
            assert proc.poll() is None, f"ray start exited with {proc.returncode}"
            assert time.monotonic() < deadline, "ray start did not come up in 60 s"
            time.sleep(0.2)
        yield current.read_text().strip(), env
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the head and every daemon it started
        proc.wait(30)
        shutil.rmtree(tmp, ignore_errors=True)


def _init_in_child(env: dict[str, str]) -> str:
    """The GCS address a grid's Ray init ends on, in a child under `env`."""
    proc = subprocess.run(
        [sys.executable, "-c", _INIT], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    address: str = json.loads(proc.stdout.strip().splitlines()[-1])
    return address


def test_a_grid_starts_its_own_ray_beside_a_running_cluster(
    head: tuple[str, dict[str, str]],
) -> None:
    address, env = head
    assert _init_in_child(env) != address  # before: joined the head ray start had started
    # RAY_ADDRESS, Ray's own way to name a cluster, still joins it
    assert _init_in_child({**env, "RAY_ADDRESS": address}) == address


def test_the_cluster_is_the_one_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert grid._cluster_address(None) is None
    assert grid._cluster_address("auto") == "auto"
    monkeypatch.setenv("RAY_ADDRESS", "")
    assert grid._cluster_address(None) is None
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    assert grid._cluster_address(None) == "10.0.0.1:6379"
    assert grid._cluster_address("auto") == "auto"
    with pytest.raises(Dmt22Error, match="RAY_ADDRESS"):  # --num-cpus is for a local Ray
        grid.run_grid("corpus", "out", num_cpus=2)
