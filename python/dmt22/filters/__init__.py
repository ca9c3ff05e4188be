"""Event-noise filters: the paper's chain and the baseline denoisers, both run by the Rust core.

- :mod:`dmt22.filters.chain`: the paper's chain (First Event, Background Activity, Hot Pixel,
  Refractory, Polarity) on a bit-shift subsampled cell map; :func:`apply`, :func:`keep_mask`,
  :class:`FilterChain` and the defaults :data:`DEFAULTS`.
- :mod:`dmt22.filters.baselines`: STCF, BAF, DWF and FWF, the denoisers the chain is compared
  with.

>>> import dmt22
>>> kept = dmt22.filters.apply(events)                        # doctest: +SKIP
"""

from dmt22.filters import baselines
from dmt22.filters.chain import (
    DEFAULTS,
    FILTER_NAMES,
    FilterChain,
    FilterConfig,
    FilterCounts,
    FilterStats,
    PacketStats,
    apply,
    keep_mask,
)

__all__ = [
    "DEFAULTS",
    "FILTER_NAMES",
    "FilterChain",
    "FilterConfig",
    "FilterCounts",
    "FilterStats",
    "PacketStats",
    "apply",
    "baselines",
    "keep_mask",
]
