"""The study's statistics: confusion matrix, recognition rates, repeated-measures ANOVA, paired
t-tests, response times.

The unit of analysis is the subject (several sessions of one subject are pooled): each
subject's recognition rate of each pattern is one value, as in the paper. The statistics come
from statsmodels (:class:`~statsmodels.stats.anova.AnovaRM`,
:func:`~statsmodels.stats.multitest.multipletests`) and scipy (:func:`~scipy.stats.ttest_rel`,
:func:`~scipy.stats.friedmanchisquare`, :func:`~scipy.stats.f_oneway`); this module only arranges
the data, checks that a test is defined on it, and says so when it is not.

``paper_method=True`` adds the statistics as the paper's numbers were evidently computed: its
F(5, 30) = 3.09, p = 0.023 has the degrees of freedom and p of a one-way *between-subjects*
ANOVA over the 36 subject-pattern rates (a repeated-measures ANOVA of 6 subjects x 6 patterns
has df (5, 25)), and its CD-CC p = 0.0007 is below the smallest two-tailed paired t-test p that
any data consistent with Table 1 allow (0.0015), but is the one-tailed p of such data.
"""

from __future__ import annotations

import itertools
import math
import warnings
from typing import Sequence

import numpy as np

from swarmtouch.protocol import BUILTIN_PATTERNS
from swarmtouch.study.results import (
    ConfusionMatrix,
    SubjectRates,
    PatternRate,
    AnovaResult,
    FriedmanResult,
    PairedTest,
    RtSummary,
    PaperMethod,
    StudyAnalysis,
)
from swarmtouch.study.trials import Trial

CORRECTIONS = ("holm", "bonferroni", "none")
_TINY = 1e-9


def _scipy_stats():
    """scipy.stats, imported when a test is computed: every ``swarmtouch`` process imports this
    module for :data:`CORRECTIONS` (the CLI's choices), and scipy.stats alone took 1.5 s of
    the CLI's start (``python -X importtime``), paid by every demo, study and glove command."""
    from scipy import stats

    return stats


def pattern_order(trials: Sequence[Trial]) -> tuple[str, ...]:
    """The patterns presented: built-ins in the paper's order (CD, CI, CC, ED, EI, EC), then custom
    ones by the pattern id they were played as (their slot), then by name.

    The order does not depend on which trial or file comes first.
    """
    ids: dict[str, float] = {}
    for t in trials:
        known = ids.get(t.pattern, math.inf)
        ids[t.pattern] = min(known, math.inf if t.pattern_id is None else t.pattern_id)
    builtin = {p.name: p.id for p in BUILTIN_PATTERNS.values()}
    return tuple(sorted(ids, key=lambda name: (name not in builtin, builtin.get(name, ids[name]), name)))


# ---------------------------------------------------------------------------------- parts


def confusion_matrix(trials: Sequence[Trial], patterns: Sequence[str]) -> ConfusionMatrix:
    """Counts of every (pattern, response) pair; answers never presented get their own columns."""
    extra = [r for r in dict.fromkeys(t.response for t in trials) if r not in patterns]
    responses = (*patterns, *extra)
    index = {name: i for i, name in enumerate(responses)}
    counts = [[0] * len(responses) for _ in patterns]
    for t in trials:
        counts[index[t.pattern]][index[t.response]] += 1
    return ConfusionMatrix(tuple(patterns), responses, tuple(map(tuple, counts)))


def subject_rates(trials: Sequence[Trial], patterns: Sequence[str]) -> tuple[SubjectRates, ...]:
    """Every subject's correct answers, overall and per pattern, in order of first appearance."""
    out = []
    for subject in dict.fromkeys(t.subject for t in trials):
        mine = [t for t in trials if t.subject == subject]
        by_pattern = {}
        for p in patterns:
            given = [t for t in mine if t.pattern == p]
            if given:
                by_pattern[p] = (sum(t.correct for t in given), len(given))
        rts = [t.rt_ms for t in mine if t.rt_ms is not None]
        out.append(SubjectRates(subject, tuple(dict.fromkeys(t.session for t in mine)), sum(t.correct for t in mine),
                                len(mine), by_pattern, float(np.median(rts)) if rts else None))
    return tuple(out)


