"""The analysis as a Markdown report (with an APA-style results paragraph), the confusion matrix
as a LaTeX table, a confusion-matrix heatmap and a per-pattern bar chart.

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot state, no display),
in every format of :class:`~swarmtouch.figures.FigureOptions`; the heatmap is drawn as vector
cells (``pcolormesh``), so its PDF holds no raster image.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from swarmtouch.figures import FigureOptions
from swarmtouch.study.results import AnovaResult, StudyAnalysis
from swarmtouch.study.apa import results_paragraph
from swarmtouch.study.statistics import ETA_CI_LEVEL, StudyStatistics

CONFUSION = "confusion"
RECOGNITION = "recognition"
CONFUSION_PNG = f"{CONFUSION}.png"
RECOGNITION_PNG = f"{RECOGNITION}.png"
CONFUSION_TEX = "confusion.tex"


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


def _ci(pair: tuple[float, float] | None, digits: int = 2) -> str:
    return "-" if pair is None else f"[{pair[0]:.{digits}f}, {pair[1]:.{digits}f}]"


def markdown_report(result: StudyAnalysis, images: dict[str, str] | None = None,
                    statistics: StudyStatistics | None = None) -> str:
    """The whole analysis as Markdown.

    Parameters
    ----------
    result : StudyAnalysis
    images : dict, optional
        ``{"confusion": path, "recognition": path}`` relative to the report, to embed.
    statistics : StudyStatistics, optional
        Sphericity, corrections, effect sizes and intervals
        (:func:`~swarmtouch.study.statistics.study_statistics`), with the APA-style paragraph.
    """
    lines = ["# Tactile pattern recognition", ""]
    lines += [f"{len(result.subjects)} subjects, {result.trials} trials, {len(result.patterns)} patterns. "
              f"Group mean recognition **{result.group_mean_pct:.1f} %** (mean of the subjects' rates "
              f"{result.mean_of_subjects_pct:.1f} %, range {min(s.rate_pct for s in result.subjects):.1f} to "
              f"{max(s.rate_pct for s in result.subjects):.1f} %).", ""]
    if statistics is not None:
        lines += ["## Results", "", results_paragraph(result, statistics), ""]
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
    wilson = {w.pattern: w for w in statistics.rates} if statistics is not None else {}
    rows = [[r.pattern, f"{r.correct}/{r.trials}", _num(r.pooled_pct),
             *([_ci((wilson[r.pattern].ci_low_pct, wilson[r.pattern].ci_high_pct), 1)] if wilson else []),
             _num(r.mean_pct), _num(r.sem_pct), str(r.subjects)]
            for r in result.pattern_rates]
    lines += _table(["Pattern", "correct", "pooled %", *(["Wilson 95 % CI"] if wilson else []), "mean of subjects %",
                     "SEM %", "subjects"], rows) + [""]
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
    anova = statistics.anova if statistics is not None else None
    if anova is not None:
        sph = anova.sphericity
        lines += [("Mauchly's test of sphericity: " + (f"W = {sph.w:.4f}, chi^2({sph.df}) = {sph.chi2:.2f}, p = "
                   f"{_p(sph.p)}: {'no evidence against' if sph.holds else 'violated, so read the corrected p'} "
                   "sphericity." if sph is not None else f"not computed ({anova.sphericity_note})."))
                  + f" Greenhouse-Geisser epsilon = {anova.epsilon_gg:.3f}: F({anova.df_num_gg:.2f}, "
                  f"{anova.df_den_gg:.2f}), p = {_p(anova.p_gg)} (pingouin).", "",
                  f"Effect size: partial eta^2 = {anova.eta_sq_partial:.3f}, {ETA_CI_LEVEL:.0%} CI "
                  f"{_ci(anova.eta_sq_partial_ci, 3)} (noncentral F); generalised eta^2 = "
                  f"{anova.eta_sq_generalised:.3f}.", ""]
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
    if statistics is None:
        rows = [[f"{t.a} - {t.b}", str(t.n), _num(t.mean_diff_pct), _num(t.t, 2), str(t.df), _p(t.p),
                 _p(t.p_adjusted), "**yes**" if t.significant else "no", t.note] for t in result.pairs]
        lines += _table(["Pair", "n", "mean diff (points)", "t", "df", "p", "p adjusted", "significant", "note"], rows,
                        "lrrrrrrll") + [""]
    else:
        rows = [[f"{t.a} - {t.b}", str(t.n), _num(t.mean_diff_pct), _ci(t.diff_ci_pct, 1), _num(t.t, 2), str(t.df),
                 _p(t.p), _p(t.p_adjusted), _num(t.hedges_g, 2), _ci(t.hedges_g_ci), "**yes**" if t.significant
                 else "no", t.note] for t in statistics.pairs]
        lines += _table(["Pair", "n", "mean diff (points)", "95 % CI", "t", "df", "p", "p adjusted", "Hedges' g",
                         "g 95 % CI", "significant", "note"], rows, "lrrrrrrrrrll") + [""]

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


def latex_confusion(result: StudyAnalysis, label: str = "tab:confusion") -> str:
    """The confusion matrix in percent as a LaTeX table (booktabs), diagonal in bold, trials per row.

    Needs ``\\usepackage{booktabs}`` in the paper's preamble. Pattern names are escaped.
    """
    cols = result.confusion.responses
    lines = ["% Generated by swarmtouch study analyze; needs \\usepackage{booktabs}",
             "\\begin{table}[t]", "\\centering",
             f"\\caption{{Recognition of each tactile pattern, \\% of its trials ({len(result.subjects)} subjects, "
             f"{result.trials} trials). Rows: pattern played; columns: answer.}}",
             f"\\label{{{label}}}",
             f"\\begin{{tabular}}{{l{'r' * len(cols)}r}}", "\\toprule",
             f" & \\multicolumn{{{len(cols)}}}{{c}}{{Response}} & \\\\",
             f"\\cmidrule(lr){{2-{len(cols) + 1}}}",
             "Pattern & " + " & ".join(map(latex_escape, cols)) + " & $n$ \\\\", "\\midrule"]
    for i, name in enumerate(result.confusion.actual):
        cells = [f"\\textbf{{{v:.1f}}}" if j == i else f"{v:.1f}" for j, v in enumerate(result.confusion.percent[i])]
        lines.append(f"{latex_escape(name)} & " + " & ".join(cells) + f" & {sum(result.confusion.counts[i])} \\\\")
    lines += ["\\bottomrule", "\\end{tabular}", "\\end{table}"]
    return "\n".join(lines) + "\n"


_LATEX_SPECIAL = {"\\": "\\textbackslash{}", "&": "\\&", "%": "\\%", "$": "\\$", "#": "\\#", "_": "\\_",
                  "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}"}


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped."""
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text)


