"""Fixtures shared by the test files (helpers live in helpers.py)."""

from __future__ import annotations

from pathlib import Path

import dmt22
import pytest
from helpers import SAMPLES, edat24_path


@pytest.fixture(scope="session", params=SAMPLES)
def edat24(request: pytest.FixtureRequest) -> tuple[str, dmt22.Events]:
    return request.param, dmt22.io.read(edat24_path(request.param))


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small synthetic corpus: 3 subjects (the last also left-sided), 1 take, 4 s each."""
    from dmt22 import synth

    return synth.write_corpus(
        tmp_path_factory.mktemp("corpus"), subjects=3, takes=1, duration_s=4.0, seed=0
    )
