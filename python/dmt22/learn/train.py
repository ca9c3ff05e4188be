"""Training RN-ROI and LRCN-TBR on a corpus under a protocol; needs torch.

Design notes: docs/design.md, Classifiers, training, evaluation.

A run is a folder::

    RUN/run.json              the configuration, the pipeline and the folds (recording ids)
    RUN/<fold>/last.pt        checkpoint after every epoch (atomic), for --resume
    RUN/<fold>/best.pt        the model of the lowest validation loss, with its pipeline
    RUN/<fold>/history.json   loss and accuracy per epoch
    RUN/<fold>/predictions.npz  the test recordings' per-step labels and probabilities

Every file is written atomically (:mod:`dmt22._atomic`) into a fold folder that is a real
folder of the run (:func:`dmt22._paths.real_folder`: a fold folder that is a symlink, even to
a folder, is refused before any training), and read back only inside the run
(:func:`dmt22._paths.inside_names`), so a planted link is neither written through nor read.

Features come from the on-disk feature cache (a temporary one when none is given) and every
window is read by memory map through :class:`dmt22.learn.data.StepWindows`, so memory does not grow
with the corpus. Training samples `windows_per_recording` random windows of `window_steps` steps
from every training recording (and its mirror) per epoch, uses a class-weighted cross-entropy
(weights inverse to the training split's class frequencies), stops early when the validation
loss has not improved for `patience` epochs, and is deterministic for a seed: each epoch's
sampling and initial state derive from (fold seed, epoch), so a resumed run equals an
uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import io as _io
import json
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn
from torch.utils.data import DataLoader

from dmt22 import __version__
from dmt22._atomic import atomic_output
from dmt22._paths import inside_names, is_regular, real_folder
from dmt22._progress import Progress
from dmt22._schema import check_pipeline, load_json, read_json
from dmt22.errors import BadFileError, Dmt22Error
from dmt22.features.pipeline import Pipeline
from dmt22.labels import CLASSES
from dmt22.learn._malloc import release_freed_blocks
from dmt22.learn.checkpoint import load_checkpoint as load_checkpoint  # its home before
from dmt22.learn.config import TrainConfig, check_model_options
from dmt22.learn.corpus import CachedSteps, FeatureStore, Fold, Recording, Steps
from dmt22.learn.data import (
    Augment,
    PackedWindows,
    Source,
    StepWindows,
    fold_sources,
    normalisation,
)
from dmt22.learn.experiment import Experiment
from dmt22.learn.models import LrcnTbr, build


def class_weights(
    labels: Sequence[npt.NDArray[np.int8]], classes: int = len(CLASSES)
) -> torch.Tensor:
    """Weight classes by inverse frequency of labelled steps, mean 1 over present classes."""
    y = np.concatenate(labels)
    counts = np.bincount(y[y >= 0], minlength=classes).astype(np.float64)
    w = np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / max((counts > 0).sum(), 1), 0.0)
    return torch.tensor(w, dtype=torch.float32)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write a torch checkpoint atomically (temporary file, then rename)."""
    buf = _io.BytesIO()
    torch.save(payload, buf)
    with atomic_output(path) as f:
        f.write(buf.getbuffer())


