"""A six-subject data set consistent with everything the paper reports about its user study.

Table 1 gives the group confusion matrix in percent of 60 trials per pattern (6 subjects x 10),
so every cell is a whole number of trials. The per-subject split is not published; the one
below was found by a search over splits and reproduces every other number the paper gives:

- per-subject means 78.3 .. 96.7 %, group mean 86.1 %;
- F(5, 30) = 3.09, p = 0.023: a one-way *between-subjects* ANOVA of these 36 rates gives
  exactly that (F = 3.094, p = 0.0228); the repeated-measures ANOVA the paper names gives
  F(5, 25) = 3.26, p = 0.021 on the same data;
- paired t-tests EI-EC p = 0.015, CD-CI p = 0.017, CD-CC p = 0.0007, CD-EI p = 0.019, every
  other pair p > 0.05, as *one-tailed* p-values (two-tailed they are twice that). CD-CC cannot
  be two-tailed on any split: CD has 59 of 60 and CC 51 of 60 correct, so the per-subject
  differences are whole trials summing to 8, most evenly (1, 1, 1, 1, 2, 2), which gives the
  largest t = 6.32 and the smallest two-tailed p = 0.0015 (one-tailed 0.0007).
"""

from __future__ import annotations

import csv
from pathlib import Path

from swarmtouch.study.design import trial_order
from swarmtouch.study.session import CSV_COLUMNS

PATTERNS = ("CD", "CI", "CC", "ED", "EI", "EC")

TABLE_1_PERCENT = {
    "CD": (98.3, 0, 0, 0, 1.7, 0),
    "CI": (3.3, 86.7, 8.3, 1.7, 0, 0),
    "CC": (10.0, 5.0, 85.0, 0, 0, 0),
    "ED": (1.7, 0, 0, 86.7, 0, 11.7),
    "EI": (3.3, 3.3, 0, 8.3, 66.7, 18.3),
    "EC": (0, 0, 0, 3.3, 3.3, 93.3),
}
"""The paper's Table 1: rows the pattern played, columns the answer, in the order of PATTERNS."""

TRIALS_PER_PATTERN = 10

CORRECT = (  # CORRECT[subject][pattern]: correct answers of 10, patterns in the order of PATTERNS
    (10, 9, 9, 9, 3, 7),
    (10, 9, 9, 10, 10, 10),
    (10, 9, 8, 7, 10, 10),
    (10, 10, 9, 10, 5, 9),
    (9, 8, 7, 9, 5, 10),
    (10, 7, 9, 7, 7, 10),
)

PAPER = {"subject_min_pct": 78.3, "subject_max_pct": 96.7, "group_mean_pct": 86.1, "f": 3.09, "df": (5, 30),
         "p": 0.023, "pairs_p": {("CD", "CI"): 0.017, ("CD", "CC"): 0.0007, ("CD", "EI"): 0.019, ("EI", "EC"): 0.015}}


def table1_counts() -> dict[str, list[int]]:
    """Table 1 as trials (of 60) per (pattern, answer)."""
    total = TRIALS_PER_PATTERN * len(CORRECT)
    return {p: [round(v * total / 100) for v in row] for p, row in TABLE_1_PERCENT.items()}


def answers() -> list[dict[str, list[str]]]:
    """Each subject's answers per pattern (``answers()[subject][pattern]``, 10 each).

    The wrong answers of each pattern are dealt out to the subjects in turn, so the group
    matrix is Table 1 exactly while each subject keeps its number of correct answers.
    """
    counts = table1_counts()
    out: list[dict[str, list[str]]] = [{} for _ in CORRECT]
    for j, pattern in enumerate(PATTERNS):
        wrong = [answer for answer, n in zip(PATTERNS, counts[pattern]) if answer != pattern for _ in range(n)]
        assert len(wrong) == sum(TRIALS_PER_PATTERN - row[j] for row in CORRECT)
        for s, row in enumerate(CORRECT):
            mine = [wrong.pop() for _ in range(TRIALS_PER_PATTERN - row[j])]
            out[s][pattern] = [pattern] * row[j] + mine
    return out


def write_session_csvs(directory: Path) -> list[Path]:
    """One session CSV per subject (``P1_1.csv`` ..), trials in a balanced random order."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for s, by_pattern in enumerate(answers()):
        subject = f"P{s + 1}"
        order = trial_order(PATTERNS, TRIALS_PER_PATTERN, seed=100 + s)
        taken = {p: 0 for p in PATTERNS}
        path = directory / f"{subject}_1.csv"
        with open(path, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(CSV_COLUMNS)
            for number, pattern in enumerate(order, start=1):
                response = by_pattern[pattern][taken[pattern]]
                taken[pattern] += 1
                rt_ms = 900.0 + 40.0 * PATTERNS.index(pattern) + 7.0 * s + (number % 5) * 11.0
                writer.writerow([subject, "1", number, pattern, response, int(pattern == response), f"{rt_ms:.1f}",
                                 f"2018-03-01T10:{number // 60:02d}:{number % 60:02d}", PATTERNS.index(response) + 1,
                                 PATTERNS.index(pattern) + 1, 1, "", 0])
        paths.append(path)
    return paths
