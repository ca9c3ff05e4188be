"""The quick start's Python example runs as written, from the repository's root, on the EDAT24
sample it names, and its streamed statistics equal one call on the whole recording."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import dmt22

ROOT = Path(__file__).resolve().parents[2]


def _block(page: Path, heading: str) -> str:
    text = page.read_text()
    section = text[text.index(heading) :]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, f"{page}: no python block under {heading!r}"
    return match.group(1)


def test_filters_from_python_runs_as_written() -> None:
    code = _block(ROOT / "docs" / "quickstart.md", "## Filters from Python")
    out = io.StringIO()
    here = Path.cwd()
    namespace: dict[str, object] = {}
    try:
        os.chdir(ROOT)
        with contextlib.redirect_stdout(out):
            exec(compile(code, "quickstart.md", "exec"), namespace)
    finally:
        os.chdir(here)
    events = namespace["events"]
    assert isinstance(events, dmt22.Events)
    whole = dmt22.filters.FilterChain(240, 180)
    whole.push(events)
    chain = namespace["chain"]
    assert isinstance(chain, dmt22.filters.FilterChain)
    assert chain.stats.total == whole.stats.total
    assert chain.stats.total.events_in == len(events)
    assert out.getvalue().endswith("% removed\n")
