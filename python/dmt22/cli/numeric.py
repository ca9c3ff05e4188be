"""Checked argparse types: every number (and figure name) a command takes is bounded here.

Each type refuses text that is not a number, a number that is not finite, or one outside the
option's range with argparse's one-line error (``dmt22 CMD: error: argument --X: ...``, exit
status 2) before the value reaches code that would overflow, allocate without bound or never
end with it. No option is declared with a bare ``int`` or ``float``:
``tests/cli/test_numeric_options.py`` walks every subcommand's parser and checks it. The ranges
of each option are chosen where the option is declared, from what it means; the shared ones are
here.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence

from dmt22 import _args, _core

#: Longest text read as one number (characters): far more than any sane value needs, and short
#: of Python's 4300-digit limit on int(), which would be a ValueError of its own.
MAX_DIGITS = 40
#: Longest time span an option takes (us): 2^40 us, about 12.7 days (the core's bound on a TBR
#: bin and an ROI step).
MAX_SPAN_US = 1 << 40
#: Most threads or cores an option takes (the API's bound, dmt22._args).
MAX_THREADS = _args.MAX_THREADS
#: Largest seed (seeds are 0..2^62).
MAX_SEED = 1 << 62
#: Largest byte count an option takes (bytes).
MAX_BYTES = 1 << 62
#: Largest count of events an option takes (events per chunk, packet or datagram).
MAX_EVENTS = 1 << 31
#: Longest run in seconds an option takes (``live --duration``): about 31.7 years.
MAX_SECONDS = 1e9


def _show(v: float) -> str:
    """Write a bound as text: 2^k for a large power of two, else the plain number."""
    if isinstance(v, int) and v >= 1 << 20 and v & (v - 1) == 0:
        return f"2^{v.bit_length() - 1}"
    return f"{v:g}" if isinstance(v, float) else str(v)


class Checked:
    """Base of the checked types (an argparse ``type``): the tests look for it."""

    #: What the option takes, for ``--help`` and the error message.
    text = "a value"

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.text}>"

    def _parse(self, text: str, convert: type[int] | type[float]) -> tuple[str, float]:
        """Return (the stripped text, its value by `convert`); ArgumentTypeError if neither."""
        s = str(text).strip()
        try:
            if len(s) > MAX_DIGITS:
                raise ValueError(s)
            return s, convert(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {self.text}, got {s!r:.50}") from None


class Integer(Checked):
    """An argparse ``type``: a whole number in `lo`..`hi` (both included), `unit` after it."""

    def __init__(self, lo: int, hi: int, unit: str = "") -> None:
        if lo > hi:
            raise ValueError(f"empty range {lo}..{hi}")
        self.lo, self.hi, self.unit = lo, hi, unit
        self.text = f"an integer in {_show(lo)}..{_show(hi)}{unit}"
        self.__name__ = "integer"

    def __call__(self, text: str) -> int:
        """Return `text` as an int, or raise ArgumentTypeError saying what is taken."""
        _, parsed = self._parse(text, int)
        value = int(parsed)
        if not self.lo <= value <= self.hi:
            raise argparse.ArgumentTypeError(f"expected {self.text}, got {value}")
        return value


class Real(Checked):
    """An argparse ``type``: a finite number in `lo`..`hi`, `unit` after it.

    `above`: `lo` itself is refused (a number > `lo`). `zero`: 0 is also taken, outside the
    range (``replay --speed 0``: as fast as possible).
    """

    def __init__(
        self, lo: float, hi: float, unit: str = "", *, above: bool = False, zero: bool = False
    ) -> None:
        if not lo <= hi:
            raise ValueError(f"empty range {lo}..{hi}")
        self.lo, self.hi, self.unit, self.above, self.zero = lo, hi, unit, above, zero
        low = f"> {_show(lo)}" if above else f">= {_show(lo)}"
        self.text = f"a finite number {low} and <= {_show(hi)}{unit}" + (", or 0" if zero else "")
        self.__name__ = "number"

    def __call__(self, text: str) -> float:
        """Return `text` as a float, or raise ArgumentTypeError saying what is taken."""
        s, value = self._parse(text, float)
        if self.zero and value == 0:
            return 0.0
        low_ok = value > self.lo if self.above else value >= self.lo
        if not (math.isfinite(value) and low_ok and value <= self.hi):
            raise argparse.ArgumentTypeError(f"expected {self.text}, got {s!r:.50}")
        return value


def integer(lo: int, hi: int, unit: str = "") -> Integer:
    """Make an argparse ``type``: a whole number in `lo`..`hi` (both included)."""
    return Integer(lo, hi, unit)


def real(lo: float, hi: float, unit: str = "", *, above: bool = False, zero: bool = False) -> Real:
    """Make an argparse ``type``: a finite number in `lo`..`hi` (see :class:`Real`)."""
    return Real(lo, hi, unit, above=above, zero=zero)


#: A time span in us that may be 0 (a filter's support or refractory time).
SPAN_US = integer(0, MAX_SPAN_US, " us")
#: A step or bin in us: 1 us to 2^40 us.
STEP_US = integer(1, MAX_SPAN_US, " us")
#: A seed.
SEED = integer(0, MAX_SEED)
#: Threads (or cores) to use.
THREADS = integer(1, MAX_THREADS)
#: A byte count (``--max-bytes``): at least 1 byte.
BYTES = integer(1, MAX_BYTES, " bytes")
#: A sensor side in pixels: 1 to ``_core.MAX_SENSOR_SIDE`` (8192).
SENSOR_SIDE = integer(1, int(_core.MAX_SENSOR_SIDE), " pixels")
#: Events at a time (a chunk read and filtered, a packet).
EVENTS = integer(1, MAX_EVENTS, " events")
#: A length of time in seconds that must pass before something stops (``live``).
SECONDS = real(0, MAX_SECONDS, " s", above=True)

#: The figure formats matplotlib's Agg canvas writes without anything else installed (pgf
#: needs LaTeX; gif and avif need a recent matplotlib).
FIGURE_FORMATS = (
    "png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp", "raw", "rgba",
)  # fmt: skip


class Figure(Checked):
    """An argparse ``type``: a figure's file name whose extension is one of `formats`.

    Anything else (no extension included) is refused while the command line is read, before
    any work, naming the extensions taken.
    """

    def __init__(self, formats: Sequence[str]) -> None:
        self.formats = tuple(formats)
        self.text = "a figure file: " + ", ".join(f".{f}" for f in self.formats)
        self.__name__ = "figure"

    def __call__(self, text: str) -> str:
        """Return `text`, or raise ArgumentTypeError naming the extensions taken."""
        name = os.path.basename(text)
        suffix = name.rsplit(".", 1)[-1].lower() if "." in name else ""
        if suffix not in self.formats:
            raise argparse.ArgumentTypeError(f"expected {self.text}, got {text!r:.80}")
        return text


#: A figure whose format follows its extension (``filter --plot``).
FIGURE = Figure(FIGURE_FORMATS)
#: A figure that is always drawn as PNG (``--roc``, ``classify --plot``, ``synth --preview``...).
PNG_FIGURE = Figure(("png",))


def is_checked(kind: object) -> bool:
    """Whether `kind` (an argparse ``type``) is one of these checked types, or a list of them."""
    return isinstance(kind, Checked) or isinstance(getattr(kind, "item", None), Checked)
