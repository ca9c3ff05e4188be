"""The classifiers' inputs: hand-ROI features and TBR frames, and the pipeline that makes them.

- :mod:`dmt22.features.accumulators`: ROI features and TBR frames of a recording or a stream
  (:func:`roi`, :func:`tbr`, :class:`RoiAccumulator`, :class:`TbrAccumulator`), crops, mirroring.
- :mod:`dmt22.features.pipeline`: filters + features + normalisation as one object
  (:class:`Pipeline`), the preprocessing a model was trained with; batch equals stream.
- :mod:`dmt22.features.tonic`: the same as tonic-style transforms.

>>> times, feats = dmt22.features.roi(events)   # (steps,), (steps, 4) float32  # doctest: +SKIP
"""

from dmt22.features.accumulators import (
    ALEXNET,
    RoiAccumulator,
    TbrAccumulator,
    crop_frames,
    mirror,
    mirror_roi,
    roi,
    tbr,
)
from dmt22.features.pipeline import KINDS, Pipeline, PipelineStream

__all__ = [
    "ALEXNET",
    "KINDS",
    "Pipeline",
    "PipelineStream",
    "RoiAccumulator",
    "TbrAccumulator",
    "crop_frames",
    "mirror",
    "mirror_roi",
    "roi",
    "tbr",
]
