"""``dmt22 demo``: the whole system end to end on the built-in synthetic corpus.

Design notes: docs/design.md, Command line.

Generate a corpus, filter it (scored against the ground-truth origins), train RN-ROI
leave-one-subject-out with and without the filters (and a short LRCN-TBR run), evaluate,
export ONNX, classify a held-out recording through the live (streaming) path with onnxruntime,
and write ``DIR/report.md`` with figures. Needs ``dmt22[train,onnx,plot]``.
"""

from __future__ import annotations

import itertools
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from dmt22 import io, synth
from dmt22._atomic import atomic_text
from dmt22._paths import inside, open_input, read_input, real_folder
from dmt22._progress import Progress
from dmt22._schema import check_corpus_manifest, read_json
from dmt22.errors import BadFileError
from dmt22.events import Events
from dmt22.filters.chain import FilterChain
from dmt22.io.npz import read_npz
from dmt22.learn.config import TrainConfig
from dmt22.learn.report import figure_text, md_code, md_text
from dmt22.view import plots

_MARKER = ".dmt22-demo"


@dataclass(frozen=True)
class Plan:
    """How big the demo is."""

    subjects: int
    takes: int
    duration_s: float
    epochs: int
    patience: int
    lrcn: bool


FULL = Plan(subjects=5, takes=4, duration_s=25.0, epochs=30, patience=6, lrcn=True)
QUICK = Plan(subjects=5, takes=2, duration_s=15.0, epochs=20, patience=5, lrcn=False)


#: The folders the demo writes in its output folder (each a real folder, never a symlink).
_FOLDERS = ("corpus", "cache", "runs", "figures")


def _prepare(out: Path) -> None:
    """Make `out` a demo folder: new, empty or one the demo wrote; clear its last report.

    Refused before anything is removed or written: an `out` that is not a folder
    (BadFileError), a folder that holds files the demo did not write (FileExistsError), and
    a demo folder whose ``corpus``, ``cache``, ``runs`` or ``figures`` is a symlink or a file
    (BadFileError from :func:`dmt22._paths.real_folder`: it would be written through).
    """
    if out.exists() and not out.is_dir():
        raise BadFileError(f"{out}: not a folder; choose another --out", path=str(out))
    if out.exists() and any(out.iterdir()) and not (out / _MARKER).exists():
        raise FileExistsError(
            f"{out} exists and is not a dmt22 demo folder; choose another --out (it is never "
            "overwritten)"
        )
    for name in _FOLDERS:
        real_folder(out, name)
    out.mkdir(parents=True, exist_ok=True)
    atomic_text(out / _MARKER, "written by dmt22 demo\n")
    for old in ("runs", "report.md", "figures"):
        path = out / old
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    (out / "figures").mkdir()


def _corpus(out: Path, plan: Plan, seed: int, log: TextIO) -> Path:
    root = out / "corpus"
    manifest = root / "corpus.json"
    want = {"subjects": plan.subjects, "takes": plan.takes, "duration_s": plan.duration_s}
    if manifest.is_file():
        info = read_json(manifest.name, root=root)
        if isinstance(info, dict) and info.get("demo") == want and info.get("seed") == seed:
            log.write(f"corpus: reusing {root}\n")
            return root
        shutil.rmtree(root)
    n = sum(1 for _ in synth.corpus_plan(plan.subjects, plan.takes))
    with Progress(n, "synthesising recordings") as bar:
        synth.write_corpus(
            root,
            subjects=plan.subjects,
            takes=plan.takes,
            duration_s=plan.duration_s,
            seed=seed,
            progress=lambda done, total, path: bar.update(1, f"synth {path}"),
        )
    info = read_json(manifest)
    info["demo"] = want
    atomic_text(manifest, json.dumps(info, indent=1))
    return root


