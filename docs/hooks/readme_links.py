"""mkdocs hook: include README.md into docs/index.md with its links made to work on the site.

README.md sits at the repository root and links `docs/<page>.md`, `docs/figures/...`,
`ARCHITECTURE.md`, `CHANGELOG.md` and other files of the repository, so that they work on
GitHub. Included as it is into docs/index.md, the same links would point below docs/, and
mkdocs resolves links after pymdownx.snippets has included the text, so the include of the
README is done here instead, on the line `--8<-- "README.md"`: `docs/` is dropped from links,
ARCHITECTURE.md and CHANGELOG.md go to the pages that include them, and any other repository
path goes to the repository on GitHub (`repo_url`). Every other page's includes are left to
pymdownx.snippets. The README itself stays as GitHub shows it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

_INCLUDE = re.compile(r'^--8<-- "README\.md"\s*$', re.MULTILINE)
_LINK = re.compile(r"(\]\()([^)\s#]+)((?:#[^)\s]*)?\))")
_PAGES = {"ARCHITECTURE.md": "architecture.md", "CHANGELOG.md": "changelog.md"}


def _rewrite(target: str, repo_url: str) -> str:
    if "://" in target or target.startswith(("mailto:", "/")):
        return target
    if target.startswith("docs/"):
        return target[len("docs/") :]
    if target in _PAGES:
        return _PAGES[target]
    kind = "tree" if target.endswith("/") else "blob"
    return f"{repo_url.rstrip('/')}/{kind}/main/{target}"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Replace the README include with the README, its repository-relative links rewritten."""
    if not _INCLUDE.search(markdown):
        return markdown
    readme = (Path(config["config_file_path"]).parent / "README.md").read_text(encoding="utf-8")
    repo_url = config.get("repo_url") or ""
    readme = _LINK.sub(lambda m: m.group(1) + _rewrite(m.group(2), repo_url) + m.group(3), readme)
    return _INCLUDE.sub(lambda _: readme, markdown)
