"""matplotlib, loaded only when a figure is drawn, and the one way a figure is written (atomic)."""

from __future__ import annotations

import os
from typing import Any

from dmt22._atomic import atomic_output


def pyplot() -> Any:
    """Return matplotlib's pyplot on the Agg backend, or raise ImportError naming the extra."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'dmt22[plot]'") from None
    return plt


def save(fig: Any, path: str | os.PathLike[str], *, dpi: int = 110, format: str = "png") -> None:
    """Lay out `fig`, write it atomically to `path` and close it."""
    plt = pyplot()
    fig.tight_layout()
    with atomic_output(path) as f:
        fig.savefig(f, format=format, dpi=dpi)
    plt.close(fig)
