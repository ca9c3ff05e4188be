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


def roc_curve(curve: Any, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Draw a :class:`dmt22.scoring.RocCurve`: TPR against FPR, each point labelled by value."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 5.5))
    order = np.argsort(curve.fpr, kind="stable")
    ax.plot(curve.fpr[order], curve.tpr[order], "o-", lw=1.5)
    for v, x, y in zip(curve.values, curve.fpr, curve.tpr, strict=True):
        ax.annotate(f"{v:g}", (x, y), fontsize=7, xytext=(3, -8), textcoords="offset points")
    ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
    ax.set_xlabel("noise kept (FPR)")
    ax.set_ylabel("signal kept (TPR)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"sweep of {curve.sweep}: AUC {curve.auc:.3f}")
    fig.tight_layout()
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def preview(
    events: Any,
    labels: Any,
    path: str | os.PathLike[str],
    *,
    frames: int = 8,
    window_us: int = 30_000,
    origin: Any = None,
    title: str | None = None,
) -> None:
    """Draw a strip of event frames over time, each titled with its label (to see the hand move).

    One frame in the middle of each of up to `frames` labelled segments (spread over the
    recording): ON events red, OFF blue, over `window_us`. With `origin`, noise events are
    drawn in grey so the signal stands out.
    """
    plt = _pyplot()
    segs = list(labels)
    if len(segs) > frames:
        picks = np.linspace(0, len(segs) - 1, frames).round().astype(int)
        segs = [segs[i] for i in picks]
    cols = min(4, max(1, len(segs)))
    rows = max(1, -(-len(segs) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows + 0.4), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, seg in zip(axes.ravel(), segs, strict=False):
        mid = (seg.start_us + seg.end_us) // 2
        lo, hi = np.searchsorted(events.t, [mid - window_us // 2, mid + window_us // 2])
        img = np.full((events.height, events.width, 3), 1.0)
        x, y, p = events.x[lo:hi], events.y[lo:hi], events.p[lo:hi]
        if origin is not None:
            noise = np.asarray(origin)[lo:hi] > 0
            img[y[noise], x[noise]] = (0.6, 0.6, 0.6)
            x, y, p = x[~noise], y[~noise], p[~noise]
        img[y[p], x[p]] = (0.85, 0.1, 0.1)
        img[y[~p], x[~p]] = (0.1, 0.2, 0.85)
        ax.imshow(img, interpolation="nearest")
        ax.set_title(f"{seg.label} @ {mid / 1e6:.2f} s ({hi - lo} ev)", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)


def roi_frames(
    events: Any,
    times: Any,
    features: Any,
    path: str | os.PathLike[str],
    *,
    dt_us: int = 30_000,
    frames: int = 8,
) -> None:
    """Draw event-count frames of `frames` steps spread over the recording, ROI squares on top."""
    plt = _pyplot()
    picks = np.linspace(0, len(times) - 1, min(frames, len(times))).round().astype(int)
    cols = min(4, max(1, len(picks)))
    rows = max(1, -(-len(picks) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, k in zip(axes.ravel(), picks, strict=False):
        lo, hi = np.searchsorted(events.t, [times[k], times[k] + dt_us])
        img = np.zeros((events.height, events.width))
        np.add.at(img, (events.y[lo:hi], events.x[lo:hi]), 1)
        ax.imshow(img, cmap="gray_r", vmax=max(1.0, float(np.percentile(img, 99.5))))
        cx, cy, side, active = features[k]
        if side > 0:
            ax.add_patch(
                plt.Rectangle(
                    (cx - side / 2, cy - side / 2), side, side, fill=False, color="tab:red", lw=1.5
                )
            )
        ax.set_title(f"{times[k] / 1e6:.2f} s: side {side:.0f}, {active:.0f} % active", fontsize=8)
    fig.tight_layout()
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)


def tbr_grid(times: Any, frames: Any, path: str | os.PathLike[str], *, count: int = 8) -> None:
    """Draw a grid of `count` TBR frames spread over the recording (grey level = the 8 bits)."""
    plt = _pyplot()
    picks = np.linspace(0, len(times) - 1, min(count, len(times))).round().astype(int)
    cols = min(4, max(1, len(picks)))
    rows = max(1, -(-len(picks) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, k in zip(axes.ravel(), picks, strict=False):
        ax.imshow(frames[k], cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"frame {k} @ {times[k] / 1e6:.2f} s", fontsize=8)
    fig.tight_layout()
    with atomic_output(path) as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)
