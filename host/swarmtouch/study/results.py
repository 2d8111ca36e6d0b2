"""What :func:`swarmtouch.study.analysis.analyze` returns: the confusion matrix, the rates, each
test's result and the whole :class:`StudyAnalysis`, with their JSON form (``to_dict``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ConfusionMatrix:
    """Counts of (actual pattern, response), rows as in the paper's Table 1.

    Attributes
    ----------
    actual : tuple of str
        Row labels: the patterns presented.
    responses : tuple of str
        Column labels: the presented patterns, then any answer never presented.
    counts : tuple of tuple of int
        ``counts[i][j]``: trials of ``actual[i]`` answered ``responses[j]``.
    """

    actual: tuple[str, ...]
    responses: tuple[str, ...]
    counts: tuple[tuple[int, ...], ...]

    @property
    def percent(self) -> tuple[tuple[float, ...], ...]:
        """Each row as percentages of its trials."""
        return tuple(tuple(100.0 * c / sum(row) if sum(row) else 0.0 for c in row) for row in self.counts)


@dataclass(frozen=True)
class SubjectRates:
    """One subject's answers.

    Attributes
    ----------
    subject : str
    sessions : tuple of str
    correct, trials : int
    by_pattern : dict
        ``{pattern: (correct, trials)}`` for the patterns this subject was given.
    median_rt_ms : float or None
    """

    subject: str
    sessions: tuple[str, ...]
    correct: int
    trials: int
    by_pattern: dict[str, tuple[int, int]]
    median_rt_ms: float | None

    @property
    def rate_pct(self) -> float:
        return 100.0 * self.correct / self.trials

    def pattern_rate_pct(self, pattern: str) -> float | None:
        correct, trials = self.by_pattern.get(pattern, (0, 0))
        return 100.0 * correct / trials if trials else None


@dataclass(frozen=True)
class PatternRate:
    """One pattern's recognition.

    Attributes
    ----------
    pattern : str
    correct, trials : int
        Over every subject.
    pooled_pct : float
        ``correct / trials`` (the diagonal of the confusion matrix).
    mean_pct, sem_pct : float
        Mean of the subjects' rates and its standard error (nan with one subject).
    subjects : int
    """

    pattern: str
    correct: int
    trials: int
    pooled_pct: float
    mean_pct: float
    sem_pct: float
    subjects: int


@dataclass(frozen=True)
class AnovaResult:
    """An F test of recognition rate across patterns.

    Attributes
    ----------
    method : str
        ``"repeated-measures"`` (statsmodels AnovaRM) or ``"between-subjects"`` (scipy f_oneway).
    f, df_num, df_den, p : float
    partial_eta_sq : float
        ``F df_num / (F df_num + df_den)``.
    subjects : tuple of str
        Subjects included (those with every pattern).
    """

    method: str
    f: float
    df_num: float
    df_den: float
    p: float
    partial_eta_sq: float
    subjects: tuple[str, ...]


@dataclass(frozen=True)
class FriedmanResult:
    """Friedman's rank test across patterns (no normality assumption; rates near 100 % are not normal)."""

    chi2: float
    df: int
    p: float
    subjects: tuple[str, ...]


@dataclass(frozen=True)
class PairedTest:
    """A paired t-test of two patterns' rates over the subjects who had both.

    Attributes
    ----------
    a, b : str
    n : int
        Subjects in the test.
    mean_diff_pct : float
        Mean of rate(a) - rate(b) [percentage points].
    t, df : float
    p : float or None
        Two-tailed; None when the test is undefined (see ``note``).
    p_adjusted : float or None
        After the chosen correction over every defined test.
    significant : bool
        ``p_adjusted < alpha``.
    note : str
    """

    a: str
    b: str
    n: int
    mean_diff_pct: float
    t: float | None
    df: int
    p: float | None
    p_adjusted: float | None
    significant: bool
    note: str = ""


