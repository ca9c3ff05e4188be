"""The package's layout: wings that follow the pipeline, no import circle, a runtime without
learning or reporting code. Read from the source with ``ast``, function-level imports included."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "dmt22"

# who may import whom, by wing (a wing imports only wings of a lower rank)
RANKS = {
    "errors": 0,
    "_core": 0,
    "_args": 1,
    "_atomic": 1,
    "_paths": 1,
    "_progress": 1,
    "_figures": 2,
    "_schema": 2,
    "events": 1,
    "labels": 2,
    "io": 3,
    "filters": 4,
    "features": 5,
    "synth": 6,
    "denoise": 7,
    "run": 8,
    "view": 9,
    "learn": 10,
    "cli": 11,
    "__main__": 12,
}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every dmt22 module `path` imports, at any depth of its code (TYPE_CHECKING included)."""
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "dmt22"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "dmt22":
                continue
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(
                    sub
                    if (PACKAGE.parent / sub.replace(".", "/")).exists()
                    or (PACKAGE.parent / (sub.replace(".", "/") + ".py")).exists()
                    else node.module
                )
    return out


def graph() -> dict[str, set[str]]:
    mods = {module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}
    # a module's import of its own package's __init__ is how Python loads it, not an edge
    return {m: {d for d in deps if d in mods and d != m} for m, deps in mods.items()}


def wing(module: str) -> str:
    return module.split(".")[1] if "." in module else module


def test_no_import_circle() -> None:
    g = graph()
    # Tarjan's strongly connected components: every component must be one module
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w.startswith(v + "."):
                continue  # a package's __init__ re-exporting its own modules
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    assert circles == []


def test_wings_import_only_lower_wings() -> None:
    bad = []
    for mod, deps in graph().items():
        if mod == "dmt22":
            continue
        for d in deps:
            if d == "dmt22":
                continue  # __version__
            a, b = wing(mod), wing(d)
            if a != b and RANKS[b] >= RANKS[a]:
                bad.append(f"{mod} -> {d}")
    assert sorted(bad) == []


def test_the_runtime_imports_no_learning_or_reporting_code() -> None:
    g = graph()
    seen, todo = set(), [m for m in g if wing(m) == "run"]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += list(g[m])
    assert sorted(m for m in seen if wing(m) in ("learn", "view", "denoise", "cli")) == []


def test_at_most_twelve_public_top_level_modules() -> None:
    public = sorted(
        p.stem if p.is_file() else p.name
        for p in PACKAGE.iterdir()
        if not p.name.startswith("_")
        and (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists()))
    )
    assert len(public) <= 12, public
    assert set(public) <= set(RANKS)


def test_the_api_reference_covers_every_public_module() -> None:
    import re

    public = set()
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        if name != "dmt22" and not any(p.startswith("_") for p in name.split(".")[1:]):
            public.add(name)
    pages = (PACKAGE.parents[1] / "docs" / "reference").glob("*.md")
    shown = {m for page in pages for m in re.findall(r"^::: (\S+)", page.read_text(), re.M)}
    assert sorted(public - shown) == []
    assert sorted(shown - public - {"dmt22"}) == []
