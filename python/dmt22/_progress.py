"""A small progress bar on stderr for long work (no dependency): count, ETA, and live values.

Redraws at most every 0.1 s; ends its line when done. Quiet when `enabled` is False.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class Progress:
    """``[#####     ] 12/40 desc  loss=0.41 acc=83.2%  3.1 s, ETA 9.4 s``.

    Use as a context manager, or call :meth:`close`; :meth:`update` advances and sets values.
    The ETA is the time per item so far times the items left; items passed with :meth:`skip`
    (done before this run: a resumed grid's finished cells) count as done but not in the rate.
    """

    def __init__(
        self, total: int, desc: str = "", *, enabled: bool = True, stream: TextIO | None = None
    ) -> None:
        self.total, self.desc, self.done = max(total, 0), desc, 0
        self.enabled = enabled
        self._stream = stream
        self._start = self._drawn = time.perf_counter()
        self._values: dict[str, Any] = {}
        self._skipped = 0
        self._closed = False
        self._shown: tuple[int, str, dict[str, Any]] | None = None
        self._draw(force=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, n: int = 1, text: str | None = None, **values: Any) -> None:
        """Advance by `n`; `text` replaces the description's tail, `values` are shown as k=v."""
        self.done += n
        if text is not None:
            self.desc = text
        self._values.update(values)
        self._draw(force=self.done >= self.total)

    def skip(self, n: int, text: str | None = None) -> None:
        """Advance by `n` items that took no time here (they are left out of the ETA)."""
        self._skipped += n
        self.update(n, text)

    def eta(self) -> float | None:
        """Seconds left at the rate so far; None before the first timed item or when done."""
        timed = self.done - self._skipped
        if timed <= 0 or self.done >= self.total:
            return None
        return (time.perf_counter() - self._start) / timed * (self.total - self.done)

    def _draw(self, *, force: bool = False) -> None:
        now = time.perf_counter()
        if not self.enabled or (not force and now - self._drawn < 0.1):
            return
        self._drawn = now
        self._shown = (self.done, self.desc, dict(self._values))
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(24 * min(frac, 1.0))
        vals = "  ".join(f"{k}={_fmt(v)}" for k, v in self._values.items())
        eta = self.eta()
        left = "" if eta is None else f", ETA {_duration(eta)}"
        line = (
            f"\r[{bar:<24}] {self.done}/{self.total} {self.desc}  {vals}  "
            f"{_duration(now - self._start)}{left}"
        )
        out = self._stream or sys.stderr
        out.write(f"{line:<100}")
        out.flush()

    def close(self) -> None:
        """Draw the final state and end the line."""
        if self._closed:
            return
        self._closed = True
        if self._shown != (self.done, self.desc, self._values):
            self._draw(force=True)
        if self.enabled:
            (self._stream or sys.stderr).write("\n")


def _duration(s: float) -> str:
    """``3.1 s``, ``12 min``, ``5.2 h``, ``2.1 d``."""
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h" if s < 86400 else f"{s / 86400:.1f} d"


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