def _filter_section(root: Path, figures: Path) -> list[str]:
    """Filter every recording, score it against the origins, draw one recording's curves."""
    from dmt22.denoise.scoring import score_mask

    recs = check_corpus_manifest(root)
    masks, origins, removed = [], [], []
    first_stats = None
    with Progress(len(recs), "filtering") as bar:
        for r in recs:
            # one read: the npz holds the events and their origins
            name = str(r["path"].relative_to(root))
            with open_input(r["path"]) as f:
                columns = read_npz(r["path"], file=f)
            origin = columns["origin"]
            ev = Events.from_mapping(columns)
            chain = FilterChain(ev.width, ev.height)
            mask = chain.push_mask(ev)
            if first_stats is None:
                first_stats = (name, chain.stats)
            masks.append(mask)
            origins.append(origin)
            removed.append(100 * (1 - mask.mean()))
            bar.update(1, f"filtering {name}")
    s = score_mask(np.concatenate(masks), np.concatenate(origins), None)
    assert first_stats is not None
    plots.filter_curves(
        first_stats[1], figures / "filter_curves.png", title=figure_text(first_stats[0])
    )
    n = sum(len(m) for m in masks)
    per = ", ".join(
        f"{k} {100 * v:.1f} %" for k, v in s.per_origin.items() if k != "signal" and v == v
    )
    return [
        "## Filters",
        "",
        f"The paper's chain (s = 4, same-pixel hot-pixel rule) on all {len(recs)} recordings "
        f"({n:,} events): {np.mean(removed):.1f} % removed on average "
        f"(min {np.min(removed):.1f}, max {np.max(removed):.1f} %). Against the ground truth: "
        f"signal kept (TPR) {100 * s.tpr:.1f} %, noise removed (TNR) {100 * s.tnr:.1f} % "
        f"(per kind removed: {per}).",
        "",
        "![filter curves](figures/filter_curves.png)  ",
        f"*% filtered over {md_code(first_stats[0])} (the paper's Figs. 12-13): cumulative "
        "(top) and per 30 ms packet (bottom).*",
        "",
    ]


def _lrcn_config(plan: Plan, seed: int) -> TrainConfig:
    """Return the demo's short LRCN-TBR run: one fold of the last subject, right-sided."""
    return TrainConfig(
        method="lrcn-tbr",
        protocol="s5-right",
        repeats=1,
        epochs=min(4, plan.epochs),
        patience=4,
        windows_per_recording=1,
        seed=seed,
    )


def _train(root: Path, out: Path, plan: Plan, seed: int, log: TextIO) -> dict[str, Path]:
    from dmt22.learn.train import Trainer

    runs: dict[str, Path] = {}
    cache = out / "cache"
    jobs = [
        ("rn-roi-filtered", TrainConfig(epochs=plan.epochs, patience=plan.patience, seed=seed)),
        (
            "rn-roi-unfiltered",
            TrainConfig(epochs=plan.epochs, patience=plan.patience, seed=seed, filters=False),
        ),
    ]
    if plan.lrcn:
        jobs.append(("lrcn-tbr-filtered", _lrcn_config(plan, seed)))
    for name, cfg in jobs:
        log.write(f"training {name} ({cfg.method}, {cfg.protocol}, up to {cfg.epochs} epochs)\n")
        log.flush()
        Trainer(root, out / "runs" / name, cfg, cache=cache).run()
        runs[name] = out / "runs" / name
    return runs


def _stream_section(model: Path, root: Path, recording: str, figures: Path) -> list[str]:
    from dmt22.labels import read_labels, step_labels
    from dmt22.learn.evaluate import metrics
    from dmt22.run.infer import Classifier, Prediction

    path = inside(root, f"{recording}.npz")  # the id is corpus.json's: read inside the corpus
    truth_segments = read_labels(inside(root, f"{recording}_labels.csv"))
    clf = Classifier(model)
    start = time.perf_counter()
    offline = clf.predict(io.read(path))
    offline_s = time.perf_counter() - start
    stream = clf.stream(context_steps=100, lookahead_steps=5)
    parts = [stream.push(chunk) for chunk in io.iter_chunks(path, step_us=30_000)]
    pred = Prediction.join([*parts, stream.finish()])
    truth = step_labels(pred.times, pred.step_us, truth_segments)
    m = metrics(truth, pred.labels)
    m_off = metrics(truth, offline.labels)
    plots.timeline(
        pred.times,
        truth,
        pred.labels,
        figures / "timeline_stream.png",
        title=figure_text(
            f"{recording}, streamed in 30 ms packets (context 100, look-ahead 5 steps)"
        ),
    )
    lat = stream.latencies
    agree = float((pred.labels == offline.labels).mean())
    return [
        "## Classifying a held-out recording live",
        "",
        f"{md_code(recording)} (its subject was the test subject of the exported fold) through "
        f"`dmt22.run.infer.Classifier({model.name}).stream(context_steps=100, lookahead_steps=5)`, "
        f"pushed in 30 ms packets as a camera would deliver them: accuracy "
        f"{100 * m.accuracy:.1f} % ({100 * m_off.accuracy:.1f} % offline over the whole "
        f"recording at once, {100 * agree:.1f} % of steps labelled the same); per packet that "
        f"decided steps {lat.percentile(50) * 1e3:.2f} ms median, "
        f"{lat.percentile(99) * 1e3:.2f} ms p99; "
        f"offline, the whole {len(offline)}-step recording took {1e3 * offline_s:.1f} ms.",
        "",
        "![streamed timeline](figures/timeline_stream.png)",
        "",
    ]


