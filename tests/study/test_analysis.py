"""``study analyze``: the statistics against statsmodels/scipy run independently on the same
trials, the paper's Table 1 from a data set built to match it, and unbalanced or broken data."""

from __future__ import annotations

import csv
import itertools
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests

from swarmtouch import cli
from swarmtouch.study.analysis import analyze
from swarmtouch.study.report import markdown_report
from swarmtouch.study.trials import StudyDataError, Trial, load_trials

from tests.study import paper_data
from tests.study.paper_data import PATTERNS


@pytest.fixture
def paper_files(tmp_path):
    return paper_data.write_session_csvs(tmp_path / "paper")


@pytest.fixture
def paper_trials(paper_files):
    return load_trials(paper_files)


def trial_frame(trials) -> pd.DataFrame:
    return pd.DataFrame([{"subject": t.subject, "pattern": t.pattern, "correct": 100.0 * (t.pattern == t.response)}
                         for t in trials])


def rate_matrix(trials, patterns=PATTERNS) -> pd.DataFrame:
    """Subjects x patterns recognition rate, computed with pandas from the raw trials."""
    return trial_frame(trials).pivot_table(index="subject", columns="pattern", values="correct", aggfunc="mean")[list(patterns)]


def drop(trials, predicate):
    return [t for t in trials if not predicate(t)]


# ---------------------------------------------------------------------------------- Table 1


def test_constructed_data_reproduce_table_1_to_one_decimal(paper_trials):
    result = analyze(paper_trials)
    assert result.patterns == PATTERNS
    assert result.confusion.responses == PATTERNS
    for pattern, row in zip(result.confusion.actual, result.confusion.percent):
        assert [round(v, 1) for v in row] == [float(v) for v in paper_data.TABLE_1_PERCENT[pattern]], pattern


def test_report_prints_table_1_as_the_paper_does(paper_trials):
    report = markdown_report(analyze(paper_trials))
    assert "| EI | 3.3 | 3.3 | 0.0 | 8.3 | **66.7** | 18.3 | 60 |" in report
    assert "| CD | **98.3** | 0.0 | 0.0 | 0.0 | 1.7 | 0.0 | 60 |" in report
    assert "Group mean recognition **86.1 %**" in report and "range 78.3 to 96.7 %" in report


def test_constructed_data_match_the_papers_subject_and_group_means(paper_trials):
    result = analyze(paper_trials)
    rates = [s.rate_pct for s in result.subjects]
    assert round(min(rates), 1) == paper_data.PAPER["subject_min_pct"]
    assert round(max(rates), 1) == paper_data.PAPER["subject_max_pct"]
    assert round(result.group_mean_pct, 1) == paper_data.PAPER["group_mean_pct"]
    assert {r.pattern: round(r.pooled_pct, 1) for r in result.pattern_rates} == \
        {"CD": 98.3, "CI": 86.7, "CC": 85.0, "ED": 86.7, "EI": 66.7, "EC": 93.3}


def test_papers_anova_is_the_between_subjects_one_with_df_5_30(paper_trials):
    paper = analyze(paper_trials, paper_method=True).paper
    assert (paper.anova.df_num, paper.anova.df_den) == paper_data.PAPER["df"]
    assert round(paper.anova.f, 2) == paper_data.PAPER["f"] and round(paper.anova.p, 3) == paper_data.PAPER["p"]


def test_repeated_measures_anova_of_the_same_data_has_df_5_25(paper_trials):
    anova = analyze(paper_trials).anova
    assert (anova.df_num, anova.df_den) == (5, 25)
    assert anova.f == pytest.approx(3.264, abs=1e-3) and anova.p == pytest.approx(0.0210, abs=1e-4)


def test_papers_t_tests_are_one_tailed(paper_trials):
    result = analyze(paper_trials, paper_method=True)
    one_tailed = {(a, b): p for a, b, p in result.paper.one_tailed}
    for pair, p in paper_data.PAPER["pairs_p"].items():
        key = pair if pair in one_tailed else pair[::-1]
        printed_decimals = len(f"{p}".split(".")[1])
        assert round(one_tailed[key], printed_decimals) == p, pair
    others = [p for pair, p in one_tailed.items()
              if pair not in paper_data.PAPER["pairs_p"] and pair[::-1] not in paper_data.PAPER["pairs_p"]]
    assert len(others) == 11 and min(others) > 0.05