def balance_notes(subjects: Sequence[SubjectRates], patterns: Sequence[str]) -> list[str]:
    """What is unbalanced or incomplete, subject by subject."""
    notes = []
    for s in subjects:
        if len(s.sessions) > 1:
            notes.append(f"{s.subject}: sessions {', '.join(s.sessions)} are pooled into one set of rates")
        missing = [p for p in patterns if p not in s.by_pattern]
        if missing:
            notes.append(f"{s.subject} has no trial of {', '.join(missing)}: left out of the ANOVA and the Friedman "
                         f"test (they need every pattern from every subject) and of the t-tests with "
                         f"{'that pattern' if len(missing) == 1 else 'those patterns'}")
        counts = sorted({n for _, n in s.by_pattern.values()})
        if len(counts) > 1:
            per = ", ".join(f"{p} {n}" for p, (_, n) in s.by_pattern.items())
            notes.append(f"{s.subject} has unequal trials per pattern ({per}): an incomplete or unbalanced session; "
                         "its rates use the trials it has")
    per_subject = sorted({n for s in subjects for _, n in s.by_pattern.values()})
    if len(per_subject) > 1:
        notes.append(f"subjects have {per_subject[0]} to {per_subject[-1]} trials per pattern: every subject's rate "
                     "counts the same in the ANOVA and t-tests, whatever its number of trials")
    return notes


def _rate_matrix(subjects: Sequence[SubjectRates], patterns: Sequence[str]) -> np.ndarray:
    return np.array([[s.pattern_rate_pct(p) for p in patterns] for s in subjects], dtype=float)


def _interaction_ss(rates: np.ndarray) -> float:
    residual = rates - rates.mean(axis=1, keepdims=True) - rates.mean(axis=0, keepdims=True) + rates.mean()
    return float((residual ** 2).sum())


def repeated_measures_anova(subjects: Sequence[SubjectRates], patterns: Sequence[str]) -> tuple[AnovaResult | None, str]:
    """One-way repeated-measures ANOVA of rate over patterns (statsmodels AnovaRM).

    Returns the result (None when undefined) and a note: who was left out, or why it was not
    computed.
    """
    import pandas as pd
    from statsmodels.stats.anova import AnovaRM

    complete = [s for s in subjects if all(p in s.by_pattern for p in patterns)]
    left_out = [s.subject for s in subjects if s not in complete]
    note = f"left out (not every pattern): {', '.join(left_out)}" if left_out else ""
    if len(complete) < 2 or len(patterns) < 2:
        return None, _join(note, f"not computed: it needs at least 2 subjects with every pattern and 2 patterns "
                                 f"({len(complete)} subject(s) with every one of {len(patterns)} pattern(s))")
    rates = _rate_matrix(complete, patterns)
    if _interaction_ss(rates) < _TINY:
        return None, _join(note, "not computed: the rates leave no error variance (every subject's rates differ "
                                 "from the others' by the same amounts), so F is undefined")
    frame = pd.DataFrame([(s.subject, p, rates[i, j]) for i, s in enumerate(complete) for j, p in enumerate(patterns)],
                         columns=["subject", "pattern", "rate_pct"])
    table = AnovaRM(frame, depvar="rate_pct", subject="subject", within=["pattern"]).fit().anova_table
    row = table.loc["pattern"]
    f, df_num, df_den, p = (float(row[c]) for c in ("F Value", "Num DF", "Den DF", "Pr > F"))
    return AnovaResult("repeated-measures", f, df_num, df_den, p, _partial_eta_sq(f, df_num, df_den),
                       tuple(s.subject for s in complete)), note


