"""The child process of tests/test_fuzz_hostile.py: runs one hostile probe per line of stdin.

Each stdin line is a JSON job ``{"target": NAME, "path": P, "out": DIR}``; the worker runs the
target (a reader, a streaming object fed what a reader gave, or a CLI command in-process) and
prints one JSON line: ``{"ok": ...}``, ``{"raised": class, "module": ...}``, or for a CLI
``{"status": N, "stderr": ...}``. It runs under the address-space limit the parent sets, so an
allocation sized by the input fails here; a signal, a hang or a panic shows in the parent as a
dead or silent worker, blamed on the job it was running.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import dmt22
import numpy as np

#: Chunks taken from a streaming reader before a probe stops (a long span gives many).
MAX_CHUNKS = 2_000


def _read(p: Path, out: Path) -> Any:
    return len(dmt22.io.read(p))


def _info(p: Path, out: Path) -> Any:
    return sorted(dmt22.io.info(p))


def _chunks(p: Path, out: Path) -> Any:
    n = 0
    with dmt22.io.open(p) as reader:
        for i, chunk in enumerate(reader.chunks(chunk_events=4096)):
            n += len(chunk)
            if i >= MAX_CHUNKS:
                break
    return n


def _time_chunks(p: Path, out: Path) -> Any:
    n = 0
    with dmt22.io.open(p) as reader:
        for i, chunk in enumerate(reader.chunks(step_us=50_000, chunk_events=4096)):
            n += len(chunk)
            if i >= MAX_CHUNKS:
                break
    return n


def _streaming(p: Path, out: Path) -> Any:
    """What a reader gave, fed to every streaming object chunk by chunk (times as they come)."""
    from dmt22.features.accumulators import RoiAccumulator, TbrAccumulator
    from dmt22.features.pipeline import Pipeline, PipelineStream
    from dmt22.filters.chain import FilterChain

    with dmt22.io.open(p) as reader:
        w, h = reader.sensor[:2]
        chain = FilterChain(w, h)
        tbr = TbrAccumulator(w, h, max_bytes=64 << 20)
        roi = RoiAccumulator(w, h, max_bytes=64 << 20)
        pipe = PipelineStream(Pipeline("tbr", width=w, height=h))
        for i, chunk in enumerate(reader.chunks(chunk_events=4096)):
            kept = chain.push(chunk)
            tbr.push(kept)
            roi.push(kept)
            pipe.push(chunk)
            if i >= MAX_CHUNKS:
                break
    return "fed"


def _labels(p: Path, out: Path) -> Any:
    return len(dmt22.labels.read_labels(p))


def _corpus(p: Path, out: Path) -> Any:
    from dmt22.learn.corpus import discover

    return len(discover(p))


def _run_folder(p: Path, out: Path) -> Any:
    from dmt22.learn.evaluate import load_run

    return load_run(p).summary()["run"]


def _model(p: Path, out: Path) -> Any:
    from dmt22.run.infer import Classifier

    clf = Classifier(p)
    ev = dmt22.Events(
        np.arange(200, dtype=np.uint16) % clf.pipeline.width,
        np.arange(200, dtype=np.uint16) % clf.pipeline.height,
        np.arange(200, dtype=np.int64) * 1000,
        np.ones(200, bool),
        clf.pipeline.width,
        clf.pipeline.height,
    )
    return len(clf.predict(ev).times)


def _publish(p: Path, out: Path) -> Any:
    """A ``--publish`` spec (the file's text) made into a sink, started and closed."""
    from dmt22.run.publish import open_sink

    sink = open_sink(_spec(p)).start()
    sink.close(0.5)
    return sink.name


def _spec(p: Path) -> str:
    return p.read_text("utf-8", "surrogateescape").replace("{out}", str(p.parent))


#: A short real recording for the commands that publish (classify, 1.4 s of EDAT24).
SAMPLE = Path(__file__).resolve().parents[1] / "data" / "edat24" / "pick_example_events.npy"


def _cli(*argv: str) -> Callable[[Path, Path], Any]:
    def run(p: Path, out: Path) -> Any:
        from dmt22.cli import main

        spec = _spec(p) if "{spec}" in argv else ""
        args = [
            a.replace("{in}", str(p)).replace("{out}", str(out)).replace("{spec}", spec)
            for a in argv
        ]
        err = io.StringIO()
        # stdout with a byte buffer under it, as a real one (jsonl:- writes bytes there)
        stdout = io.TextIOWrapper(io.BytesIO())
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(stdout):
            status = main(args)
        return {"status": status, "stderr": err.getvalue()}

    return run


TARGETS: dict[str, Callable[[Path, Path], Any]] = {
    "read": _read,
    "info": _info,
    "chunks": _chunks,
    "time_chunks": _time_chunks,
    "streaming": _streaming,
    "labels": _labels,
    "corpus": _corpus,
    "run_folder": _run_folder,
    "model": _model,
    "publish": _publish,
    "cli_info": _cli("info", "{in}"),
    "cli_filter": _cli("filter", "{in}", "-o", "{out}/f.npz"),
    "cli_features_tbr": _cli("features", "{in}", "--kind", "tbr", "-o", "{out}/t.npz"),
    "cli_features_roi": _cli("features", "{in}", "--kind", "roi", "-o", "{out}/r.npz"),
    "cli_view_save": _cli("view", "{in}", "--save", "{out}/v.rrd"),
    "cli_render": _cli("render", "{in}", "-o", "{out}/v.gif", "--fps", "5"),
    "cli_denoise_bench": _cli(
        "denoise-bench", "{in}", "--out", "{out}/bench", "--methods", "chain", "--no-figures"
    ),
    "cli_evaluate": _cli("evaluate", "{in}", "--out", "{out}/ev", "--no-plots"),
    # {in}: a file holding the --publish spec
    "cli_classify_publish": _cli("classify", "builtin:rn-roi", str(SAMPLE), "--publish", "{spec}"),
    "cli_live_publish": _cli(
        "live", "builtin:rn-roi", "--udp", "127.0.0.1:0", "--duration", "0.2", "--publish", "{spec}"
    ),
}


def run(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job; return what happened (never raises for what the target raises)."""
    try:
        # in the probe's out folder: what a relative path (a --publish jsonl:NAME) writes lands
        # there, not in the repository
        with warnings.catch_warnings(), contextlib.chdir(job["out"]):
            warnings.simplefilter("ignore")
            result = TARGETS[job["target"]](Path(job["path"]), Path(job["out"]))
    except BaseException as e:  # the point: report whatever comes out, a panic included
        if isinstance(e, KeyboardInterrupt | SystemExit) and not isinstance(e, SystemExit):
            raise
        return {
            "raised": type(e).__name__,
            "module": type(e).__module__,
            "message": str(e)[:500],
            "mro": [c.__name__ for c in type(e).__mro__],
        }
    if isinstance(result, dict) and "status" in result:
        return result
    return {"ok": repr(result)[:200]}


def main() -> None:
    for line in sys.stdin:
        if line.strip():
            print(json.dumps(run(json.loads(line))), flush=True)


if __name__ == "__main__":
    main()