@dataclass(frozen=True)
class RtSummary:
    """Response times of one pattern (or ``"all"``) [ms]."""

    pattern: str
    n: int
    mean_ms: float | None
    sd_ms: float | None
    median_ms: float | None
    n_correct: int
    median_correct_ms: float | None


@dataclass(frozen=True)
class PaperMethod:
    """The statistics as the paper computed them, to compare with its numbers (not recommended).

    Attributes
    ----------
    anova : AnovaResult or None
        One-way between-subjects ANOVA over every subject-pattern rate.
    one_tailed : tuple of (a, b, p)
        Half the two-tailed paired t-test p, as a one-tailed test in the observed direction.
    """

    anova: AnovaResult | None
    one_tailed: tuple[tuple[str, str, float], ...]


@dataclass(frozen=True)
class StudyAnalysis:
    """Everything ``study analyze`` reports.

    Attributes
    ----------
    patterns : tuple of str
        The patterns presented, in report order (built-ins in the paper's order first).
    trials : int
    confusion : ConfusionMatrix
    subjects : tuple of SubjectRates
    pattern_rates : tuple of PatternRate
    group_mean_pct : float
        Correct answers over all trials.
    mean_of_subjects_pct : float
        Mean of the subjects' rates (equal to the above for balanced data).
    anova : AnovaResult or None
    anova_note : str
        Why the ANOVA was not computed, or who was left out.
    friedman : FriedmanResult or None
    friedman_note : str
    pairs : tuple of PairedTest
    correction : str
    alpha : float
    rt : tuple of RtSummary
        Per pattern, then ``"all"``.
    notes : tuple of str
        Everything unusual about the data (incomplete sessions, exclusions, pooled sessions).
    paper : PaperMethod or None
    """

    patterns: tuple[str, ...]
    trials: int
    confusion: ConfusionMatrix
    subjects: tuple[SubjectRates, ...]
    pattern_rates: tuple[PatternRate, ...]
    group_mean_pct: float
    mean_of_subjects_pct: float
    anova: AnovaResult | None
    anova_note: str
    friedman: FriedmanResult | None
    friedman_note: str
    pairs: tuple[PairedTest, ...]
    correction: str
    alpha: float
    rt: tuple[RtSummary, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)
    paper: PaperMethod | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (nan and inf become None)."""
        return _plain({
            "patterns": list(self.patterns), "trials": self.trials,
            "confusion": {"actual": list(self.confusion.actual), "responses": list(self.confusion.responses),
                          "counts": [list(r) for r in self.confusion.counts],
                          "percent": [list(r) for r in self.confusion.percent]},
            "subjects": [{"subject": s.subject, "sessions": list(s.sessions), "correct": s.correct,
                          "trials": s.trials, "rate_pct": s.rate_pct, "median_rt_ms": s.median_rt_ms,
                          "by_pattern": {p: {"correct": c, "trials": n, "rate_pct": 100.0 * c / n}
                                         for p, (c, n) in s.by_pattern.items()}} for s in self.subjects],
            "pattern_rates": [vars(r) for r in self.pattern_rates],
            "group_mean_pct": self.group_mean_pct, "mean_of_subjects_pct": self.mean_of_subjects_pct,
            "anova": None if self.anova is None else vars(self.anova), "anova_note": self.anova_note,
            "friedman": None if self.friedman is None else vars(self.friedman), "friedman_note": self.friedman_note,
            "paired_t_tests": {"correction": self.correction, "alpha": self.alpha,
                               "tests": [vars(t) for t in self.pairs]},
            "response_times": [vars(r) for r in self.rt],
            "notes": list(self.notes),
            "paper_method": None if self.paper is None else {
                "anova": None if self.paper.anova is None else vars(self.paper.anova),
                "one_tailed": [{"a": a, "b": b, "p": p} for a, b, p in self.paper.one_tailed]},
        })


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
