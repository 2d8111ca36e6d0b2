"""An APA-style (7th edition) results paragraph, written from the numbers of an analysis.

APA's number style: statistics that cannot exceed 1 (p, eta squared, epsilon) without the
leading zero; p to three decimals, "p < .001" below that; test statistics to two decimals with
their degrees of freedom; confidence intervals in brackets. Every number in the paragraph is
taken from :class:`~swarmtouch.study.results.StudyAnalysis` and
:class:`~swarmtouch.study.statistics.StudyStatistics`, so the text cannot drift from the tables.
"""

from __future__ import annotations

from swarmtouch.study.results import StudyAnalysis
from swarmtouch.study.statistics import ETA_CI_LEVEL, RATE_CI_LEVEL, StudyStatistics

_CORRECTION = {"holm": "Holm", "bonferroni": "Bonferroni", "none": "uncorrected"}


def unit(value: float, digits: int = 2) -> str:
    """A value bounded by 1 without its leading zero (``0.395`` -> ``.39``, ``-0.2`` -> ``-.20``)."""
    text = f"{value:.{digits}f}"
    return text.replace("0.", ".", 1) if text.startswith(("0.", "-0.")) else text


def p_value(p: float, name: str = "p") -> str:
    """``p = .021`` or ``p < .001``."""
    return f"{name} < .001" if p < 0.001 else f"{name} = {unit(p, 3)}"


def _df(value: float) -> str:
    return f"{value:g}" if float(value).is_integer() else f"{value:.2f}"


def anova_sentence(result: StudyAnalysis, statistics: StudyStatistics) -> str:
    """The ANOVA with sphericity, correction and effect sizes, or why there is none."""
    a = statistics.anova
    if a is None:
        return f"A repeated-measures ANOVA was not computed ({result.anova_note})."
    k = len(result.patterns)
    differed = "differed significantly" if a.p_reported < result.alpha else "did not differ significantly"
    low, high = a.eta_sq_partial_ci
    if a.sphericity is not None and not a.sphericity.holds:
        f_part = (f"F({_df(a.df_num_gg)}, {_df(a.df_den_gg)}) = {a.f:.2f}, {p_value(a.p_gg)}, "
                  f"Greenhouse-Geisser corrected (ε = {unit(a.epsilon_gg)})")
        sphericity = (f"Mauchly's test indicated a violation of sphericity, W = {unit(a.sphericity.w, 3)}, "
                      f"χ²({a.sphericity.df}) = {a.sphericity.chi2:.2f}, {p_value(a.sphericity.p)}, so the degrees of "
                      "freedom were corrected.")
    else:
        f_part = f"F({_df(a.df_num)}, {_df(a.df_den)}) = {a.f:.2f}, {p_value(a.p)}"
        if a.sphericity is not None:
            sphericity = (f"Mauchly's test did not indicate a violation of sphericity, W = {unit(a.sphericity.w, 3)}, "
                          f"χ²({a.sphericity.df}) = {a.sphericity.chi2:.2f}, {p_value(a.sphericity.p)}; with the "
                          f"Greenhouse-Geisser correction (ε = {unit(a.epsilon_gg)}) {p_value(a.p_gg)}.")
        else:
            sphericity = (f"Mauchly's test was not computed ({a.sphericity_note}); with the Greenhouse-Geisser "
                          f"correction (ε = {unit(a.epsilon_gg)}) {p_value(a.p_gg)}.")
    return (f"A one-way repeated-measures ANOVA over the {a.subjects} subjects with every pattern showed that "
            f"recognition rates {differed} across the {k} patterns, {f_part}, ηp² = {unit(a.eta_sq_partial)}, "
            f"{ETA_CI_LEVEL:.0%} CI [{unit(low)}, {unit(high)}], ηG² = {unit(a.eta_sq_generalised)}. {sphericity}")


def pairs_sentence(result: StudyAnalysis, statistics: StudyStatistics) -> str:
    """The pairwise comparisons: how many, which were significant, with t, corrected p and Hedges' g."""
    defined = [t for t in statistics.pairs if t.p is not None]
    if not defined:
        return "No pairwise comparison could be computed."
    rates = {r.pattern: r.mean_pct for r in result.pattern_rates}
    correction = _CORRECTION[statistics.correction]
    name = "p" if statistics.correction == "none" else f"p_{correction}"
    significant = [t for t in defined if t.significant]
    head = (f"Of the {len(defined)} pairwise comparisons (paired t-tests, {correction}"
            f"{'' if statistics.correction == 'none' else '-corrected'}, α = {unit(statistics.alpha)}), ")
    if not significant:
        largest = max(defined, key=lambda t: abs(t.hedges_g) if t.hedges_g is not None else 0.0)
        return head + (f"none was significant; the largest effect was {largest.a} vs {largest.b}, "
                       f"t({largest.df}) = {largest.t:.2f}, {p_value(largest.p_adjusted, name)}"
                       f"{_g(largest)}.")
    parts = [f"{t.a} (M = {rates[t.a]:.1f} %) vs {t.b} (M = {rates[t.b]:.1f} %), t({t.df}) = {t.t:.2f}, "
             f"{p_value(t.p_adjusted, name)}{_g(t)}" for t in significant]
    count = "one was" if len(significant) == 1 else f"{len(significant)} were"
    return head + f"{count} significant: " + "; ".join(parts) + "."


def _g(t) -> str:
    if t.hedges_g is None or t.hedges_g_ci is None:
        return ""
    return f", g = {t.hedges_g:.2f}, 95% CI [{t.hedges_g_ci[0]:.2f}, {t.hedges_g_ci[1]:.2f}]"


def rates_sentence(result: StudyAnalysis, statistics: StudyStatistics) -> str:
    """Overall recognition, and the best and worst recognised patterns with their Wilson intervals."""
    best = max(statistics.rates, key=lambda r: r.pct)
    worst = min(statistics.rates, key=lambda r: r.pct)
    level = f"{RATE_CI_LEVEL:.0%}"
    text = (f"Overall, {result.group_mean_pct:.1f} % of the {result.trials} trials were recognised "
            f"({len(result.subjects)} subjects). Recognition was highest for {best.pattern} ({best.pct:.1f} %, "
            f"{level} Wilson CI [{best.ci_low_pct:.1f}, {best.ci_high_pct:.1f}])")
    if worst.pattern != best.pattern:
        text += (f" and lowest for {worst.pattern} ({worst.pct:.1f} %, [{worst.ci_low_pct:.1f}, "
                 f"{worst.ci_high_pct:.1f}])")
    return text + "."


def results_paragraph(result: StudyAnalysis, statistics: StudyStatistics) -> str:
    """The whole paragraph: rates, ANOVA, pairwise comparisons."""
    sentences = [rates_sentence(result, statistics), anova_sentence(result, statistics)]
    if len(result.subjects) >= 2:
        sentences.append(pairs_sentence(result, statistics))
    return " ".join(sentences)