def between_subjects_anova(subjects: Sequence[SubjectRates], patterns: Sequence[str]) -> AnovaResult | None:
    """One-way between-subjects ANOVA over the subject-pattern rates (scipy f_oneway): the paper's numbers."""
    complete = [s for s in subjects if all(p in s.by_pattern for p in patterns)]
    if len(complete) < 2 or len(patterns) < 2:
        return None
    rates = _rate_matrix(complete, patterns)
    if float(((rates - rates.mean(axis=0)) ** 2).sum()) < _TINY:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = _scipy_stats().f_oneway(*rates.T)
    df_num, df_den = len(patterns) - 1, rates.size - len(patterns)
    f = float(result.statistic)
    return AnovaResult("between-subjects", f, df_num, df_den, float(result.pvalue), _partial_eta_sq(f, df_num, df_den),
                       tuple(s.subject for s in complete))


def friedman_test(subjects: Sequence[SubjectRates], patterns: Sequence[str]) -> tuple[FriedmanResult | None, str]:
    """Friedman's test over the subjects with every pattern (scipy)."""
    complete = [s for s in subjects if all(p in s.by_pattern for p in patterns)]
    if len(patterns) < 3 or len(complete) < 2:
        return None, "not computed: it needs at least 3 patterns and 2 subjects with every pattern"
    rates = _rate_matrix(complete, patterns)
    if all(np.ptp(row) < _TINY for row in rates):
        return None, "not computed: every subject recognised every pattern equally often"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = _scipy_stats().friedmanchisquare(*rates.T)
    return FriedmanResult(float(result.statistic), len(patterns) - 1, float(result.pvalue),
                          tuple(s.subject for s in complete)), ""


def paired_t_tests(subjects: Sequence[SubjectRates], patterns: Sequence[str], correction: str = "holm",
                   alpha: float = 0.05) -> tuple[PairedTest, ...]:
    """Two-tailed paired t-tests of every pair of patterns (scipy ttest_rel), corrected for
    multiple comparisons with statsmodels' multipletests (Holm or Bonferroni) over the defined tests.
    """
    from statsmodels.stats.multitest import multipletests

    if correction not in CORRECTIONS:
        raise ValueError(f"correction: must be one of {', '.join(CORRECTIONS)}, got {correction!r}")
    raw = []
    for a, b in itertools.combinations(patterns, 2):
        both = [s for s in subjects if a in s.by_pattern and b in s.by_pattern]
        x = np.array([s.pattern_rate_pct(a) for s in both])
        y = np.array([s.pattern_rate_pct(b) for s in both])
        diff = x - y
        mean = float(diff.mean()) if len(both) else math.nan
        if len(both) < 2:
            raw.append((a, b, len(both), mean, None, None, f"{len(both)} subject(s) had both: needs 2"))
        elif np.ptp(diff) < _TINY:
            same = "the same rate in every subject" if abs(mean) < _TINY else \
                f"every subject differs by the same {mean:+.1f} points, so t is undefined"
            raw.append((a, b, len(both), mean, None, None, same))
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = _scipy_stats().ttest_rel(x, y)
            raw.append((a, b, len(both), mean, float(result.statistic), float(result.pvalue), ""))
    defined = [i for i, r in enumerate(raw) if r[5] is not None]
    adjusted: dict[int, float] = {}
    if defined:
        pvalues = [raw[i][5] for i in defined]
        if correction == "none":
            adjusted = dict(zip(defined, pvalues))
        else:
            adjusted = dict(zip(defined, (float(p) for p in multipletests(pvalues, alpha=alpha, method=correction)[1])))
    tests = []
    for i, (a, b, n, mean, t, p, note) in enumerate(raw):
        p_adj = adjusted.get(i)
        tests.append(PairedTest(a, b, n, mean, t, max(n - 1, 0), p, p_adj, p_adj is not None and p_adj < alpha, note))
    return tuple(tests)


