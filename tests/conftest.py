"""Fixtures shared by the test files (helpers live in helpers.py)."""

from __future__ import annotations

import dmt22
import pytest
from helpers import SAMPLES, edat24_path


@pytest.fixture(scope="session", params=SAMPLES)
def edat24(request: pytest.FixtureRequest) -> tuple[str, dmt22.Events]:
    return request.param, dmt22.io.read(edat24_path(request.param))
