"""Figures a person would rather look at than read. Needs matplotlib (``dmt22[plot]``)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from dmt22._atomic import atomic_output
from dmt22.filters import FILTER_NAMES, FilterStats


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'dmt22[plot]'") from None
    return plt


def filter_curves(
    stats: FilterStats, path: str | os.PathLike[str], *, title: str | None = None
) -> None:
    """Draw cumulative and per-packet "% filtered" curves (the paper's Figs. 12-13) to `path`.

    Top: cumulative % of events removed by the chain and by each enabled filter alone.
    Bottom: the same per packet (instantaneous). Time in seconds from the first packet.
    """
    plt = _pyplot()
    pk = stats.packets
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    if len(pk) == 0:
        top.text(0.5, 0.5, "no events", ha="center", transform=top.transAxes)
    else:
        t_s = (pk.start_us - pk.start_us[0]) / 1e6
        n_in = pk.events_in.astype(float)
        removed = n_in - pk.events_kept
        curves = [("chain", removed, 2.2)]  # drawn in black, on top
        curves += [
            (f, pk.alone_removed[:, i].astype(float), 1.0)
            for i, f in enumerate(FILTER_NAMES)
            if stats.config[f]
        ]
        cum_in = np.cumsum(n_in)
        for name, rem, lw in curves:
            chain = name == "chain"
            style = {"color": "black", "zorder": 3} if chain else {}
            label = name if chain else f"{name} alone"
            top.plot(t_s, 100 * np.cumsum(rem) / cum_in, lw=lw, label=label, **style)
            bottom.plot(t_s, 100 * rem / n_in, lw=lw * 0.7, label=label, **style)
    top.set_ylabel("cumulative % filtered")
    bottom.set_ylabel(f"% filtered per packet ({_packet_label(stats)})")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    top.legend(loc="lower right", fontsize="small")
    c = stats.config
    top.set_title(
        title
        or (
            f"s = {c['subsample']}, dt_ba = {c['dt_ba_us']} us, dt_refr = {c['dt_refr_us']} us, "
            f"hot pixel rule {c['hot_pixel_rule']}: {stats.total.percent_removed:.1f} % removed"
        )
    )
    fig.tight_layout()
    suffix = os.fspath(path).rsplit(".", 1)[-1] if "." in os.fspath(path) else "png"
    with atomic_output(path) as f:
        fig.savefig(f, format=suffix, dpi=110)
    plt.close(fig)


def _packet_label(stats: FilterStats) -> str:
    us = stats.config.get("packet_us")
    return "per call" if us is None else f"{us / 1000:g} ms"
