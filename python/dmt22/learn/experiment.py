"""A corpus put together for one training configuration: the one place that does it.

:class:`Experiment` finds the recordings, reads the sensor size, makes the pipeline and the
protocol's folds and opens the feature store, once, for whoever trains or reads windows: the
trainer (:class:`dmt22.learn.train.Trainer`), the dataset
(:class:`dmt22.learn.data.CorpusWindows`), and through the trainer the grid and the demo. So a
dataset's windows are made from exactly the folds, features and cache that training uses.
With ``config.init`` the model to fine-tune is read and checked here too
(:mod:`dmt22.learn.finetune`): its pipeline is the experiment's, and `config` the run's
config with the model's feature frame filled in.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dmt22 import io
from dmt22._schema import corpus_sensor as corpus_sensor_of
from dmt22._schema import has_manifest
from dmt22.errors import Dmt22Error
from dmt22.features.pipeline import Pipeline
from dmt22.learn.config import TrainConfig
from dmt22.learn.corpus import FeatureStore, Fold, Recording, discover, folds


def corpus_sensor(root: Path, first: Recording) -> tuple[int, int]:
    """Return the corpus's sensor (width, height): ``corpus.json``'s, else the first file's.

    corpus.json's is checked (:func:`dmt22._schema.corpus_sensor`): BadFileError naming it.
    """
    sensor = corpus_sensor_of(root) if has_manifest(root) else None
    if sensor is not None:
        return sensor
    width, height, _ = io.sensor_of(first.path)
    return width, height


@dataclass(frozen=True)
class Experiment:
    """Recordings, sensor, pipeline, folds and feature store of a corpus under a config.

    Made with :meth:`open`. `recordings` are by id, `folds` in the protocol's order, `store`
    the feature cache of `pipeline` (None as cache: features are made in memory), `start`
    the model to fine-tune (a :class:`dmt22.learn.finetune.Start`) or None.
    """

    corpus: Path
    config: TrainConfig
    recordings: dict[str, Recording]
    width: int
    height: int
    pipeline: Pipeline
    folds: list[Fold]
    store: FeatureStore
    start: Any = None

    @classmethod
    def open(
        cls,
        corpus: str | os.PathLike[str],
        config: TrainConfig,
        cache: str | os.PathLike[str] | None = None,
    ) -> Experiment:
        """Put a corpus together for `config`; raise ValueError when it lacks what it needs."""
        root = Path(corpus)
        recordings = {r.id: r for r in discover(root)}
        width, height = corpus_sensor(root, next(iter(recordings.values())))
        start = None
        if config.init is not None:
            from dmt22.learn.finetune import check_start, load_start

            start = load_start(config.init)
            config = check_start(start, config, width, height)
        pipeline = config.pipeline(width, height)
        made = folds(
            list(recordings.values()), config.protocol, seed=config.seed, repeats=config.repeats
        )
        store = FeatureStore(pipeline, cache)
        return cls(root, config, recordings, width, height, pipeline, made, store, start)

    def fold(self, which: int | str) -> Fold:
        """One fold, by index or by name (``subject1``, ``split0``, ``seed0``)."""
        names = [f.name for f in self.folds]
        protocol = self.config.protocol
        if isinstance(which, str):
            if which not in names:
                raise Dmt22Error(f"{protocol} has no fold {which!r}; it has {', '.join(names)}")
            return self.folds[names.index(which)]
        if not 0 <= which < len(self.folds):
            raise Dmt22Error(f"{protocol} has folds 0-{len(self.folds) - 1}, got {which}")
        return self.folds[which]
