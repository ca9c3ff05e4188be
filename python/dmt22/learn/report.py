"""The evaluation report of runs: ``report.md``, ``metrics.json``, ``table.json`` and figures.

Reads what :mod:`dmt22.learn.evaluate` measures of each run and what :mod:`dmt22.learn.table`
pools into the paper's results table; needs numpy only (matplotlib for the figures).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from dmt22._atomic import atomic_files, atomic_output
from dmt22.errors import utf8_name
from dmt22.labels import CLASSES
from dmt22.learn import table
from dmt22.learn.evaluate import RunResult, run_labels

_MD_ESCAPE = {"&": "&amp;", "<": "&lt;", ">": "&gt;"} | {c: "\\" + c for c in "\\`*_{}[]()#+-.!|~$"}


def md_text(text: str) -> str:
    r"""Return `text` as markdown that shows it as it is: no markup, no HTML, one line.

    Markdown's punctuation is backslash-escaped, ``&``, ``<`` and ``>`` become HTML
    entities, and characters that are not printable (a newline, a tab) are written as
    ``\uXXXX``. For free text (a path) in ``report.md``; method and protocol are known
    names (:func:`dmt22.learn.evaluate.load_run` refuses others).
    """
    return "".join(_MD_ESCAPE.get(c, c if c.isprintable() else f"\\u{ord(c):04x}") for c in text)


def md_code(text: str) -> str:
    """Return `text` as a markdown code span when it can be one (printable, no backtick).

    Else as :func:`md_text` writes it. For a name (a recording id) in prose.
    """
    return f"`{text}`" if text.isprintable() and "`" not in text else md_text(text)


def figure_text(text: str) -> str:
    """Return `text` for a matplotlib title: ``$`` escaped, so it is never parsed as math."""
    return text.replace("$", r"\$")


def write_report(
    results: Sequence[RunResult], out: str | os.PathLike[str], *, figures: bool = True
) -> Path:
    """Write ``report.md``, ``metrics.json``, ``table.json`` (and figures) for runs to `out`.

    ``table.json`` and the report's second table are the paper's results table
    (:mod:`dmt22.learn.table`: runs of one method, protocol and filters pooled over seeds and
    folds).
    Figures: that table as bars; accuracy and macro F1 per run with std over folds (filtered
    vs unfiltered side by side, the paper's Figs. 15-16), per-class F1 per run (Figs. 17-18),
    the pooled confusion matrix of the first run and a prediction timeline of its first test
    recording (Fig. 19).

    The files are written all or none (:func:`dmt22._atomic.atomic_files`, the report last): a
    failure leaves `out` as it was.
    """
    folder = Path(utf8_name(out))
    folder.mkdir(parents=True, exist_ok=True)
    # all the outputs or none: made in a private folder, placed together, the report last
    with atomic_files(folder, last=("report.md",)) as stage:
        summaries = [r.summary() for r in results]
        labels = run_labels(results)
        with atomic_output(stage / "metrics.json") as f:
            f.write(json.dumps(summaries, indent=1).encode())
        lines = [
            "# dmt22 evaluation",
            "",
            "Step accuracy and macro F1 over the test steps of each fold (30 ms steps), mean ± std "
            "over folds.",
            "",
            "| run | folds | accuracy % | macro F1 % | "
            + " | ".join(f"F1 {c} %" for c in CLASSES)
            + " |",
            "|---|---|---|---|" + "---|" * len(CLASSES),
        ]
        for label, s in zip(labels, summaries, strict=True):
            f1 = " | ".join(
                "-" if m is None else f"{100 * m:.1f} ± {100 * (sd or 0):.1f}"
                for m, sd in zip(s["f1_mean"], s["f1_std"], strict=True)
            )
            lines.append(
                f"| {label} | {len(s['folds'])} | {100 * s['accuracy_mean']:.2f} ± "
                f"{100 * s['accuracy_std']:.2f} | {100 * s['macro_f1_mean']:.2f} ± "
                f"{100 * s['macro_f1_std']:.2f} | {f1} |"
            )
        paper = table.entries(results)
        with atomic_output(stage / "table.json") as f:
            f.write(json.dumps([e.to_dict() for e in paper], indent=1).encode())
        lines += [
            "",
            "## Results table (the paper's layout)",
            "",
            "Runs of the same method, protocol and filters (a grid's seeds) pooled: mean ± std "
            "over every (run, fold).",
            "",
            *table.markdown(paper),
        ]
        lines += ["", "Runs:", ""] + [
            f"- {label}: {md_text(str(r.path))}" for label, r in zip(labels, results, strict=True)
        ]
        if figures:
            from dmt22.view import plots

            plots.results_table(paper, stage / "results_table.png")
            plots.run_comparison(summaries, stage / "comparison.png")
            plots.class_f1(summaries, stage / "class_f1.png")
            first = results[0]
            plots.confusion_matrix(first.pooled(), stage / "confusion.png", title=first.name)
            fp = first.folds[0]
            if fp.ids:
                plots.timeline(
                    fp.times[0],
                    fp.labels[0],
                    fp.probabilities[0].argmax(-1),
                    stage / "timeline.png",
                    title=figure_text(f"{first.name}: {fp.ids[0]} (fold {fp.fold})"),
                )
            lines += [
                "",
                "## Figures",
                "",
                "The results table as bars, per method:",
                "",
                "![results table](results_table.png)",
                "",
                "Accuracy and macro F1 per run (filtered vs unfiltered, the paper's Figs. 15-16):",
                "",
                "![comparison](comparison.png)",
                "",
                "Per-class F1 (Figs. 17-18):",
                "",
                "![per-class F1](class_f1.png)",
                "",
                f"Confusion matrix of {first.name}, all folds pooled:",
                "",
                "![confusion](confusion.png)",
                "",
                "Predictions against ground truth over a test recording (Fig. 19):",
                "",
                "![timeline](timeline.png)",
            ]
        with atomic_output(stage / "report.md") as f:
            f.write(("\n".join(lines) + "\n").encode())
    return folder / "report.md"