def run(
    out: str | Path = "dmt22-demo",
    *,
    quick: bool = False,
    seed: int = 0,
    log: TextIO,
    plan: Plan | None = None,
) -> Path:
    """Run the demo into folder `out`; return the report's path.

    `plan` overrides the size (the tests run a tiny one); by default `QUICK` or `FULL`.
    """
    from dmt22.learn.evaluate import load_run
    from dmt22.learn.export import export, fold_checkpoint
    from dmt22.learn.report import write_report

    plan = plan or (QUICK if quick else FULL)
    folder = Path(out)
    started = time.perf_counter()
    _prepare(folder)
    figures = folder / "figures"
    root = _corpus(folder, plan, seed, log)
    lines = [
        "# dmt22 demo report",
        "",
        f"Made by `dmt22 demo{' --quick' if quick else ''}`: a synthetic DMT22-like corpus of "
        f"{plan.subjects} subjects (the last also with the mirrored left-sided setup), 3 objects, "
        f"{plan.takes} takes, {plan.duration_s:g} s each, seed {seed}.",
        "",
    ]
    lines += _filter_section(root, figures)
    runs = _train(root, folder, plan, seed, log)
    results = [load_run(p) for p in runs.values()]
    write_report(results, folder / "runs" / "report")
    for fig in ("comparison", "class_f1", "confusion", "timeline"):
        shutil.copy(folder / "runs" / "report" / f"{fig}.png", figures / f"{fig}.png")
    lines += ["## Classification", ""]
    evaluated = read_input(folder / "runs" / "report" / "report.md", 1 << 24).decode().split("\n")
    first = next(i for i, line in enumerate(evaluated) if line.startswith("|"))
    runs_table = itertools.takewhile(lambda line: line.startswith("|"), evaluated[first:])
    lines += [evaluated[2], "", *runs_table]  # the per-run table, not the paper's layout too
    lines += [
        "",
        "![comparison](figures/comparison.png)",
        "",
        "![per-class F1](figures/class_f1.png)",
        "",
        "![confusion](figures/confusion.png)",
        "",
        "![timeline](figures/timeline.png)",
        "",
    ]
    if plan.lrcn:
        lrcn = _lrcn_config(plan, seed)
        last = plan.subjects
        lines += [
            f"LRCN-TBR here is a short run (at most {lrcn.epochs} epochs, one fold: trained on "
            f"subjects 1-{last - 1}, tested on subject {last} right-sided) to show the path; "
            "`benches/train_all.sh` trains it properly.",
            "",
        ]
    model = folder / "rn_roi.onnx"
    ck = fold_checkpoint(runs["rn-roi-filtered"], "subject1")
    summary = export(ck, model)
    lines += [
        "## Export",
        "",
        f"`{model.name}`: fold subject1 of the filtered RN-ROI run, {summary['bytes']:,} bytes, "
        f"onnxruntime vs torch max |logit difference| {summary['max_abs_diff']:.1e}.",
        "",
    ]
    held_out = read_json("run.json", root=runs["rn-roi-filtered"])["folds"][0]["test"][0]
    lines += _stream_section(model, root, held_out, figures)
    shown = held_out if held_out.isprintable() else md_text(held_out)  # one line in the block
    lines += [
        "## Reproduce",
        "",
        "```",
        f"dmt22 synth CORPUS --subjects {plan.subjects} --takes {plan.takes} "
        f"--duration-s {plan.duration_s:g} --seed {seed}",
        f"dmt22 train CORPUS --out RUN --method rn-roi --protocol loso --epochs {plan.epochs} "
        f"--patience {plan.patience}   # and --no-filters",
        "dmt22 evaluate RUN RUN_UNFILTERED",
        "dmt22 export RUN --fold subject1 -o rn_roi.onnx",
        f"dmt22 classify rn_roi.onnx CORPUS/{shown}.npz --stream "
        f"--labels CORPUS/{shown}_labels.csv",
        "```",
        "",
        f"Total time {time.perf_counter() - started:.0f} s.",
        "",
    ]
    report = folder / "report.md"
    atomic_text(report, "\n".join(lines))
    return report