def test_cd_cc_p_of_the_paper_is_below_any_two_tailed_p_the_table_allows():
    # CD 59/60 and CC 51/60 correct: per-subject differences are whole trials summing to 8; the
    # most even split has the smallest spread, so the largest t and the smallest p.
    best = min(stats.ttest_rel(np.array(d) + 0.0, np.zeros(6)).pvalue
               for d in itertools.product(range(0, 4), repeat=6) if sum(d) == 8)
    assert best == pytest.approx(0.00146, abs=1e-5) and best > 0.0007


# ---------------------------------------------------------------------------------- independent statistics


def test_anova_matches_statsmodels_on_the_raw_trials(paper_trials):
    frame = trial_frame(paper_trials)
    expected = AnovaRM(frame, depvar="correct", subject="subject", within=["pattern"],
                       aggregate_func="mean").fit().anova_table.loc["pattern"]
    anova = analyze(paper_trials).anova
    assert anova.f == pytest.approx(expected["F Value"], rel=1e-12)
    assert anova.p == pytest.approx(expected["Pr > F"], rel=1e-12)
    assert (anova.df_num, anova.df_den) == (expected["Num DF"], expected["Den DF"])


@pytest.mark.parametrize("correction", ["holm", "bonferroni", "none"])
def test_paired_t_tests_match_scipy_and_statsmodels(paper_trials, correction):
    rates = rate_matrix(paper_trials)
    pairs = list(itertools.combinations(PATTERNS, 2))
    raw = [stats.ttest_rel(rates[a], rates[b]) for a, b in pairs]
    pvalues = [r.pvalue for r in raw]
    adjusted = pvalues if correction == "none" else multipletests(pvalues, alpha=0.05, method=correction)[1]
    tests = analyze(paper_trials, correction=correction).pairs
    assert [(t.a, t.b) for t in tests] == pairs
    for test, r, p_adj in zip(tests, raw, adjusted):
        assert test.t == pytest.approx(r.statistic, rel=1e-12) and test.p == pytest.approx(r.pvalue, rel=1e-12)
        assert test.p_adjusted == pytest.approx(p_adj, rel=1e-12)
        assert test.significant == (p_adj < 0.05) and test.n == 6 and test.df == 5


def test_holm_correction_leaves_only_cd_cc_significant_in_the_papers_data(paper_trials):
    significant = [(t.a, t.b) for t in analyze(paper_trials).pairs if t.significant]
    assert significant == [("CD", "CC")]


def test_friedman_and_pattern_means_match_scipy(paper_trials):
    rates = rate_matrix(paper_trials)
    result = analyze(paper_trials)
    expected = stats.friedmanchisquare(*(rates[p] for p in PATTERNS))
    assert result.friedman.chi2 == pytest.approx(expected.statistic) and result.friedman.p == pytest.approx(expected.pvalue)
    for r in result.pattern_rates:
        assert r.mean_pct == pytest.approx(rates[r.pattern].mean())
        assert r.sem_pct == pytest.approx(stats.sem(rates[r.pattern]))


def test_response_times_summarise_each_pattern(paper_trials):
    result = analyze(paper_trials)
    ei = next(r for r in result.rt if r.pattern == "EI")
    values = [t.rt_ms for t in paper_trials if t.pattern == "EI"]
    assert ei.n == 60 and ei.n_correct == 40
    assert ei.mean_ms == pytest.approx(np.mean(values)) and ei.sd_ms == pytest.approx(np.std(values, ddof=1))
    assert ei.median_correct_ms == pytest.approx(np.median([t.rt_ms for t in paper_trials
                                                            if t.pattern == "EI" and t.response == "EI"]))
    assert result.rt[-1].pattern == "all" and result.rt[-1].n == 360


# ---------------------------------------------------------------------------------- unbalanced and incomplete


