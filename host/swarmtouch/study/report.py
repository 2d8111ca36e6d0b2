"""The analysis as a Markdown report, a confusion-matrix heatmap and a per-pattern bar chart.

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot state, no display).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from swarmtouch.study.analysis import AnovaResult, StudyAnalysis

CONFUSION_PNG = "confusion.png"
RECOGNITION_PNG = "recognition.png"


def _num(value: float | None, digits: int = 1) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}"


def _p(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return "< 0.0001" if value < 0.0001 else f"{value:.4f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> list[str]:
    align = align or "l" + "r" * (len(header) - 1)
    rule = ["---:" if a == "r" else "---" for a in align]
    return ["| " + " | ".join(header) + " |", "| " + " | ".join(rule) + " |",
            *("| " + " | ".join(row) + " |" for row in rows)]


def format_anova(anova: AnovaResult) -> str:
    """``F(5, 25) = 3.26, p = 0.0210, partial eta^2 = 0.395 (6 subjects)``."""
    return (f"F({anova.df_num:g}, {anova.df_den:g}) = {anova.f:.2f}, p = {_p(anova.p)}, "
            f"partial eta^2 = {anova.partial_eta_sq:.3f} ({len(anova.subjects)} subjects)")


def markdown_report(result: StudyAnalysis, images: dict[str, str] | None = None) -> str:
    """The whole analysis as Markdown.

    Parameters
    ----------
    result : StudyAnalysis
    images : dict, optional
        ``{"confusion": path, "recognition": path}`` relative to the report, to embed.
    """
    lines = ["# Tactile pattern recognition", ""]
    lines += [f"{len(result.subjects)} subjects, {result.trials} trials, {len(result.patterns)} patterns. "
              f"Group mean recognition **{result.group_mean_pct:.1f} %** (mean of the subjects' rates "
              f"{result.mean_of_subjects_pct:.1f} %, range {min(s.rate_pct for s in result.subjects):.1f} to "
              f"{max(s.rate_pct for s in result.subjects):.1f} %).", ""]
    if result.notes:
        lines += ["## Data notes", "", *(f"- {n}" for n in result.notes), ""]

    lines += ["## Confusion matrix (% of each pattern's trials)", "",
              "Rows: the pattern played; columns: the answer.", ""]
    header = ["Actual \\ response", *result.confusion.responses, "trials"]
    rows = []
    for i, name in enumerate(result.confusion.actual):
        cells = [f"**{v:.1f}**" if j == i else f"{v:.1f}" for j, v in enumerate(result.confusion.percent[i])]
        rows.append([name, *cells, str(sum(result.confusion.counts[i]))])
    lines += _table(header, rows) + [""]
    if images and "confusion" in images:
        lines += [f"![confusion matrix]({images['confusion']})", ""]

    lines += ["## Recognition per pattern", ""]
    rows = [[r.pattern, f"{r.correct}/{r.trials}", _num(r.pooled_pct), _num(r.mean_pct), _num(r.sem_pct), str(r.subjects)]
            for r in result.pattern_rates]
    lines += _table(["Pattern", "correct", "pooled %", "mean of subjects %", "SEM %", "subjects"], rows) + [""]
    if images and "recognition" in images:
        lines += [f"![recognition per pattern]({images['recognition']})", ""]

    lines += ["## Recognition per subject (%)", ""]
    rows = []
    for s in result.subjects:
        per = [_num(s.pattern_rate_pct(p)) for p in result.patterns]
        rows.append([s.subject, ", ".join(s.sessions), f"{s.correct}/{s.trials}", f"**{s.rate_pct:.1f}**", *per,
                     _num(s.median_rt_ms, 0)])
    lines += _table(["Subject", "sessions", "correct", "all", *result.patterns, "median RT ms"], rows,
                    "ll" + "r" * (len(result.patterns) + 3)) + [""]

    lines += ["## Repeated-measures ANOVA", "",
              "Recognition rate across patterns, subjects as the repeated factor (statsmodels AnovaRM).", ""]
    lines += [f"**{format_anova(result.anova)}**" if result.anova else f"Not available: {result.anova_note}."]
    if result.anova and result.anova_note:
        lines += ["", f"Note: {result.anova_note}."]
    lines += [""]
    if result.friedman:
        f = result.friedman
        lines += [f"Friedman test (ranks; no normality assumption): chi^2({f.df}) = {f.chi2:.2f}, p = {_p(f.p)}.", ""]
    elif result.friedman_note:
        lines += [f"Friedman test {result.friedman_note}.", ""]

    correction = {"none": "no correction", "holm": "Holm correction", "bonferroni": "Bonferroni correction"}
    lines += ["## Paired t-tests", "",
              f"Two-tailed, over the subjects who had both patterns; {correction[result.correction]} over "
              f"{sum(t.p is not None for t in result.pairs)} tests, significant when the adjusted p < "
              f"{result.alpha:g}.", ""]
    rows = [[f"{t.a} - {t.b}", str(t.n), _num(t.mean_diff_pct), _num(t.t, 2), str(t.df), _p(t.p), _p(t.p_adjusted),
             "**yes**" if t.significant else "no", t.note] for t in result.pairs]
    lines += _table(["Pair", "n", "mean diff (points)", "t", "df", "p", "p adjusted", "significant", "note"], rows,
                    "lrrrrrrll") + [""]

    if result.paper is not None:
        lines += ["## As the paper computed it", "",
                  "For comparison with the paper's numbers only: a one-way between-subjects ANOVA ignores that "
                  "every subject gave every pattern (its df are those of the paper's F(5, 30)), and one-tailed "
                  "p-values halve the two-tailed ones.", ""]
        paper_anova = result.paper.anova
        lines += [f"Between-subjects ANOVA: {format_anova(paper_anova)}." if paper_anova else
                  "Between-subjects ANOVA: not computed (fewer than 2 complete subjects or no variance).", ""]
        rows = [[f"{a} - {b}", _p(p), "yes" if p < result.alpha else "no"] for a, b, p in result.paper.one_tailed]
        lines += _table(["Pair", "one-tailed p", f"< {result.alpha:g}"], rows, "lrl") + [""]

    lines += ["## Response times (ms, from pattern onset)", ""]
    rows = [[r.pattern, str(r.n), _num(r.mean_ms, 0), _num(r.sd_ms, 0), _num(r.median_ms, 0), str(r.n_correct),
             _num(r.median_correct_ms, 0)] for r in result.rt]
    lines += _table(["Pattern", "n", "mean", "SD", "median", "n correct", "median correct"], rows) + [""]
    return "\n".join(lines)


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=150)
    FigureCanvasAgg(figure)
    return figure


def plot_confusion(result: StudyAnalysis, path: Path) -> Path:
    """The confusion matrix in percent as a heatmap PNG, every cell labelled."""
    percent = np.array(result.confusion.percent)
    rows, cols = percent.shape
    figure = _figure(1.2 + 0.75 * cols, 1.0 + 0.65 * rows)
    ax = figure.add_subplot()
    image = ax.imshow(percent, cmap="Blues", vmin=0, vmax=100)
    for i in range(rows):
        for j in range(cols):
            ax.text(j, i, f"{percent[i, j]:.1f}", ha="center", va="center", fontsize=8,
                    color="white" if percent[i, j] > 60 else "black", fontweight="bold" if i == j else "normal")
    ax.set_xticks(range(cols), result.confusion.responses)
    ax.set_yticks(range(rows), result.confusion.actual)
    ax.set_xlabel("response")
    ax.set_ylabel("pattern played")
    ax.set_title(f"Recognition, % of trials ({len(result.subjects)} subjects)")
    figure.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="%")
    figure.tight_layout()
    figure.savefig(path)
    return path


def plot_recognition(result: StudyAnalysis, path: Path) -> Path:
    """Per-pattern recognition: mean of the subjects with SEM, each subject as a dot, chance as a line."""
    figure = _figure(1.5 + 0.8 * len(result.patterns), 3.9)
    ax = figure.add_subplot()
    x = np.arange(len(result.patterns))
    means = [r.mean_pct for r in result.pattern_rates]
    sems = [0.0 if not math.isfinite(r.sem_pct) else r.sem_pct for r in result.pattern_rates]
    ax.bar(x, means, yerr=sems, capsize=4, color="#4878a8", alpha=0.85, label="mean of subjects, SEM")
    for k, subject in enumerate(result.subjects):
        offset = (k - (len(result.subjects) - 1) / 2) * 0.05
        values = [subject.pattern_rate_pct(p) for p in result.patterns]
        xs = [xi + offset for xi, v in zip(x, values) if v is not None]
        ax.scatter(xs, [v for v in values if v is not None], s=10, color="black", zorder=3,
                   label="subjects" if k == 0 else None)
    ax.axhline(100.0 / len(result.patterns), color="grey", linestyle="--", linewidth=1, label="chance")
    ax.set_xticks(x, result.patterns)
    ax.set_ylim(0, 105)
    ax.set_ylabel("recognised, %")
    ax.set_title("Recognition per pattern")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=7, frameon=False)
    figure.tight_layout()
    figure.savefig(path)
    return path


def write_report(result: StudyAnalysis, out_dir: Path, plots: bool = True) -> Path:
    """Write ``report.md`` (and the two PNGs) into ``out_dir``; returns the report's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    images = {}
    if plots:
        plot_confusion(result, out_dir / CONFUSION_PNG)
        plot_recognition(result, out_dir / RECOGNITION_PNG)
        images = {"confusion": CONFUSION_PNG, "recognition": RECOGNITION_PNG}
    report = out_dir / "report.md"
    report.write_text(markdown_report(result, images) + "\n", encoding="utf-8")
    return report
