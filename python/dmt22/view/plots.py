"""Figures a person would rather look at than read. Needs matplotlib (``dmt22[plot]``)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from dmt22._figures import pyplot as _pyplot
from dmt22._figures import save as _save
from dmt22.filters.chain import FILTER_NAMES, FilterStats
from dmt22.labels import CLASSES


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
    suffix = os.fspath(path).rsplit(".", 1)[-1] if "." in os.fspath(path) else "png"
    _save(fig, path, format=suffix)


def _packet_label(stats: FilterStats) -> str:
    us = stats.config.get("step_us")
    return "per call" if us is None else f"{us / 1000:g} ms"


def roc_curve(curve: Any, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Draw a :class:`dmt22.denoise.metrics.Roc`: TPR against FPR, each point labelled."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 5.5))
    order = np.lexsort((curve.tpr, curve.fpr))
    ax.plot(curve.fpr[order], curve.tpr[order], "o-", lw=1.5)
    for v, x, y in zip(curve.values, curve.fpr, curve.tpr, strict=True):
        ax.annotate(f"{v:g}", (x, y), fontsize=7, xytext=(3, -8), textcoords="offset points")
    ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
    ax.set_xlabel("noise kept (FPR)")
    ax.set_ylabel("signal kept (TPR)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title(title or f"sweep of {curve.parameter}: AUC {curve.auc:.3f}")
    _save(fig, path)


def _spread(n: int, count: int) -> Any:
    """Return `count` indices spread evenly over ``0..n-1`` (all of them when n is smaller)."""
    return np.linspace(0, n - 1, min(count, n)).round().astype(int)


def _frame_grid(plt: Any, n: int, *, extra_height: float = 0.0) -> tuple[Any, list[Any]]:
    """Return a figure of `n` frames, 4 a row, every axis off, and its axes in reading order."""
    cols = min(4, max(1, n))
    rows = max(1, -(-n // cols))
    size = (3.2 * cols, 2.6 * rows + extra_height)
    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    return fig, list(axes.ravel())


def preview(
    events: Any,
    labels: Any,
    path: str | os.PathLike[str],
    *,
    frames: int = 8,
    step_us: int = 30_000,
    origin: Any = None,
    title: str | None = None,
) -> None:
    """Draw a strip of event frames over time, each titled with its label (to see the hand move).

    One frame in the middle of each of up to `frames` labelled segments (spread over the
    recording): ON events red, OFF blue, over `step_us`. With `origin`, noise events are
    drawn in grey so the signal stands out.
    """
    plt = _pyplot()
    segs = list(labels)
    if len(segs) > frames:
        picks = np.linspace(0, len(segs) - 1, frames).round().astype(int)
        segs = [segs[i] for i in picks]
    fig, axes = _frame_grid(plt, len(segs), extra_height=0.4)
    for ax, seg in zip(axes, segs, strict=False):
        mid = (seg.start_us + seg.end_us) // 2
        lo, hi = np.searchsorted(events.t, [mid - step_us // 2, mid + step_us // 2])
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
    _save(fig, path, dpi=100)


def roi_frames(
    events: Any,
    times: Any,
    features: Any,
    path: str | os.PathLike[str],
    *,
    step_us: int = 30_000,
    frames: int = 8,
) -> None:
    """Draw event-count frames of `frames` steps spread over the recording, ROI squares on top."""
    plt = _pyplot()
    picks = _spread(len(times), frames)
    fig, axes = _frame_grid(plt, len(picks))
    for ax, k in zip(axes, picks, strict=False):
        lo, hi = np.searchsorted(events.t, [times[k], times[k] + step_us])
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
    _save(fig, path, dpi=100)


def tbr_grid(times: Any, frames: Any, path: str | os.PathLike[str], *, count: int = 8) -> None:
    """Draw a grid of `count` TBR frames spread over the recording (grey level = the 8 bits)."""
    plt = _pyplot()
    picks = _spread(len(times), count)
    fig, axes = _frame_grid(plt, len(picks))
    for ax, k in zip(axes, picks, strict=False):
        ax.imshow(frames[k], cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"frame {k} @ {times[k] / 1e6:.2f} s", fontsize=8)
    _save(fig, path, dpi=100)


def _run_label(s: dict[str, Any]) -> str:
    return f"{s['method']}\n{s['protocol']}\n{'filtered' if s['filters'] else 'unfiltered'}"


def run_comparison(summaries: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """Accuracy and macro F1 (mean ± std over folds) per run (the paper's Figs. 15-16)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(4.5, 1.6 * len(summaries) + 2), 3.6))
    x = np.arange(len(summaries))
    for off, key, name in ((-0.18, "accuracy", "accuracy"), (0.18, "macro_f1", "macro F1")):
        mean = [100 * s[f"{key}_mean"] for s in summaries]
        std = [100 * s[f"{key}_std"] for s in summaries]
        bars = ax.bar(x + off, mean, 0.36, yerr=std, capsize=3, label=name)
        ax.bar_label(bars, fmt="%.1f", fontsize="x-small", padding=2)
    ax.set_xticks(x, [_run_label(s) for s in summaries], fontsize="small")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.legend(loc="lower right", fontsize="small")
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def class_f1(summaries: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """Per-class F1 (mean ± std over folds), one bar group per class (Figs. 17-18)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    x = np.arange(len(CLASSES))
    width = 0.8 / max(len(summaries), 1)
    for i, s in enumerate(summaries):
        mean = [100 * (v if v is not None else 0) for v in s["f1_mean"]]
        std = [100 * (v if v is not None else 0) for v in s["f1_std"]]
        label = _run_label(s).replace("\n", " ")
        ax.bar(x - 0.4 + (i + 0.5) * width, mean, width, yerr=std, capsize=2, label=label)
    ax.set_xticks(x, CLASSES)
    ax.set_ylabel("F1 %")
    ax.set_ylim(0, 105)
    ax.legend(fontsize="x-small", loc="lower left")
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def confusion_matrix(m: Any, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Draw a confusion matrix (:class:`dmt22.learn.evaluate.Metrics`): row percentages, counts."""
    plt = _pyplot()
    conf = np.array(m.confusion, np.float64)
    rows = conf.sum(axis=1, keepdims=True)
    pct = np.divide(100 * conf, rows, out=np.zeros_like(conf), where=rows > 0)
    fig, ax = plt.subplots(figsize=(5.2, 4.4))
    ax.imshow(pct, cmap="Blues", vmin=0, vmax=100)
    k = len(m.classes)
    for i in range(k):
        for j in range(k):
            colour = "white" if pct[i, j] > 60 else "black"
            ax.text(
                j,
                i,
                f"{pct[i, j]:.0f}%\n{int(conf[i, j])}",
                ha="center",
                va="center",
                fontsize="x-small",
                color=colour,
            )
    ax.set_xticks(range(k), m.classes, rotation=30)
    ax.set_yticks(range(k), m.classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title or f"accuracy {100 * m.accuracy:.1f} %", fontsize="small")
    _save(fig, path)


def timeline(
    times_us: Any,
    truth: Any,
    predicted: Any,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> None:
    """Predicted labels against ground truth over a recording (the paper's Fig. 19)."""
    plt = _pyplot()
    t = (np.asarray(times_us, np.int64) - int(times_us[0])) / 1e6 if len(times_us) else np.zeros(0)
    fig, ax = plt.subplots(figsize=(9, 2.8))
    truth = np.asarray(truth)
    shown = np.where(truth >= 0, truth, np.nan)
    ax.step(t, shown, where="post", lw=5, alpha=0.35, color="C0", label="ground truth")
    ax.step(t, np.asarray(predicted), where="post", lw=1.3, color="C3", label="predicted")
    ax.set_yticks(range(len(CLASSES)), CLASSES)
    ax.set_xlabel("time (s)")
    ok = (np.asarray(predicted) == truth)[truth >= 0]
    ax.set_title(title or "", fontsize="small")
    ax.legend(
        loc="upper right",
        fontsize="x-small",
        title=f"{100 * ok.mean():.1f} % of steps" if ok.size else None,
        title_fontsize="x-small",
    )
    ax.grid(alpha=0.3)
    _save(fig, path)


def results_table(entries: Sequence[Any], path: str | os.PathLike[str]) -> None:
    """Draw the paper's results table as bars: accuracy and macro F1 per protocol, filters on/off.

    One row of panels per method; `entries` are :class:`dmt22.learn.table.Entry` (mean ± std over
    seeds and folds).
    """
    plt = _pyplot()
    methods = list(dict.fromkeys(e.method for e in entries))
    fig, axes = plt.subplots(
        len(methods), 2, figsize=(10, 3.2 * len(methods)), squeeze=False, sharey=True
    )
    for row, method in zip(axes, methods, strict=True):
        mine = [e for e in entries if e.method == method]
        protocols = list(dict.fromkeys(e.protocol for e in mine))
        x = np.arange(len(protocols))
        panels = (("accuracy", "accuracy"), ("macro_f1", "macro F1"))
        for ax, (key, what) in zip(row, panels, strict=True):
            for off, filt, label in ((-0.2, True, "filters on"), (0.2, False, "filters off")):
                found = {e.protocol: e for e in mine if e.filters == filt}
                got = [found.get(p) for p in protocols]
                mean = [100 * getattr(e, f"{key}_mean") if e else 0 for e in got]
                std = [100 * getattr(e, f"{key}_std") if e else 0 for e in got]
                bars = ax.bar(x + off, mean, 0.4, yerr=std, capsize=3, label=label)
                ax.bar_label(bars, fmt="%.1f", fontsize="x-small", padding=2)
            ax.set_xticks(x, protocols, fontsize="small")
            ax.set_title(f"{method}: {what} (mean ± std over seeds x folds)", fontsize="small")
            ax.set_ylabel("%")
            ax.set_ylim(0, 105)
            ax.grid(axis="y", alpha=0.3)
        row[0].legend(loc="lower right", fontsize="x-small")
    _save(fig, path)
