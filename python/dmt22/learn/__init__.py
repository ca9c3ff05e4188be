"""Learning and reporting: corpora, training with torch, the experiment grid, reports, export.

- :mod:`dmt22.learn.config`: :class:`TrainConfig`, the one home of the training defaults.
- :mod:`dmt22.learn.corpus`: recordings, the paper's protocols and folds, the feature store.
- :mod:`dmt22.learn.experiment`: recordings, sensor, pipeline, folds and feature store put
  together once for the trainer, the dataset, the grid and the demo.
- :mod:`dmt22.learn.data`: windows of steps as torch-free datasets.
- :mod:`dmt22.learn.models`: RN-ROI and LRCN-TBR (torch).
- :mod:`dmt22.learn.train`: the trainer and checkpoints (torch).
- :mod:`dmt22.learn.grid`: the paper's table as a grid of runs (Ray).
- :mod:`dmt22.learn.evaluate` and :mod:`dmt22.learn.table`: metrics, reports, the table.
- :mod:`dmt22.learn.export`: ONNX export with the pipeline in the metadata.
- :mod:`dmt22.learn.demo`: ``dmt22 demo``, the whole system on the built-in corpus.

Importing this package imports none of them (torch is an extra); the runtime
(:mod:`dmt22.run`) never imports anything from here.
"""
