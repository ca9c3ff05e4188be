"""Figures of the denoising benchmark (``dmt22 denoise-bench``).

ROC curves of every method on one plot per dataset, MESR per method and recording, and
throughput per method.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from dmt22._figures import pyplot as _pyplot
from dmt22._figures import save as _save


def _datasets(rows: Sequence[dict[str, Any]], labelled: bool) -> list[str]:
    seen: list[str] = []
    for r in rows:
        if ("roc" in r) == labelled and r["dataset"] not in seen:
            seen.append(r["dataset"])
    return seen


def _variants(rows: Sequence[dict[str, Any]]) -> list[str]:
    seen: list[str] = []
    for r in rows:
        if r["variant"] not in seen:
            seen.append(r["variant"])
    return seen


def roc_all(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """Draw one panel per labelled dataset with each method's ROC.

    TPR and FPR are averaged over recordings at each value of the main parameter; the legend
    gives the mean AUC.
    """
    plt = _pyplot()
    sets = _datasets(rows, labelled=True) or ["(no labelled data)"]
    fig, axes = plt.subplots(1, len(sets), figsize=(5.2 * len(sets), 5), squeeze=False)
    for ax, dataset in zip(axes[0], sets, strict=True):
        for v in _variants(rows):
            rs = [r for r in rows if r["dataset"] == dataset and r["variant"] == v and "roc" in r]
            if not rs:
                continue
            fpr = np.nanmean(np.array([r["roc"]["fpr"] for r in rs], dtype=float), axis=0)
            tpr = np.nanmean(np.array([r["roc"]["tpr"] for r in rs], dtype=float), axis=0)
            auc = np.mean([r["roc"]["auc"] for r in rs if r["roc"]["auc"] is not None])
            order = np.argsort(fpr, kind="stable")
            ax.plot(fpr[order], tpr[order], "o-", ms=3, lw=1.3, label=f"{v} (AUC {auc:.3f})")
        ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
        ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="noise kept (FPR)", ylabel="signal kept (TPR)")
        ax.set_title(dataset, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    _save(fig, path)


def mesr_bars(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """Draw the MESR of the kept events per method and recording.

    Synthetic recordings are averaged into one group when there are more than 8; the
    unfiltered MESR is the first bar.
    """
    plt = _pyplot()
    groups: dict[str, dict[str, list[float]]] = {}
    labelled = [r for r in rows if r["dataset"] == "synthetic"]
    many = len({r["case"] for r in labelled}) > 8
    for r in rows:
        if r["mesr_kept"] is None:
            continue
        g = (
            f"synthetic (mean of {len({x['case'] for x in labelled})})"
            if (many and r["dataset"] == "synthetic")
            else r["case"]
        )
        d = groups.setdefault(g, {})
        d.setdefault(r["variant"], []).append(r["mesr_kept"])
        if r["mesr_raw"] is not None:
            d.setdefault("unfiltered", []).append(r["mesr_raw"])
    names = ["unfiltered", *_variants(rows)]
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(groups) * len(names) / 3), 4.5))
    width = 0.8 / len(names)
    for i, v in enumerate(names):
        vals = [float(np.mean(groups[g][v])) if v in groups[g] else np.nan for g in groups]
        ax.bar(np.arange(len(groups)) + i * width, vals, width, label=v)
    ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, list(groups), rotation=30, ha="right")
    ax.tick_params(axis="x", labelsize=7)
    ax.set_ylabel("MESR of the kept events")
    ax.legend(fontsize=7, ncols=2)
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def throughput_bars(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    """Median keep_mask throughput (M events/s, one thread) of each method."""
    plt = _pyplot()
    names = _variants(rows)
    vals = [
        float(np.median([r["throughput_ev_s"] for r in rows if r["variant"] == v])) / 1e6
        for v in names
    ]
    fig, ax = plt.subplots(figsize=(6, 4))
    bars = ax.bar(names, vals, color="tab:blue")
    ax.bar_label(bars, fmt="%.0f", fontsize=8)
    ax.set_ylabel("M events/s (median over recordings)")
    ax.set_title("keep_mask, one thread, incl. validation", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)
