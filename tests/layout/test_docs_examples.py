"""The quick start's Python example runs as written, from the repository's root, on the EDAT24
sample it names (its clock moved to start at 10^9 us, as a recording's may), and its streamed
statistics equal one call on the whole recording."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import dmt22
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _block(page: Path, heading: str) -> str:
    text = page.read_text()
    section = text[text.index(heading) :]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, f"{page}: no python block under {heading!r}"
    return match.group(1)


def test_filters_from_python_runs_as_written(monkeypatch: pytest.MonkeyPatch) -> None:
    code = _block(ROOT / "docs" / "quickstart.md", "## Filters from Python")
    read = dmt22.io.read

    def late(path: str) -> dmt22.Events:
        ev = read(path)
        return dmt22.Events(ev.x, ev.y, ev.t + 10**9, ev.p, ev.width, ev.height)

    monkeypatch.setattr(dmt22.io, "read", late)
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
    assert events.t[0] >= 10**9
    whole = dmt22.filters.FilterChain(240, 180)
    whole.push(events)
    chain = namespace["chain"]
    assert isinstance(chain, dmt22.filters.FilterChain)
    assert chain.stats.total == whole.stats.total
    assert chain.stats.total.events_in == len(events)
    assert out.getvalue().endswith("% removed\n")