def test_subject_missing_a_pattern_is_left_out_of_the_anova_with_a_message(paper_trials):
    trials = drop(paper_trials, lambda t: t.subject == "P3" and t.pattern == "CC")
    result = analyze(trials)
    assert "P3" not in result.anova.subjects and len(result.anova.subjects) == 5
    assert (result.anova.df_num, result.anova.df_den) == (5, 20)
    assert "left out (not every pattern): P3" in result.anova_note
    assert any(n.startswith("P3 has no trial of CC: left out of the ANOVA") for n in result.notes)
    complete = drop(trials, lambda t: t.subject == "P3")
    assert result.anova.f == pytest.approx(analyze(complete).anova.f)
    cc_pairs = [t for t in result.pairs if "CC" in (t.a, t.b)]
    assert all(t.n == 5 for t in cc_pairs) and all(t.n == 6 for t in result.pairs if t not in cc_pairs)


def test_incomplete_session_is_reported_and_its_rates_use_the_trials_it_has(paper_trials):
    trials = drop(paper_trials, lambda t: t.subject == "P2" and t.trial > 50)
    result = analyze(trials)
    p2 = next(s for s in result.subjects if s.subject == "P2")
    assert p2.trials == 50
    assert any(n.startswith("P2 has unequal trials per pattern") for n in result.notes)
    assert any("trials per pattern: every subject's rate counts the same" in n for n in result.notes)
    cd = [t for t in trials if t.subject == "P2" and t.pattern == "CD"]
    assert p2.by_pattern["CD"] == (sum(t.correct for t in cd), len(cd))


def test_sessions_of_one_subject_are_pooled_with_a_note(paper_trials):
    trials = [Trial(t.subject, "2" if t.trial > 30 else "1", t.trial, t.pattern, t.response, t.rt_ms, t.where)
              for t in paper_trials]
    result = analyze(trials)
    assert any(n == "P1: sessions 1, 2 are pooled into one set of rates" for n in result.notes)
    assert result.anova.f == pytest.approx(analyze(paper_trials).anova.f)


def test_perfect_recognition_gives_no_anova_and_says_why():
    trials = [Trial(f"S{s}", "1", k + 1, p, p, 800.0, "x") for s in range(3) for k, p in enumerate(["CD", "EI", "EC"] * 2)]
    result = analyze(trials)
    assert result.anova is None and "no error variance" in result.anova_note
    assert result.friedman is None
    assert all(t.p is None and t.note == "the same rate in every subject" for t in result.pairs)
    assert "Not available: not computed" in markdown_report(result)


def test_one_subject_gets_rates_but_no_group_statistics():
    trials = [Trial("S1", "1", k + 1, p, r, 700.0, "x") for k, (p, r) in
              enumerate([("CD", "CD"), ("EI", "EC"), ("EC", "EC"), ("CD", "CD"), ("EI", "EI"), ("EC", "EI")])]
    result = analyze(trials)
    assert result.subjects[0].rate_pct == pytest.approx(400 / 6)
    assert result.anova is None and "at least 2 subjects" in result.anova_note
    assert all(t.p is None and "needs 2" in t.note for t in result.pairs)


def test_answers_never_presented_get_their_own_column(paper_trials):
    trials = drop(paper_trials, lambda t: t.pattern == "EC")
    result = analyze(trials)
    assert result.patterns == ("CD", "CI", "CC", "ED", "EI")
    assert result.confusion.responses == ("CD", "CI", "CC", "ED", "EI", "EC")
    assert any("answers never presented as a pattern: EC" in n for n in result.notes)


def test_custom_patterns_follow_the_builtins_by_slot_then_name():
    ids = {"zig": 33, "new-EI": 34, "EI": 5, "EC": 6}
    trials = [Trial(s, "1", k + 1, p, p if (k + len(s)) % 3 else "EI", 500.0, "x", ids.get(p))
              for s in ("A", "BB") for k, p in enumerate(["new-EI", "EI", "zig", "EC", "typed", "new-EI", "zig", "EC"])]
    assert analyze(trials).patterns == ("EI", "EC", "zig", "new-EI", "typed")
    assert analyze(trials[::-1]).patterns == ("EI", "EC", "zig", "new-EI", "typed")


