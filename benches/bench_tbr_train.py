"""Windows per second of LRCN-TBR training epochs and the run's peak memory.

Trains one fold with :class:`dmt22.learn.train.Trainer` (features from `--cache`, made first
when missing and not timed) and times every epoch; prints JSON: the seconds of each epoch, the
median windows/s and the process's peak resident set (``ru_maxrss``; run it under
``/usr/bin/time -v`` for the same figure from outside). Any dmt22 on ``PYTHONPATH`` runs it, so
the same command measures an older tree beside this one::

    /usr/bin/time -v python benches/bench_tbr_train.py /tmp/corpus --cache /tmp/cache \\
        --out /tmp/bench-tbr --epochs 2 --windows-per-recording 2 --threads 1
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import statistics
import time
from pathlib import Path
from typing import Any

from dmt22.learn.config import TrainConfig
from dmt22.learn.train import Trainer


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("corpus")
    p.add_argument("--cache", required=True, help="feature cache folder")
    p.add_argument("--out", required=True, help="scratch run folder (emptied first)")
    p.add_argument("--protocol", default="s5-right")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--windows-per-recording", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--window-steps", type=int, default=128)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    args = p.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    cfg = TrainConfig(
        method="lrcn-tbr",
        protocol=args.protocol,
        repeats=1,
        epochs=args.epochs,
        patience=args.epochs,
        windows_per_recording=args.windows_per_recording,
        batch_size=args.batch_size,
        window_steps=args.window_steps,
    )
    trainer = Trainer(
        args.corpus, args.out, cfg, cache=args.cache, threads=args.threads, progress=False
    )
    seconds: list[float] = []
    windows: list[int] = []
    epoch = Trainer._epoch

    def timed(self: Trainer, *a: Any, **k: Any) -> tuple[float, float]:
        windows.append(len(a[3]) * cfg.windows_per_recording)  # a[3]: the epoch's sources
        start = time.perf_counter()
        out = epoch(self, *a, **k)
        seconds.append(time.perf_counter() - start)
        return out

    Trainer._epoch = timed  # type: ignore[method-assign]
    start = time.perf_counter()
    trainer.run()
    wall = time.perf_counter() - start
    rates = [w / s for w, s in zip(windows, seconds, strict=True)]
    print(
        json.dumps(
            {
                "recordings": len(trainer.recordings),
                "epoch_s": [round(s, 2) for s in seconds],
                "windows_per_epoch": windows[0] if windows else 0,
                "windows_per_s": round(statistics.median(rates), 3) if rates else None,
                "run_s": round(wall, 1),
                "peak_rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                "cache_bytes": sum(f.stat().st_size for f in Path(args.cache).rglob("*.npy")),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
