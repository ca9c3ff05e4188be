"""The paper's experiment grid on Ray: features first, then one task per cell.

Design notes: docs/design.md, Beyond one machine.

A grid is every (method, protocol, filters, seed) run and each run's folds. It runs in two
stages, both as Ray tasks:

1. **features**: one task per (recording, pipeline) fills the feature cache
   (:class:`dmt22.learn.corpus.FeatureStore`), so no cell makes features and a cluster makes each
   recording's features once (``cache`` on storage every node sees);
2. **cells**: one task per (method, protocol, filters, seed, fold) trains that fold of the run
   ``OUT/<method>-<protocol>-<filters|no-filters>-seed<k>/`` with
   :class:`dmt22.learn.train.Trainer`, so each run folder is exactly what
   ``dmt22 train --seed k`` writes and ``dmt22 evaluate`` reads it unchanged. A cell equals
   the sequential run's fold: the folds, the sampling and the initial state derive from the
   seed alone (tested: identical predictions).

Faults: a cell whose worker dies is retried by Ray (``max_retries``) and resumes from its fold's
last checkpoint; a grid that is stopped and started again skips finished cells and resumes the
others from their checkpoints; a run or fold folder of OUT that is a symlink or not a folder
is refused before anything is trained (:func:`dmt22._paths.real_folder`), so no cell writes
through a planted link. A Ray of the grid's own starts on this machine's cores (even where
another runs here) unless ``address`` or ``RAY_ADDRESS`` names a cluster (``auto`` or
``HOST:PORT``). Needs dmt22[train,cluster] (torch, ray).
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from dmt22._paths import inside_names, is_regular, real_folder
from dmt22._progress import Progress
from dmt22.errors import Dmt22Error
from dmt22.features.pipeline import Pipeline
from dmt22.learn.config import METHODS
from dmt22.learn.corpus import PROTOCOLS, FeatureStore, Recording


def run_name(method: str, protocol: str, filters: bool, seed: int) -> str:
    """``<method>-<protocol>-<filters|no-filters>-seed<k>``: a run's folder in the grid."""
    return f"{method}-{protocol}-{'filters' if filters else 'no-filters'}-seed{seed}"


class Cell(NamedTuple):
    """One Ray task of the grid: one fold of one run."""

    run: str
    fold: str
    config: dict[str, Any]

    @property
    def name(self) -> str:
        """``<run>/<fold>``."""
        return f"{self.run}/{self.fold}"


@dataclass
class GridResult:
    """What a grid did: cells trained, skipped (already finished) and failed, and wall times."""

    out: Path
    runs: list[str]
    trained: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    features: int = 0
    features_s: float = 0.0
    cells_s: float = 0.0

    @property
    def cells(self) -> int:
        """All cells of the grid."""
        return len(self.trained) + len(self.skipped) + len(self.failed)


def _fold_done(root: Path, cell: Cell, epochs: int, patience: int) -> bool:
    """Tell whether a cell's fold is trained out and predicted (:meth:`Trainer.train_fold`'s rule).

    Its ``last.pt`` is read only inside the grid's folder `root` (:func:`inside_names`).
    """
    folder = real_folder(root, cell.run, cell.fold)
    if not is_regular(folder / "predictions.npz") or not is_regular(folder / "last.pt"):
        return False
    from dmt22.learn.train import load_checkpoint

    ck = load_checkpoint(inside_names(root, cell.run, cell.fold, "last.pt"))
    return bool(ck["epoch"] >= epochs or ck["bad"] >= patience)


def _features_task(pipeline: dict[str, Any], rec: Recording, cache: str) -> tuple[str, int]:
    """Fill the cache with one recording's features under one pipeline; (id, steps)."""
    steps = FeatureStore(Pipeline.from_dict(pipeline), cache).load(rec)
    return rec.id, len(steps.times)


def _crash_after_first_checkpoint(folder: Path, marker: Path) -> None:
    """Test hook: kill this worker once, as soon as the fold's first checkpoint exists."""
    if marker.exists():
        return
    marker.parent.mkdir(parents=True, exist_ok=True)

    def watch() -> None:
        while not (folder / "last.pt").is_file():
            time.sleep(0.005)
        marker.write_text(str(os.getpid()))
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _cell_task(
    corpus: str,
    run_dir: str,
    config: dict[str, Any],
    fold_name: str,
    cache: str,
    threads: int,
    crash_dir: str | None = None,
) -> dict[str, Any]:
    """Train one fold of a run (resuming from its checkpoint) and predict its test set."""
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.train import Trainer

    start = time.perf_counter()
    trainer = Trainer(
        corpus,
        run_dir,
        TrainConfig(**config),
        resume=True,
        cache=cache,
        threads=threads,
        progress=False,
    )
    fold = next((f for f in trainer.folds if f.name == fold_name), None)
    if fold is None:
        raise Dmt22Error(f"{run_dir}: no fold {fold_name!r} (the corpus changed?)")
    if crash_dir is not None:
        marker = Path(crash_dir) / f"{Path(run_dir).name}-{fold_name}.crashed"
        _crash_after_first_checkpoint(Path(run_dir) / fold_name, marker)
    needed = sorted({*fold.train, *fold.val, *fold.test})
    # cache entries, read by memory map: a cell's memory does not grow with the corpus
    seqs = trainer.store.entries([trainer.recordings[i] for i in needed])
    summary = trainer.train_fold(fold, seqs)
    return {**summary, "run": Path(run_dir).name, "seconds": time.perf_counter() - start}