class Trainer:
    """Trains every fold of a run; see the module docs."""

    def __init__(
        self,
        corpus: str | os.PathLike[str],
        out: str | os.PathLike[str],
        config: TrainConfig,
        *,
        resume: bool = False,
        cache: str | os.PathLike[str] | None = None,
        threads: int | None = None,
        progress: bool = True,
        workers: int = 0,
    ) -> None:
        self.corpus, self.out = Path(corpus), Path(out)
        self.progress, self.workers = progress, workers
        self.experiment = Experiment.open(self.corpus, config, cache)
        self.config = self.experiment.config  # with --init: the model's feature frame
        self.recordings: dict[str, Recording] = self.experiment.recordings
        self.pipeline: Pipeline = self.experiment.pipeline
        self.folds: list[Fold] = self.experiment.folds
        self.store: FeatureStore = self.experiment.store
        if threads:
            torch.set_num_threads(threads)
        release_freed_blocks()  # a step's freed chunks of frames leave memory at once
        self._prepare(resume)

    def _run_info(self) -> dict[str, Any]:
        return {
            "dmt22": __version__,
            "corpus": str(self.corpus.resolve()),
            "config": dataclasses.asdict(self.config),
            "pipeline": self.pipeline.to_dict(),
            "classes": list(CLASSES),
            "folds": [f.to_dict() for f in self.folds],
        }

    def _prepare(self, resume: bool) -> None:
        info = self._run_info()
        path = self.out / "run.json"
        if path.exists():
            if not resume:
                raise FileExistsError(
                    f"{self.out} already holds a run; pass --resume to continue it or choose "
                    "another --out"
                )
            old = read_json("run.json", root=self.out)
            if not isinstance(old, dict) or not isinstance(old.get("config"), dict):
                raise BadFileError(f"{path}: not a run.json dmt22 wrote", path=str(path))
            same = {k: old.get(k) == v for k, v in info.items() if k not in ("dmt22", "config")}
            old_cfg = {k: v for k, v in old["config"].items() if k not in ("epochs", "patience")}
            new_cfg = {k: v for k, v in info["config"].items() if k not in ("epochs", "patience")}
            if not all(same.values()) or old_cfg != new_cfg:
                diff = [k for k, v in same.items() if not v] + (
                    ["config"] if old_cfg != new_cfg else []
                )
                raise Dmt22Error(
                    f"{self.out}: --resume with a different {', '.join(diff)} than the run's; "
                    "only --epochs and --patience may change"
                )
        for fold in self.folds:  # before anything is trained or written
            real_folder(self.out, fold.name)
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as f:
            f.write(json.dumps(info, indent=1).encode())

    def run(self) -> list[dict[str, Any]]:
        """Train every fold not yet finished; returns each fold's history summary."""
        needed = sorted({i for f in self.folds for i in (*f.train, *f.val, *f.test)})
        store, tmp = self.store, None
        if store.cache is None:  # features still go to disk, to be memory-mapped
            tmp = tempfile.TemporaryDirectory(prefix="dmt22-features-")
            store = FeatureStore(self.pipeline, tmp.name)
        try:
            with Progress(len(needed), "features", enabled=self.progress) as bar:
                seqs = store.entries(
                    [self.recordings[i] for i in needed],
                    lambda done, total, name: bar.update(1, f"features {name}"),
                )
            return [self.train_fold(fold, seqs) for fold in self.folds]
        finally:
            if tmp is not None:
                tmp.cleanup()

    def train_fold(self, fold: Fold, seqs: Mapping[str, CachedSteps | Steps]) -> dict[str, Any]:
        """Train one fold (resuming from its last checkpoint), then predict its test set.

        `seqs` holds the fold's recordings by id: cache entries (read by memory map) or steps.
        """
        cfg, pipe = self.config, self.pipeline
        folder = real_folder(self.out, fold.name, create=True)
        sources = fold_sources(fold, "train", seqs, cfg.mirror)
        labels = [s.labels for s, _ in sources]
        pipe = self.fold_pipeline(sources)
        weights = class_weights(labels)
        model = self.initial_model(fold)
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.lr)
        state: dict[str, Any] = {"epoch": 0, "best": float("inf"), "bad": 0, "history": []}
        if is_regular(folder / "last.pt"):
            ck = load_checkpoint(inside_names(self.out, fold.name, "last.pt"))
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optimizer"])
            state = {k: ck[k] for k in ("epoch", "best", "bad")}
            where = f"{folder / 'last.pt'}: history"
            state["history"] = load_json(ck["history"], where, error=BadFileError)
        done = state["epoch"] >= cfg.epochs or state["bad"] >= cfg.patience
        if done and is_regular(folder / "predictions.npz"):
            return {"fold": fold.name, "epochs": state["epoch"], "skipped": True}
        loss_fn = nn.CrossEntropyLoss(weight=weights, ignore_index=-1)
        n_batches = -(-len(sources) * cfg.windows_per_recording // cfg.batch_size)
        total = max(cfg.epochs - state["epoch"], 0) * n_batches
        bar = Progress(total, f"{fold.name} epoch {state['epoch'] + 1}", enabled=self.progress)
        while state["epoch"] < cfg.epochs and state["bad"] < cfg.patience:
            epoch = state["epoch"]
            bar.update(0, f"{fold.name} epoch {epoch + 1}/{cfg.epochs}")
            train_loss, train_acc = self._epoch(
                model, opt, loss_fn, sources, pipe, fold, epoch, bar
            )
            val_loss, val_acc = evaluate_loss(model, [seqs[i] for i in fold.val], pipe, loss_fn)
            state["history"].append(
                {
                    "epoch": epoch + 1,
                    "train_loss": train_loss,
                    "train_acc": train_acc,
                    "val_loss": val_loss,
                    "val_acc": val_acc,
                }
            )
            state["epoch"] = epoch + 1
            if val_loss < state["best"]:
                state["best"], state["bad"] = val_loss, 0
                save_checkpoint(
                    folder / "best.pt", self._best_payload(model, pipe, fold, epoch + 1)
                )
            else:
                state["bad"] += 1
            bar.update(
                0, loss=train_loss, acc=f"{100 * train_acc:.1f}%", val_acc=f"{100 * val_acc:.1f}%"
            )
            save_checkpoint(
                folder / "last.pt",
                {
                    "model": model.state_dict(),
                    "optimizer": opt.state_dict(),
                    "epoch": state["epoch"],
                    "best": state["best"],
                    "bad": state["bad"],
                    "history": json.dumps(state["history"]),
                },
            )
            with atomic_output(folder / "history.json") as f:
                f.write(json.dumps(state["history"], indent=1).encode())
        bar.close()
        best = load_checkpoint(inside_names(self.out, fold.name, "best.pt"))
        model.load_state_dict(best["model"])
        write_predictions(folder / "predictions.npz", model, [seqs[i] for i in fold.test], pipe)
        return {"fold": fold.name, "epochs": state["epoch"], "best_val_loss": state["best"]}

    def fold_pipeline(self, sources: Sequence[Source]) -> Pipeline:
        """Return the pipeline a fold trains with: normalisation learned on `sources`.

        Fine-tuning keeps the model's own normalisation.
        """
        start = self.experiment.start
        if start is not None:
            kept: Pipeline = start.pipeline
            return kept  # the weights were trained on its normalisation
        mean, std = normalisation(sources, self.pipeline)
        return self.pipeline.with_normalisation(mean, std)

    def initial_model(self, fold: Fold) -> nn.Module:
        """Return the model of `fold` before its first step: seeded, or the fine-tuned one."""
        cfg = self.config
        torch.manual_seed(fold.seed)
        model = build(cfg.method, **cfg.model_options(), alexnet_weights=cfg.alexnet_weights)
        start = self.experiment.start
        if start is not None:
            model.load_state_dict(start.state)
        return model

    def _best_payload(
        self, model: nn.Module, pipe: Pipeline, fold: Fold, epoch: int
    ) -> dict[str, Any]:
        return {
            "model": model.state_dict(),
            "method": self.config.method,
            "model_options": json.dumps(self.config.model_options()),
            "pipeline": json.dumps(pipe.to_dict()),
            "classes": json.dumps(list(CLASSES)),
            "config": json.dumps(dataclasses.asdict(self.config)),
            "fold": fold.name,
            "epoch": epoch,
        }

    def _epoch(
        self,
        model: nn.Module,
        opt: torch.optim.Optimizer,
        loss_fn: nn.Module,
        sources: list[Source],
        pipe: Pipeline,
        fold: Fold,
        epoch: int,
        bar: Progress,
    ) -> tuple[float, float]:
        cfg = self.config
        rng = np.random.default_rng([fold.seed, epoch, 11])
        torch.manual_seed(int(rng.integers(2**31)))
        windows = [
            (i, int(rng.integers(max(len(sources[i][0]) - cfg.window_steps, 0) + 1)))
            for i in range(len(sources))
            for _ in range(cfg.windows_per_recording)
        ]
        order = rng.permutation(len(windows))
        # the augmentation's seed is drawn only when it is on: runs without it draw as before
        augment = Augment(cfg.shift_px, cfg.scale, 0, cfg.rotation, cfg.pace, cfg.activity)
        if augment.active:
            augment = dataclasses.replace(augment, seed=int(rng.integers(2**31)))
        data = StepWindows(sources, [windows[k] for k in order], cfg.window_steps, pipe, augment)
        batches: Iterable[tuple[torch.Tensor, ...]]
        packed = pipe.kind == "tbr" and isinstance(model, LrcnTbr)
        if packed:  # frames move as their bytes, made float32 inside the first convolution
            batches = DataLoader(
                PackedWindows(data), batch_size=cfg.batch_size, num_workers=self.workers
            )
            mean, std = (float(np.float32(v[0])) for v in (pipe.mean, pipe.std))
        else:
            batches = DataLoader(data, batch_size=cfg.batch_size, num_workers=self.workers)
        model.train()
        total_loss, correct, counted, n_seen = 0.0, 0, 0, 0
        for x, y, *steps in batches:
            opt.zero_grad()
            if packed:
                assert isinstance(model, LrcnTbr)
                logits = model.forward_bytes(x, steps[0], mean, std)
            else:
                logits = model(x)
            loss = loss_fn(logits.reshape(-1, logits.shape[-1]), y.reshape(-1))
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            mask = y >= 0
            total_loss += loss.item() * len(x)
            n_seen += len(x)
            correct += int((logits.argmax(-1)[mask] == y[mask]).sum())
            counted += int(mask.sum())
            bar.update(1, loss=total_loss / n_seen, acc=f"{100 * correct / max(counted, 1):.1f}%")
        return total_loss / max(n_seen, 1), correct / max(counted, 1)


@torch.no_grad()
def predict(
    model: nn.Module, features: npt.NDArray[Any], pipe: Pipeline
) -> npt.NDArray[np.float32]:
    """Class probabilities (steps, classes) of one whole recording."""
    model.eval()
    x = torch.from_numpy(pipe.normalise(features))[None]
    out: npt.NDArray[np.float32] = torch.softmax(model(x)[0], -1).numpy()
    return out


@torch.no_grad()
def evaluate_loss(
    model: nn.Module, seqs: Sequence[Steps | CachedSteps], pipe: Pipeline, loss_fn: nn.Module
) -> tuple[float, float]:
    """Mean loss per recording and step accuracy over whole recordings."""
    model.eval()
    if not seqs:
        return float("nan"), float("nan")
    losses, correct, counted = [], 0, 0
    for s in seqs:
        logits = model(torch.from_numpy(pipe.normalise(s.features))[None])[0]
        y = torch.from_numpy(s.labels.astype(np.int64))
        losses.append(float(loss_fn(logits, y)))
        mask = y >= 0
        correct += int((logits.argmax(-1)[mask] == y[mask]).sum())
        counted += int(mask.sum())
    return float(np.mean(losses)), correct / max(counted, 1)


def write_predictions(
    path: Path, model: nn.Module, seqs: Sequence[Steps | CachedSteps], pipe: Pipeline
) -> None:
    """Per-step labels and probabilities of the test recordings, concatenated, with offsets."""
    probs = [predict(model, s.features, pipe) for s in seqs]
    lengths = np.array([len(s.times) for s in seqs], np.int64)
    with atomic_output(path) as f:
        np.savez(
            f,
            ids=np.array([s.id for s in seqs]),
            offsets=np.concatenate([[0], np.cumsum(lengths)]),
            times=np.concatenate([s.times for s in seqs]),
            labels=np.concatenate([s.labels for s in seqs]),
            probabilities=np.concatenate(probs)
            if probs
            else np.zeros((0, len(CLASSES)), np.float32),
        )


def load_model(path: str | os.PathLike[str]) -> tuple[nn.Module, Pipeline, dict[str, Any]]:
    """Load a fold's ``best.pt``: (model in eval mode, its pipeline, the checkpoint's fields).

    Its ``model_options`` are checked before a model is built (:func:`check_model_options`:
    the ranges training makes them in) and its pipeline by the model reader's rule
    (:func:`dmt22._schema.check_pipeline`): BadFileError or BadModelError naming the key.
    """
    p = Path(path)
    ck = load_checkpoint(p)
    need = ("method", "model_options", "model", "pipeline")
    if any(k not in ck for k in need):
        raise BadFileError(f"{p}: not a fold's best.pt (needs {', '.join(need)})", path=str(p))
    try:
        options = load_json(ck["model_options"], f"{p}: model_options", error=BadFileError)
        pipeline = load_json(ck["pipeline"], f"{p}: pipeline", error=BadFileError)
        if not isinstance(options, dict) or not isinstance(pipeline, dict):
            raise BadFileError(f"{p}: model_options and pipeline must be objects", path=str(p))
        check_model_options(options, str(p))
        check_pipeline(pipeline, str(p))
        model = build(ck["method"], **options)
        model.load_state_dict(ck["model"])
    except (TypeError, KeyError, RuntimeError) as e:  # torch: missing keys, wrong shapes
        raise BadFileError(
            f"{p}: the checkpoint does not match its model ({e})", path=str(p)
        ) from None
    model.eval()
    return model, Pipeline.from_dict(pipeline), ck
