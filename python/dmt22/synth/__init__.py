"""Synthetic data: the built-in DMT22-like corpus and DAVIS-like noise added to any recording.

- :mod:`dmt22.synth.scene`: the corpus of scripted hand choreographies rendered into events by
  the Rust core (:func:`write_corpus`, :func:`make_recording`), every event with its origin.
- :mod:`dmt22.synth.bench`: varied benches (layout, camera, looks, sensor, noise, a detailed
  hand) for ``write_corpus(benches=N)``.
- :mod:`dmt22.synth.inject`: leak and shot noise injected into a recording, labelled, for
  scoring denoisers on real data.
"""

from dmt22.synth.bench import Bench
from dmt22.synth.inject import Injected, inject_noise
from dmt22.synth.scene import (
    GENERATOR_VERSION,
    OBJECTS,
    SCRIPTS,
    SETUPS,
    STEP_US,
    NoiseRates,
    Recording,
    Subject,
    choreography,
    corpus_plan,
    make_recording,
    write_corpus,
)

__all__ = [
    "GENERATOR_VERSION",
    "OBJECTS",
    "SCRIPTS",
    "SETUPS",
    "STEP_US",
    "Bench",
    "Injected",
    "NoiseRates",
    "Recording",
    "Subject",
    "choreography",
    "corpus_plan",
    "inject_noise",
    "make_recording",
    "write_corpus",
]
