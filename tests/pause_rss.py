"""Peak memory of every command on a recording with a 10-minute pause, and without it.

A real EDAT24 sample, and the same sample with every event after its middle moved 600 s later
(a camera left running). Each command runs in its own process (``python -m dmt22.cli``) under
an address-space limit of 2 GiB; its peak RSS comes from ``wait4``. ``dmt22 live`` is fed by
``dmt22 replay`` over UDP (unpaced). tests/test_pause.py asserts the contract on these runs;
run this file to print the table in docs/robustness.md::

    python tests/pause_rss.py [SAMPLE [COMMAND...]]
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import dmt22
from broker import free_udp_port, udp_bound

EDAT24 = Path(__file__).resolve().parents[1] / "data" / "edat24"
LIMIT_AS = 2 << 30
PAUSE_US = 600_000_000
MODEL = "builtin:rn-roi"

#: name -> argv after ``dmt22`` ({rec}: the recording, {out}: a fresh folder)
COMMANDS: dict[str, list[str]] = {
    "filter": ["filter", "{rec}", "-o", "{out}/f.npz"],
    "features --kind roi": ["features", "{rec}", "--kind", "roi", "-o", "{out}/r.npz"],
    "features --kind tbr": ["features", "{rec}", "--kind", "tbr", "-o", "{out}/t.npz"],
    # the dense span asked for past --max-bytes (64 MiB): refused in one line, both times
    "features --kind tbr --max-bytes 64M": [
        "features",
        "{rec}",
        "--kind",
        "tbr",
        "--max-bytes",
        str(64 << 20),
        "-o",
        "{out}/t.npz",
    ],
    "view --save": ["view", "{rec}", "--save", "{out}/v.rrd"],
    "render": ["render", "{rec}", "-o", "{out}/v.mp4", "--model", MODEL],
    "classify": ["classify", MODEL, "{rec}"],
    "classify --stream": ["classify", MODEL, "{rec}", "--stream"],
    "live": ["live", MODEL, "--udp", "127.0.0.1:{port}", "--idle-timeout", "2"],
    "live --view-save": [
        "live",
        MODEL,
        "--udp",
        "127.0.0.1:{port}",
        "--idle-timeout",
        "2",
        "--view-save",
        "{out}/live.rrd",
    ],
}


@dataclass
class Run:
    """One command's run: exit status, peak RSS (MiB), wall time (s), stdout and stderr."""

    status: int
    rss_mib: float
    wall_s: float
    stdout: str
    stderr: str


def paused(sample: str, folder: Path, pause_us: int = PAUSE_US) -> Path:
    """Write `sample` with every event after its middle moved `pause_us` later; return it."""
    ev = dmt22.io.read(EDAT24 / f"{sample}_example_events.npy")
    t = ev.t.copy()
    mid = (int(t[0]) + int(t[-1])) // 2
    t[t > mid] += pause_us
    out = folder / f"{sample}_pause{pause_us // 1_000_000}s.npz"
    dmt22.io.write(out, dmt22.Events(ev.x, ev.y, t, ev.p, ev.width, ev.height))
    return out


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_AS, LIMIT_AS))


def _env() -> dict[str, str]:
    # few malloc arenas and threads, so the limit and the RSS measure the data, not them
    return {**os.environ, "MALLOC_ARENA_MAX": "2", "RAYON_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}


def run(name: str, rec: Path, out: Path, timeout: float = 600) -> Run:
    """Run command `name` of :data:`COMMANDS` on `rec`, writing into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    argv = [
        a.replace("{rec}", str(rec)).replace("{out}", str(out)).replace("{port}", str(port))
        for a in COMMANDS[name]
    ]
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "dmt22.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_limit,
        env=_env(),
    )
    if name.startswith("live"):
        deadline = time.monotonic() + 60
        while not udp_bound(port) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        replay = ["replay", str(rec), "--udp", f"127.0.0.1:{port}", "--speed", "0"]
        # a few hundred events a datagram and the receive buffer keep up when unpaced
        replay += ["--events-per-datagram", "500"]
        subprocess.run(
            [sys.executable, "-m", "dmt22.cli", *replay],
            check=True,
            capture_output=True,
            env=_env(),
        )
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
        return Run(-9, float("nan"), time.perf_counter() - start, stdout, "hung\n" + stderr)
    wall = time.perf_counter() - start
    # communicate() reaped it; its rusage is this process's children's, one child at a time
    return Run(proc.returncode, _last_child_rss_mib(), wall, stdout, stderr)


def _last_child_rss_mib() -> float:
    """Peak RSS of the child just reaped: RUSAGE_CHILDREN is the largest child so far, so each
    command is measured in a process of its own (see :func:`measure`)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def measure(name: str, rec: Path, out: Path) -> Run:
    """:func:`run` in a fresh process, so RUSAGE_CHILDREN's maximum is this command's alone."""
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); import pause_rss as m; from pathlib "
        "import Path; r = m.run(sys.argv[2], Path(sys.argv[3]), Path(sys.argv[4]));"
        "print(json.dumps(r.__dict__))"
    )
    here = str(Path(__file__).parent)
    proc = subprocess.run(
        [sys.executable, "-c", code, here, name, str(rec), str(out)],
        capture_output=True,
        text=True,
        check=True,
        env=_env(),
    )
    import json

    return Run(**json.loads(proc.stdout.strip().splitlines()[-1]))


def main() -> None:
    import tempfile

    sample = sys.argv[1] if len(sys.argv) > 1 else "pick"
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        plain = EDAT24 / f"{sample}_example_events.npy"
        pause = paused(sample, folder)
        print(f"{sample}: {len(dmt22.io.read(plain)):,} events; pause of {PAUSE_US / 1e6:g} s")
        print("| command | no pause: exit, peak RSS | 10-minute pause: exit, peak RSS |")
        print("|---|---|---|")
        for name in sys.argv[2:] or COMMANDS:
            a = measure(name, plain, folder / "a" / name.replace(" ", "_"))
            b = measure(name, pause, folder / "b" / name.replace(" ", "_"))
            last = b.stderr.strip().splitlines()[-1:] if b.status else []
            print(
                f"| `dmt22 {name}` | {a.status}, {a.rss_mib:.0f} MiB ({a.wall_s:.1f} s) | "
                f"{b.status}, {b.rss_mib:.0f} MiB ({b.wall_s:.1f} s) {' '.join(last)[:160]} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