def _cluster_address(address: str | None) -> str | None:
    """Return the cluster a grid joins: `address`, else ``RAY_ADDRESS``'s, else None.

    ``RAY_ADDRESS`` is Ray's own way to name a cluster; None means a Ray of the grid's own on
    this machine, never one found by itself: Ray's default (``ray.init()``) joins the last
    cluster ``ray start`` started on this machine (another user's, perhaps paused or busy).
    """
    if address is None:
        address = os.environ.get("RAY_ADDRESS") or None
    return address


def _init_ray(address: str | None, num_cpus: int | None) -> bool:
    """Start a Ray of our own here, or join `address`; True if we started it.

    Ours runs on loopback only, without a dashboard, even where a cluster runs here already
    (``address="local"``). An already initialised Ray (a test's, a notebook's) is used as it is.
    """
    import logging

    import ray

    if ray.is_initialized():
        return False
    if address is None:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(
            address="local",  # ray.init() alone would join a cluster running here
            num_cpus=num_cpus,
            include_dashboard=False,
            _node_ip_address="127.0.0.1",
            logging_level=logging.WARNING,
            log_to_driver=False,
        )
    else:
        ray.init(address=address, logging_level=logging.WARNING)
    return True


def plan(
    corpus: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    methods: Sequence[str],
    protocols: Sequence[str],
    filters: Sequence[bool],
    seeds: int | Mapping[str, int],
    options: dict[str, Any] | None = None,
    cache: str | os.PathLike[str],
) -> tuple[list[Any], list[Cell]]:
    """Make (or check) every run folder of the grid; return the trainers and all cells.

    `seeds`: seeds 0 to N-1 of every method, or N per method (``{"rn-roi": 3, "lrcn-tbr": 2}``).
    `options` are :class:`dmt22.learn.train.TrainConfig` fields other than method, protocol, filters
    and seed. A run folder that exists must hold the same run (only epochs and patience may
    differ), as for ``dmt22 train --resume``.
    """
    from dmt22.learn.config import TrainConfig
    from dmt22.learn.train import Trainer

    for name, values, allowed in (
        ("method", methods, tuple(METHODS)),
        ("protocol", protocols, PROTOCOLS),
    ):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise Dmt22Error(
                f"--{name}s must be a comma-separated list of {', '.join(allowed)}, "
                f"got {', '.join(values) or 'nothing'}"
            )
    if not filters:
        raise Dmt22Error("--filters must name on, off or on,off")
    per_method = (
        dict.fromkeys(methods, seeds)
        if isinstance(seeds, int)
        else {**dict.fromkeys(methods, 0), **seeds}
    )
    bad_seeds = {m: n for m, n in per_method.items() if m in methods and n < 1}
    if bad_seeds or set(per_method) - set(methods):
        raise Dmt22Error(
            "--seeds must be >= 1 for every method of --methods (N or METHOD=N,...), got "
            + ", ".join(f"{m}={n}" for m, n in per_method.items())
        )
    opts = dict(options or {})
    clash = {"method", "protocol", "filters", "seed"} & opts.keys()
    if clash:
        raise Dmt22Error(f"options may not set {', '.join(sorted(clash))}: they are grid axes")
    root = Path(out)
    trainers, cells = [], []
    for method in dict.fromkeys(methods):
        for protocol in dict.fromkeys(protocols):
            for filt in dict.fromkeys(filters):
                for seed in range(per_method[method]):
                    cfg = TrainConfig(
                        method=method, protocol=protocol, filters=filt, seed=seed, **opts
                    )
                    name = run_name(method, protocol, filt, seed)
                    run = real_folder(root, name)  # a run folder that is a symlink: refused
                    t = Trainer(corpus, run, cfg, resume=True, cache=cache, progress=False)
                    trainers.append(t)
                    cfg_dict = dataclasses.asdict(cfg)
                    cells += [Cell(name, f.name, cfg_dict) for f in t.folds]
    return trainers, cells