# ---------------------------------------------------------------------------------- files and the command


def write_rows(path, rows, header=("subject", "session", "trial", "pattern", "response", "correct", "rt_ms")):
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def test_a_file_named_twice_is_refused(paper_files):
    with pytest.raises(StudyDataError, match="repeats subject P1 session 1 trial 1 .*name each session's file once"):
        load_trials([paper_files[0], paper_files[0]])


def test_a_correct_flag_that_contradicts_the_answer_is_refused(tmp_path):
    path = write_rows(tmp_path / "s.csv", [["S1", "1", "1", "CD", "EI", "1", "800"]])
    with pytest.raises(StudyDataError, match=r"s.csv:2: correct = 1 but pattern CD and response EI"):
        load_trials([path])


def test_a_file_without_a_needed_column_names_it(tmp_path):
    path = write_rows(tmp_path / "s.csv", [["S1", "1", "1", "CD", "EI"]], header=("subject", "session", "trial",
                                                                                "pattern", "response"))
    with pytest.raises(StudyDataError, match="no column correct, rt_ms"):
        load_trials([path])


def test_a_directory_stands_for_its_csv_files(paper_files):
    assert len(load_trials([paper_files[0].parent])) == 360


def test_analyze_writes_the_report_plots_and_json(paper_files, tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.main(["study", "analyze", str(paper_files[0].parent), "--out", str(out), "--paper-method"]) == 0
    printed = capsys.readouterr().out
    report = (out / "report.md").read_text()
    assert printed.strip() == report.replace("![confusion matrix](confusion.png)\n\n", "") \
        .replace("![recognition per pattern](recognition.png)\n\n", "").strip()
    assert "**F(5, 25) = 3.26, p = 0.0210" in report and "Between-subjects ANOVA: F(5, 30) = 3.09, p = 0.0228" in report
    for name in ("confusion.png", "recognition.png"):
        import matplotlib.image

        image = matplotlib.image.imread(out / name)
        assert image.shape[0] > 300 and image.shape[1] > 300 and image[..., :3].std() > 0.05  # drawn, not blank
    results = json.loads((out / "results.json").read_text())
    assert results["anova"]["df_den"] == 25 and results["paper_method"]["anova"]["df_den"] == 30


def test_analyze_json_is_machine_readable(paper_files, capsys):
    assert cli.main(["study", "analyze", *map(str, paper_files), "--json", "--correction", "bonferroni"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert results["paired_t_tests"]["correction"] == "bonferroni"
    assert [round(v, 1) for v in results["confusion"]["percent"][4]] == [3.3, 3.3, 0.0, 8.3, 66.7, 18.3]
    assert len(results["subjects"]) == 6 and results["subjects"][0]["by_pattern"]["CD"]["trials"] == 10
    assert all(t["p"] is None or 0 <= t["p"] <= 1 for t in results["paired_t_tests"]["tests"])
    assert not any(isinstance(v, float) and math.isnan(v) for v in _leaves(results))


def _leaves(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _leaves(v)
    elif isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def test_analyze_reports_bad_data_and_exits_1(tmp_path, capsys):
    path = write_rows(tmp_path / "s.csv", [["S1", "1", "1", "CD", "CD", "1", "fast"]])
    assert cli.main(["study", "analyze", str(path)]) == 1
    assert "s.csv:2: rt_ms = 'fast': expected milliseconds" in capsys.readouterr().err


@pytest.mark.parametrize("options, message", [
    ({"alpha": 1.5}, r"^alpha: must be > 0 and < 1, got 1\.5 \(a significance level, e\.g\. 0\.05\)$"),
    ({"correction": "sidak"}, r"^correction: must be one of holm, bonferroni, none, got 'sidak'$"),
])
def test_bad_analysis_options_name_the_option_and_the_fix(paper_trials, options, message):
    with pytest.raises(ValueError, match=message):
        analyze(paper_trials, **options)