def _figure(options: FigureOptions, screen_in: tuple[float, float], paper_aspect: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    size = options.size_in(1, paper_aspect) if options.paper else screen_in
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def plot_confusion(result: StudyAnalysis, out_dir: Path, options: FigureOptions = FigureOptions()) -> list[Path]:
    """The confusion matrix in percent as a heatmap, every cell labelled; returns the files."""
    percent = np.array(result.confusion.percent)
    rows, cols = percent.shape
    with options.context():
        figure = _figure(options, (1.2 + 0.75 * cols, 1.0 + 0.65 * rows), 0.95 * rows / cols)
        ax = figure.add_subplot()
        # Vector cells (not imshow's raster), so the PDF stays sharp at any zoom.
        image = ax.pcolormesh(np.arange(cols + 1) - 0.5, np.arange(rows + 1) - 0.5, percent, cmap="Blues",
                              vmin=0, vmax=100)
        ax.set_xlim(-0.5, cols - 0.5)
        ax.set_ylim(rows - 0.5, -0.5)
        ax.set_aspect("equal")
        small = "x-small" if options.paper else 8
        for i in range(rows):
            for j in range(cols):
                ax.text(j, i, f"{percent[i, j]:.1f}", ha="center", va="center", fontsize=small,
                        color="white" if percent[i, j] > 60 else "black", fontweight="bold" if i == j else "normal")
        ax.set_xticks(range(cols), result.confusion.responses)
        ax.set_yticks(range(rows), result.confusion.actual)
        ax.set_xlabel("response")
        ax.set_ylabel("pattern played")
        bar = figure.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="% of trials")
        bar.solids.set_rasterized(False)  # matplotlib rasterises colorbars of >= 50 colours; keep it vector
        return options.save(figure, out_dir, CONFUSION)