def response_times(trials: Sequence[Trial], patterns: Sequence[str]) -> tuple[RtSummary, ...]:
    """Response-time summary per pattern, then over all trials."""

    def summary(name: str, chosen: Sequence[Trial]) -> RtSummary:
        rts = np.array([t.rt_ms for t in chosen if t.rt_ms is not None])
        right = np.array([t.rt_ms for t in chosen if t.rt_ms is not None and t.correct])
        return RtSummary(name, len(rts), float(rts.mean()) if len(rts) else None,
                         float(rts.std(ddof=1)) if len(rts) > 1 else None,
                         float(np.median(rts)) if len(rts) else None, len(right),
                         float(np.median(right)) if len(right) else None)

    return (*(summary(p, [t for t in trials if t.pattern == p]) for p in patterns), summary("all", trials))


def _partial_eta_sq(f: float, df_num: float, df_den: float) -> float:
    return f * df_num / (f * df_num + df_den)


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


# ---------------------------------------------------------------------------------- all of it


def analyze(trials: Sequence[Trial], *, correction: str = "holm", alpha: float = 0.05,
            paper_method: bool = False, notes: Sequence[str] = ()) -> StudyAnalysis:
    """Analyse answered trials (from :func:`swarmtouch.study.trials.load_trials`).

    Parameters
    ----------
    trials : sequence of Trial
    correction : {"holm", "bonferroni", "none"}
        For the paired t-tests.
    alpha : float
        Significance level of the t-tests after correction.
    paper_method : bool
        Also compute the paper's (between-subjects ANOVA, one-tailed t-tests) statistics.
    notes : sequence of str
        Notes from loading (files without trials), put first in the report's notes.

    Raises
    ------
    ValueError
        For no trials, an unknown correction or alpha outside (0, 1).
    """
    if not trials:
        raise ValueError("no trials to analyse")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha: must be > 0 and < 1, got {alpha!r} (a significance level, e.g. 0.05)")
    patterns = pattern_order(trials)
    confusion = confusion_matrix(trials, patterns)
    subjects = subject_rates(trials, patterns)
    notes = [*notes, *balance_notes(subjects, patterns)]
    never_presented = confusion.responses[len(patterns):]
    if never_presented:
        notes.append(f"answers never presented as a pattern: {', '.join(never_presented)} (their own columns in "
                     "the confusion matrix)")
    rates = []
    for p in patterns:
        given = [t for t in trials if t.pattern == p]
        per_subject = np.array([r for s in subjects if (r := s.pattern_rate_pct(p)) is not None])
        sem = float(per_subject.std(ddof=1) / math.sqrt(len(per_subject))) if len(per_subject) > 1 else math.nan
        correct = sum(t.correct for t in given)
        rates.append(PatternRate(p, correct, len(given), 100.0 * correct / len(given), float(per_subject.mean()), sem,
                                 len(per_subject)))
    anova, anova_note = repeated_measures_anova(subjects, patterns)
    friedman, friedman_note = friedman_test(subjects, patterns)
    pairs = paired_t_tests(subjects, patterns, correction, alpha)
    paper = None
    if paper_method:
        one_tailed = tuple((t.a, t.b, t.p / 2.0) for t in pairs if t.p is not None)
        paper = PaperMethod(between_subjects_anova(subjects, patterns), one_tailed)
    return StudyAnalysis(
        patterns=patterns, trials=len(trials), confusion=confusion, subjects=subjects, pattern_rates=tuple(rates),
        group_mean_pct=100.0 * sum(t.correct for t in trials) / len(trials),
        mean_of_subjects_pct=float(np.mean([s.rate_pct for s in subjects])),
        anova=anova, anova_note=anova_note, friedman=friedman, friedman_note=friedman_note, pairs=pairs,
        correction=correction, alpha=alpha, rt=response_times(trials, patterns), notes=tuple(notes), paper=paper)
