"""The statistics a reviewer asks for on top of :mod:`~swarmtouch.study.analysis`: sphericity,
Greenhouse-Geisser correction, effect sizes with confidence intervals, Wilson intervals.

Computed with pingouin from the same per-subject rates statsmodels' AnovaRM sees (the subjects
with every pattern), so the F here and there is one number (the tests check both against
pingouin's and statsmodels' own outputs):

- Mauchly's test of sphericity (:func:`pingouin.sphericity`) and the Greenhouse-Geisser epsilon
  and corrected p (:func:`pingouin.rm_anova` with ``correction=True``);
- generalised eta squared (Olejnik & Algina 2003; for one within factor SS_effect / SS_total)
  and partial eta squared SS_effect / (SS_effect + SS_error), with a 90 % confidence interval for
  partial eta squared from the noncentral F distribution (Steiger 2004: 90 %, because the F test
  is one-sided, so the interval excludes 0 exactly when p < .05). Generalised eta squared has no
  such exact interval and is given without one;
- for every pair of patterns: Hedges' g_av (pingouin's paired ``hedges``: the mean difference
  over the root mean square of the two SDs, bias-corrected for small n) with its 95 % CI
  (:func:`pingouin.compute_esci`), the paired t-test's 95 % CI of the mean difference (scipy), and the
  p corrected for multiple comparisons as in the analysis (Holm by default);
- each pattern's pooled recognition rate with its Wilson score 95 % interval
  (:func:`statsmodels.stats.proportion.proportion_confint`). The pooled trials of several subjects
  are not independent draws, so read the interval as descriptive; the per-subject SEM is in the
  analysis.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from swarmtouch.study.results import StudyAnalysis, _plain

ETA_CI_LEVEL = 0.90
EFFECT_CI_LEVEL = 0.95
RATE_CI_LEVEL = 0.95


@dataclass(frozen=True)
class Sphericity:
    """Mauchly's test: does every difference of two patterns have the same variance?

    Attributes
    ----------
    w, chi2 : float
    df : int
    p : float
    holds : bool
        ``p >= alpha``: no evidence against sphericity.
    """

    w: float
    chi2: float
    df: int
    p: float
    holds: bool


@dataclass(frozen=True)
class RmAnovaStats:
    """The repeated-measures ANOVA with its correction and effect sizes.

    Attributes
    ----------
    f, df_num, df_den, p : float
        Uncorrected (as AnovaRM).
    epsilon_gg : float
        Greenhouse-Geisser epsilon (1 / (k - 1) <= epsilon <= 1).
    p_gg : float
        p with both df multiplied by epsilon.
    df_num_gg, df_den_gg : float
    sphericity : Sphericity or None
        None when Mauchly's test is undefined (two patterns: sphericity holds trivially; fewer
        subjects than patterns: too few to estimate the covariance matrix), see ``sphericity_note``.
    sphericity_note : str
    eta_sq_generalised, eta_sq_partial : float
    eta_sq_partial_ci : tuple of float
        :data:`ETA_CI_LEVEL` interval of partial eta squared.
    subjects : int
    """

    f: float
    df_num: float
    df_den: float
    p: float
    epsilon_gg: float
    p_gg: float
    df_num_gg: float
    df_den_gg: float
    sphericity: Sphericity | None
    sphericity_note: str
    eta_sq_generalised: float
    eta_sq_partial: float
    eta_sq_partial_ci: tuple[float, float]
    subjects: int

    @property
    def p_reported(self) -> float:
        """The p to report: Greenhouse-Geisser's when Mauchly's test rejects sphericity, else the uncorrected."""
        return self.p_gg if self.sphericity is not None and not self.sphericity.holds else self.p


@dataclass(frozen=True)
class PairEffect:
    """One pair of patterns: the t-test, its effect size and intervals.

    Attributes
    ----------
    a, b : str
    n : int
    mean_diff_pct : float
        rate(a) - rate(b) [percentage points].
    diff_ci_pct : tuple of float or None
        95 % CI of the mean difference (None when t is undefined).
    t, p, p_adjusted : float or None
        As in :class:`~swarmtouch.study.results.PairedTest`.
    df : int
    hedges_g : float or None
        Hedges' g_av (positive when a is recognised more often).
    hedges_g_ci : tuple of float or None
    significant : bool
    note : str
    """

    a: str
    b: str
    n: int
    mean_diff_pct: float
    diff_ci_pct: tuple[float, float] | None
    t: float | None
    df: int
    p: float | None
    p_adjusted: float | None
    hedges_g: float | None
    hedges_g_ci: tuple[float, float] | None
    significant: bool
    note: str = ""


@dataclass(frozen=True)
class WilsonRate:
    """A pattern's pooled recognition rate with its Wilson score interval [%]."""

    pattern: str
    correct: int
    trials: int
    pct: float
    ci_low_pct: float
    ci_high_pct: float