def run_grid(
    corpus: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    methods: Sequence[str] = tuple(METHODS),
    protocols: Sequence[str] = PROTOCOLS,
    filters: Sequence[bool] = (True, False),
    seeds: int | Mapping[str, int] = 1,
    options: dict[str, Any] | None = None,
    cache: str | os.PathLike[str] | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_cell: int = 1,
    max_retries: int = 3,
    progress: bool = True,
    _crash_dir: str | os.PathLike[str] | None = None,
) -> GridResult:
    """Run the grid (see the module docs); returns what was trained, skipped and failed.

    `cache` defaults to :func:`dmt22.learn.corpus.default_cache` (on a cluster, pass a folder every
    node sees). `address`: ``auto`` or ``HOST:PORT`` joins a running cluster; None joins the
    one ``RAY_ADDRESS`` names, if set, else starts a Ray of its own on this machine (`num_cpus`
    cores, default all), never joining one that runs here already. Each cell uses
    `cpus_per_cell` cores and as many torch threads. A cell that raises is not retried (its
    error is in ``failed``); one whose worker dies is retried up to `max_retries` times.
    `_crash_dir` is a test hook: every cell's worker is killed once, right after its first
    checkpoint.
    """
    if cpus_per_cell < 1 or max_retries < 0:
        raise Dmt22Error(f"cpus_per_cell must be >= 1 and max_retries >= 0, got {cpus_per_cell}")
    if num_cpus is not None and num_cpus < 1:
        raise Dmt22Error(f"num_cpus must be >= 1, got {num_cpus}")
    address = _cluster_address(address)
    if num_cpus is not None and address is not None:
        raise Dmt22Error(
            f"--num-cpus is for a local Ray, not the cluster {address} (--ray-address or "
            "RAY_ADDRESS): a cluster's nodes set theirs at ray start"
        )
    from dmt22.learn.corpus import default_cache

    cache_dir = str(Path(cache if cache is not None else default_cache()).resolve())
    root = Path(out)
    trainers, cells = plan(
        corpus,
        root,
        methods=methods,
        protocols=protocols,
        filters=filters,
        seeds=seeds,
        options=options,
        cache=cache_dir,
    )
    result = GridResult(root, [t.out.name for t in trainers])
    started = _init_ray(address, num_cpus)
    try:
        _features_stage(trainers, cache_dir, max_retries, result, progress)
        _cells_stage(
            corpus, root, cells, cache_dir, cpus_per_cell, max_retries, result, progress, _crash_dir
        )
    finally:
        if started:
            import ray

            ray.shutdown()
    return result


def _features_stage(
    trainers: list[Any], cache: str, max_retries: int, result: GridResult, progress: bool
) -> None:
    """One task per (recording, pipeline) that some fold of the grid needs."""
    import ray

    jobs: dict[tuple[str, str], tuple[dict[str, Any], Recording]] = {}
    for t in trainers:
        pipe = t.pipeline.to_dict()
        key = repr(t.pipeline.cache_key())
        for f in t.folds:
            for rid in (*f.train, *f.val, *f.test):
                jobs.setdefault((key, rid), (pipe, t.recordings[rid]))
    start = time.perf_counter()
    task = ray.remote(num_cpus=1, max_retries=max_retries)(_features_task)
    pending = [task.remote(p, r, cache) for p, r in jobs.values()]
    with Progress(len(pending), "features", enabled=progress) as bar:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            rid, _ = ray.get(ready[0])
            bar.update(1, f"features {rid}")
    result.features = len(jobs)
    result.features_s = time.perf_counter() - start


def _cells_stage(
    corpus: str | os.PathLike[str],
    root: Path,
    cells: list[Cell],
    cache: str,
    cpus: int,
    max_retries: int,
    result: GridResult,
    progress: bool,
    crash_dir: str | os.PathLike[str] | None,
) -> None:
    """Submit every unfinished cell; count them as they finish."""
    import ray

    start = time.perf_counter()
    task = ray.remote(num_cpus=cpus, max_retries=max_retries, retry_exceptions=False)(_cell_task)
    todo = []
    for c in cells:
        cfg = c.config
        if _fold_done(root, c, cfg["epochs"], cfg["patience"]):
            result.skipped.append(c.name)
        else:
            todo.append(c)
    corpus_s = str(Path(corpus).resolve())
    crash = None if crash_dir is None else str(Path(crash_dir).resolve())
    refs = {
        task.remote(
            corpus_s, str((root / c.run).resolve()), c.config, c.fold, cache, cpus, crash
        ): c
        for c in todo
    }
    with Progress(len(cells), "cells", enabled=progress) as bar:
        bar.skip(len(result.skipped), f"cells ({len(result.skipped)} already done)")
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            cell = refs[ready[0]]
            try:
                result.trained.append(ray.get(ready[0]))
            except Exception as e:  # a cell's error (after Ray's retries) fails that cell only
                cause = getattr(e, "cause", None) or e
                result.failed[cell.name] = f"{type(cause).__name__}: {cause}"
            bar.update(1, f"cells {cell.name}", failed=len(result.failed))
    result.cells_s = time.perf_counter() - start