def plot_recognition(result: StudyAnalysis, out_dir: Path, options: FigureOptions = FigureOptions(),
                     statistics: StudyStatistics | None = None) -> list[Path]:
    """Per-pattern recognition: mean of the subjects with SEM, each subject as a dot, chance as a line;
    with ``statistics`` also each pattern's pooled rate with its Wilson 95 % interval."""
    with options.context():
        figure = _figure(options, (1.5 + 0.8 * len(result.patterns), 3.9), 0.8)
        ax = figure.add_subplot()
        x = np.arange(len(result.patterns))
        means = [r.mean_pct for r in result.pattern_rates]
        sems = [0.0 if not math.isfinite(r.sem_pct) else r.sem_pct for r in result.pattern_rates]
        ax.bar(x, means, yerr=sems, capsize=3, color="#4878a8", alpha=0.85, label="mean of subjects, SEM")
        for k, subject in enumerate(result.subjects):
            offset = (k - (len(result.subjects) - 1) / 2) * 0.05
            values = [subject.pattern_rate_pct(p) for p in result.patterns]
            xs = [xi + offset for xi, v in zip(x, values) if v is not None]
            ax.scatter(xs, [v for v in values if v is not None], s=6, color="black", zorder=3,
                       label="subjects" if k == 0 else None)
        if statistics is not None:
            pooled = np.array([w.pct for w in statistics.rates])
            low = pooled - np.array([w.ci_low_pct for w in statistics.rates])
            high = np.array([w.ci_high_pct for w in statistics.rates]) - pooled
            ax.errorbar(x + 0.3, pooled, yerr=[low, high], fmt="D", markersize=3, color="#c0504d", capsize=2,
                        lw=0.8, label="pooled, Wilson 95 % CI")
        ax.axhline(100.0 / len(result.patterns), color="grey", linestyle="--", linewidth=1, label="chance")
        ax.set_xticks(x, result.patterns)
        ax.set_ylim(0, 105)
        ax.set_ylabel("recognised [%]")
        figure.legend(loc="outside lower center", ncol=2, fontsize="small", frameon=False)
        return options.save(figure, out_dir, RECOGNITION)


def write_report(result: StudyAnalysis, out_dir: Path, plots: bool = True, statistics: StudyStatistics | None = None,
                 options: FigureOptions = FigureOptions(), latex: bool = False) -> Path:
    """Write ``report.md`` (the figures in every format, and with ``latex`` ``confusion.tex``) into
    ``out_dir``; returns the report's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    images = {}
    if plots:
        plot_confusion(result, out_dir, options)
        plot_recognition(result, out_dir, options, statistics)
        shown = next((f for f in ("png", "svg") if f in options.formats), None)  # what Markdown viewers show
        if shown is not None:
            images = {"confusion": f"{CONFUSION}.{shown}", "recognition": f"{RECOGNITION}.{shown}"}
    if latex:
        (out_dir / CONFUSION_TEX).write_text(latex_confusion(result), encoding="utf-8")
    report = out_dir / "report.md"
    report.write_text(markdown_report(result, images, statistics) + "\n", encoding="utf-8")
    return report