@dataclass(frozen=True)
class StudyStatistics:
    """Everything this module adds to a :class:`~swarmtouch.study.results.StudyAnalysis`.

    Attributes
    ----------
    anova : RmAnovaStats or None
        None where the analysis has no ANOVA (its ``anova_note`` says why).
    pairs : tuple of PairEffect
        In the analysis' pair order.
    rates : tuple of WilsonRate
    correction : str
    alpha : float
    """

    anova: RmAnovaStats | None
    pairs: tuple[PairEffect, ...]
    rates: tuple[WilsonRate, ...]
    correction: str
    alpha: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (nan and inf become None)."""
        anova = None
        if self.anova is not None:
            anova = asdict(self.anova)
            anova["p_reported"] = self.anova.p_reported
            anova["eta_sq_partial_ci_level"] = ETA_CI_LEVEL
        return _plain({"anova": anova, "pairs": [asdict(p) for p in self.pairs],
                       "pair_ci_level": EFFECT_CI_LEVEL, "rates": [asdict(r) for r in self.rates],
                       "rate_ci_level": RATE_CI_LEVEL, "rate_ci_method": "wilson",
                       "correction": self.correction, "alpha": self.alpha})


# ---------------------------------------------------------------------------------- parts


def long_frame(result: StudyAnalysis):
    """Subject x pattern rates [%] in long format, for the subjects with every pattern (as AnovaRM)."""
    import pandas as pd

    rows = [(s.subject, p, s.pattern_rate_pct(p)) for s in result.subjects
            if all(p in s.by_pattern for p in result.patterns) for p in result.patterns]
    return pd.DataFrame(rows, columns=["subject", "pattern", "rate_pct"])


def partial_eta_sq_ci(f: float, df_num: float, df_den: float, level: float = ETA_CI_LEVEL) -> tuple[float, float]:
    """Confidence interval of partial eta squared by inverting the noncentral F distribution.

    The noncentrality lambda whose F distribution puts the observed F at the (1 + level) / 2 and
    (1 - level) / 2 quantiles bounds the interval; eta^2 = lambda / (lambda + df_num + df_den + 1)
    (Steiger 2004; as R's ``effectsize::F_to_eta2``). A bound is 0 where even lambda = 0 puts F
    below its quantile.
    """
    from scipy import optimize, stats

    def ncp(quantile: float) -> float:
        if stats.f.cdf(f, df_num, df_den) <= quantile:
            return 0.0
        high = max(10.0, 4.0 * f * df_num)
        while stats.ncf.cdf(f, df_num, df_den, high) > quantile:
            high *= 2.0
        return float(optimize.brentq(lambda lam: stats.ncf.cdf(f, df_num, df_den, lam) - quantile, 0.0, high,
                                     xtol=1e-10))

    tail = (1.0 - level) / 2.0
    low, high = ncp(1.0 - tail), ncp(tail)
    return low / (low + df_num + df_den + 1.0), high / (high + df_num + df_den + 1.0)


def rm_anova_stats(result: StudyAnalysis) -> RmAnovaStats | None:
    """pingouin's repeated-measures ANOVA of the analysis' complete subjects (None without an ANOVA)."""
    import pingouin as pg
    from scipy import stats

    if result.anova is None:
        return None
    frame = long_frame(result)
    k, n = len(result.patterns), frame["subject"].nunique()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            table = pg.rm_anova(frame, dv="rate_pct", within="pattern", subject="subject", correction=False,
                                detailed=True, effsize="ng2")
            effect, error = table.iloc[0], table.iloc[1]
            ss_effect, ss_error, ng2 = float(effect["SS"]), float(error["SS"]), float(effect["ng2"])
        except ZeroDivisionError:
            # pingouin 0.7 always runs Mauchly's test inside rm_anova, and its chi-square divides by
            # zero for 2 subjects x 3 patterns; the same sums of squares from their definition:
            ss_effect, ss_error, ng2 = _sums_of_squares(frame)
        epsilon = float(pg.epsilon(frame, dv="rate_pct", within="pattern", subject="subject", correction="gg"))
        sphericity, note = None, ""
        if k == 2:
            note = "two patterns: one difference, so sphericity holds by definition"
        elif n <= k - 1:
            note = (f"Mauchly's test needs more subjects than patterns minus one ({n} subjects, {k} patterns); "
                    "the Greenhouse-Geisser correction is given regardless")
        else:
            s = pg.sphericity(frame, dv="rate_pct", within="pattern", subject="subject", alpha=result.alpha)
            sphericity = Sphericity(float(s.W), float(s.chi2), int(s.dof), float(s.pval), bool(s.pval >= result.alpha))
    a = result.anova  # statsmodels' F, df and p: one number in both reports
    f, df_num, df_den = a.f, float(a.df_num), float(a.df_den)
    p_gg = float(stats.f.sf(f, df_num * epsilon, df_den * epsilon))  # as pingouin's p_GG_corr
    return RmAnovaStats(
        f=f, df_num=df_num, df_den=df_den, p=a.p, epsilon_gg=epsilon, p_gg=p_gg,
        df_num_gg=df_num * epsilon, df_den_gg=df_den * epsilon, sphericity=sphericity, sphericity_note=note,
        eta_sq_generalised=ng2, eta_sq_partial=ss_effect / (ss_effect + ss_error),
        eta_sq_partial_ci=partial_eta_sq_ci(f, df_num, df_den), subjects=int(n))


def _sums_of_squares(frame) -> tuple[float, float, float]:
    """SS_effect, SS_error and generalised eta^2 (SS_effect / SS_total) of a one-way repeated-measures design."""
    wide = frame.pivot(index="subject", columns="pattern", values="rate_pct").to_numpy(dtype=float)
    grand = wide.mean()
    ss_effect = wide.shape[0] * float(((wide.mean(axis=0) - grand) ** 2).sum())
    ss_subjects = wide.shape[1] * float(((wide.mean(axis=1) - grand) ** 2).sum())
    ss_total = float(((wide - grand) ** 2).sum())
    ss_error = ss_total - ss_effect - ss_subjects
    return ss_effect, ss_error, ss_effect / ss_total


def pair_effects(result: StudyAnalysis) -> tuple[PairEffect, ...]:
    """Hedges' g_av with its 95 % CI and the mean difference's CI for every pair of the analysis' t-tests."""
    import pingouin as pg
    from scipy import stats

    out = []
    for test in result.pairs:
        both = [s for s in result.subjects if test.a in s.by_pattern and test.b in s.by_pattern]
        x = np.array([s.pattern_rate_pct(test.a) for s in both], dtype=float)
        y = np.array([s.pattern_rate_pct(test.b) for s in both], dtype=float)
        g = g_ci = diff_ci = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if len(both) >= 2 and (x.std(ddof=1) + y.std(ddof=1)) > 0:
                g = float(pg.compute_effsize(x, y, paired=True, eftype="hedges"))
                ci = pg.compute_esci(g, len(x), len(y), paired=True, eftype="cohen", confidence=EFFECT_CI_LEVEL,
                                     decimals=12)
                g_ci = (float(ci[0]), float(ci[1]))
            if test.t is not None:  # scipy's interval: pingouin's ttest rounds its CI to 2 decimals
                ci = stats.ttest_rel(x, y).confidence_interval(EFFECT_CI_LEVEL)
                diff_ci = (float(ci.low), float(ci.high))
        out.append(PairEffect(test.a, test.b, test.n, test.mean_diff_pct, diff_ci, test.t, test.df, test.p,
                              test.p_adjusted, g, g_ci, test.significant, test.note))
    return tuple(out)


def wilson_rates(result: StudyAnalysis, level: float = RATE_CI_LEVEL) -> tuple[WilsonRate, ...]:
    """Every pattern's pooled rate with its Wilson score interval."""
    from statsmodels.stats.proportion import proportion_confint

    out = []
    for r in result.pattern_rates:
        low, high = proportion_confint(r.correct, r.trials, alpha=1.0 - level, method="wilson")
        out.append(WilsonRate(r.pattern, r.correct, r.trials, r.pooled_pct, 100.0 * float(low), 100.0 * float(high)))
    return tuple(out)


def study_statistics(result: StudyAnalysis) -> StudyStatistics:
    """Sphericity, corrections, effect sizes and intervals for an analysis (see the module docstring)."""
    return StudyStatistics(rm_anova_stats(result), pair_effects(result), wilson_rates(result), result.correction,
                           result.alpha)
