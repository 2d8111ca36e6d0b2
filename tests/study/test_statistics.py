"""Sphericity, Greenhouse-Geisser, effect sizes and intervals: each number against pingouin's and
statsmodels' own functions run on the same data, the paper's data set, and the APA paragraph and
LaTeX table written from them."""

from __future__ import annotations

import itertools
import math
import json
import re

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.proportion import proportion_confint

from tests.figure_files import pdf_vector_facts
from swarmtouch import cli
from swarmtouch.study.analysis import analyze
from swarmtouch.study.apa import p_value, results_paragraph, unit
from swarmtouch.study.report import latex_confusion, latex_escape, markdown_report
from swarmtouch.study.statistics import partial_eta_sq_ci, study_statistics
from swarmtouch.study.trials import Trial, load_trials

from tests.study import paper_data
from tests.study.paper_data import PATTERNS


@pytest.fixture(scope="module")
def paper_files(tmp_path_factory):
    return paper_data.write_session_csvs(tmp_path_factory.mktemp("paper"))


@pytest.fixture(scope="module")
def paper(paper_files):
    result = analyze(load_trials(paper_files))
    return result, study_statistics(result)


def rates_long(trials) -> pd.DataFrame:
    """Subject x pattern rates [%], long format, from the raw trials with pandas alone."""
    frame = pd.DataFrame([{"subject": t.subject, "pattern": t.pattern, "rate": 100.0 * (t.pattern == t.response)}
                          for t in trials])
    return frame.groupby(["subject", "pattern"], as_index=False)["rate"].mean()


@pytest.fixture(scope="module")
def long(paper_files):
    return rates_long(load_trials(paper_files))


# ---------------------------------------------------------------------------------- ANOVA


def test_anova_equals_pingouin_and_statsmodels_on_the_raw_rates(paper, long):
    _, s = paper
    a = s.anova
    table = pg.rm_anova(long, dv="rate", within="pattern", subject="subject", correction=True, detailed=False,
                        effsize="np2").iloc[0]
    statsmodels_row = AnovaRM(long, depvar="rate", subject="subject", within=["pattern"]).fit().anova_table.loc["pattern"]
    assert a.f == pytest.approx(table["F"], rel=1e-12) == pytest.approx(statsmodels_row["F Value"], rel=1e-12)
    assert a.p == pytest.approx(statsmodels_row["Pr > F"], rel=1e-12)
    assert (a.df_num, a.df_den) == (5, 25) == (table["ddof1"], table["ddof2"])
    assert a.epsilon_gg == pytest.approx(table["eps"], rel=1e-12)
    assert a.p_gg == pytest.approx(table["p_GG_corr"], rel=1e-12)
    assert a.eta_sq_partial == pytest.approx(table["np2"], rel=1e-12)
    # generalised eta squared of a one-way within design: SS_effect / SS_total (Olejnik & Algina 2003)
    ng2 = pg.rm_anova(long, dv="rate", within="pattern", subject="subject", effsize="ng2").iloc[0]["ng2"]
    assert a.eta_sq_generalised == pytest.approx(ng2, rel=1e-12)
    wide = long.pivot(index="subject", columns="pattern", values="rate")
    ss_total = float(((wide - wide.values.mean()) ** 2).values.sum())
    ss_effect = 6 * float(((wide.mean(axis=0) - wide.values.mean()) ** 2).sum())
    assert a.eta_sq_generalised == pytest.approx(ss_effect / ss_total, rel=1e-12)


def test_the_papers_data_still_give_the_papers_numbers(paper, paper_files):
    result, s = paper
    assert (round(s.anova.f, 2), round(s.anova.p, 3)) == (3.26, 0.021)  # RM ANOVA of the Table 1 data set
    assert round(result.group_mean_pct, 1) == paper_data.PAPER["group_mean_pct"]
    assert [(p.a, p.b) for p in s.pairs if p.significant] == [("CD", "CC")]
    paper_method = analyze(load_trials(paper_files), paper_method=True).paper
    assert (round(paper_method.anova.f, 2), round(paper_method.anova.p, 3)) == (paper_data.PAPER["f"],
                                                                               paper_data.PAPER["p"])


def test_mauchly_equals_pingouin_and_its_definition(paper, long):
    _, s = paper
    sph = s.anova.sphericity
    expected = pg.sphericity(long, dv="rate", within="pattern", subject="subject")
    assert (sph.w, sph.chi2, sph.df, sph.p) == pytest.approx((expected.W, expected.chi2, expected.dof, expected.pval),
                                                              rel=1e-12)
    # Mauchly's W from its definition: the orthonormal contrasts' covariance, det / (trace / (k-1))^(k-1)
    wide = long.pivot(index="subject", columns="pattern", values="rate").to_numpy()
    k = wide.shape[1]
    helmert = np.linalg.qr(np.column_stack([np.ones(k), np.eye(k)[:, :-1]]))[0][:, 1:]
    covariance = np.cov(wide @ helmert, rowvar=False)
    w = np.linalg.det(covariance) / (np.trace(covariance) / (k - 1)) ** (k - 1)
    assert sph.w == pytest.approx(w, rel=1e-9)
    assert sph.holds is True and sph.df == 14


def test_greenhouse_geisser_epsilon_from_its_definition(paper, long):
    _, s = paper
    wide = long.pivot(index="subject", columns="pattern", values="rate").to_numpy()
    k = wide.shape[1]
    centre = np.eye(k) - 1.0 / k
    s_dc = centre @ np.cov(wide, rowvar=False) @ centre
    epsilon = np.trace(s_dc) ** 2 / ((k - 1) * np.sum(s_dc ** 2))
    assert s.anova.epsilon_gg == pytest.approx(epsilon, rel=1e-9)
    assert s.anova.p_gg == pytest.approx(stats.f.sf(s.anova.f, 5 * epsilon, 25 * epsilon), rel=1e-9)
    assert 1 / (k - 1) <= s.anova.epsilon_gg <= 1


def test_partial_eta_squared_ci_inverts_the_noncentral_f(paper):
    _, s = paper
    a = s.anova
    low, high = a.eta_sq_partial_ci
    assert low < a.eta_sq_partial < high
    lam = [e / (1 - e) * (a.df_num + a.df_den + 1) for e in (low, high)]  # back to noncentrality
    assert stats.ncf.cdf(a.f, a.df_num, a.df_den, lam[0]) == pytest.approx(0.95, abs=1e-6)
    assert stats.ncf.cdf(a.f, a.df_num, a.df_den, lam[1]) == pytest.approx(0.05, abs=1e-6)
    # p = .021 < .05, so the 90 % interval excludes 0; an F below its critical value gives a lower bound of 0
    assert low > 0
    assert partial_eta_sq_ci(1.0, 5, 25)[0] == 0.0


# ---------------------------------------------------------------------------------- pairs


def test_pairwise_effect_sizes_and_corrected_p_equal_pingouin(paper, long):
    _, s = paper
    table = pg.pairwise_tests(long, dv="rate", within="pattern", subject="subject", padjust="holm", effsize="hedges")
    by_pair = {frozenset((r.A, r.B)): r for r in table.itertuples()}
    assert len(s.pairs) == len(by_pair) == 15
    wide = long.pivot(index="subject", columns="pattern", values="rate")
    for pair in s.pairs:
        row = by_pair[frozenset((pair.a, pair.b))]
        sign = 1.0 if (row.A, row.B) == (pair.a, pair.b) else -1.0
        assert pair.t == pytest.approx(sign * row.T, rel=1e-9)
        assert pair.p == pytest.approx(row.p_unc, rel=1e-9)
        assert pair.p_adjusted == pytest.approx(row.p_corr, rel=1e-9)  # statsmodels' Holm = pingouin's Holm
        assert pair.hedges_g == pytest.approx(sign * row.hedges, rel=1e-9)
        x, y = wide[pair.a].to_numpy(), wide[pair.b].to_numpy()
        ci = pg.compute_esci(pair.hedges_g, 6, 6, paired=True, eftype="cohen", confidence=0.95, decimals=12)
        assert pair.hedges_g_ci == pytest.approx(tuple(ci), rel=1e-9)
        assert pair.hedges_g_ci[0] < pair.hedges_g < pair.hedges_g_ci[1]
        expected = pg.ttest(x, y, paired=True).iloc[0]
        ci_column = next(c for c in expected.index if str(c).upper().startswith("CI"))
        assert pair.diff_ci_pct == pytest.approx(tuple(expected[ci_column]), abs=0.006)  # pingouin rounds to .01
        d = x - y
        half = stats.t.ppf(0.975, 5) * d.std(ddof=1) / np.sqrt(6)
        assert pair.diff_ci_pct == pytest.approx((d.mean() - half, d.mean() + half), rel=1e-9)


@pytest.mark.parametrize("correction, padjust", [("bonferroni", "bonf"), ("none", "none")])
def test_other_corrections_equal_pingouins(paper_files, long, correction, padjust):
    s = study_statistics(analyze(load_trials(paper_files), correction=correction))
    table = pg.pairwise_tests(long, dv="rate", within="pattern", subject="subject", padjust=padjust)
    column = "p_corr" if padjust != "none" else "p_unc"
    by_pair = {frozenset((r.A, r.B)): getattr(r, column) for r in table.itertuples()}
    for pair in s.pairs:
        assert pair.p_adjusted == pytest.approx(by_pair[frozenset((pair.a, pair.b))], rel=1e-9)


# ---------------------------------------------------------------------------------- rates


def test_wilson_intervals_equal_statsmodels_and_the_formula(paper):
    result, s = paper
    for rate, w in zip(result.pattern_rates, s.rates):
        low, high = proportion_confint(rate.correct, rate.trials, alpha=0.05, method="wilson")
        assert (w.ci_low_pct, w.ci_high_pct) == pytest.approx((100 * low, 100 * high), rel=1e-12)
        n, phat, z = rate.trials, rate.correct / rate.trials, stats.norm.ppf(0.975)
        centre = (phat + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * np.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n))
        assert w.ci_low_pct == pytest.approx(100 * (centre - half), rel=1e-9)
        assert w.ci_low_pct < w.pct < w.ci_high_pct or w.pct == 100.0
    ei = next(w for w in s.rates if w.pattern == "EI")
    assert (round(ei.pct, 1), round(ei.ci_low_pct, 1), round(ei.ci_high_pct, 1)) == (66.7, 54.1, 77.3)


# ---------------------------------------------------------------------------------- edge cases


def test_two_patterns_have_no_mauchly_test_and_epsilon_one(paper_files):
    trials = [t for t in load_trials(paper_files) if t.pattern in ("CD", "EI") and t.response in ("CD", "EI")]
    s = study_statistics(analyze(trials))
    assert s.anova.sphericity is None and "holds by definition" in s.anova.sphericity_note
    assert s.anova.epsilon_gg == pytest.approx(1.0) and s.anova.p_gg == pytest.approx(s.anova.p)


def test_fewer_subjects_than_patterns_skip_mauchly_and_say_why(paper_files):
    trials = [t for t in load_trials(paper_files) if t.subject in ("P1", "P2", "P3", "P4")]
    s = study_statistics(analyze(trials))
    assert s.anova.sphericity is None and "needs more subjects" in s.anova.sphericity_note
    assert "Mauchly's test was not computed" in results_paragraph(analyze(trials), s)


def test_no_anova_and_undefined_pairs_give_none_not_nan():
    trials = [Trial(f"S{s}", "1", i, p, p, 900.0, "x") for s in range(3) for i, p in enumerate(PATTERNS * 2)]
    result = analyze(trials)
    s = study_statistics(result)
    assert s.anova is None and all(p.hedges_g is None and p.diff_ci_pct is None for p in s.pairs)
    assert "was not computed" in results_paragraph(result, s)
    text = json.dumps(s.to_dict())
    assert "NaN" not in text and "Infinity" not in text


# ---------------------------------------------------------------------------------- APA and LaTeX


def test_apa_number_style():
    assert [unit(0.394), unit(0.0414, 3), unit(-0.2), unit(1.87)] == [".39", ".041", "-.20", "1.87"]
    assert [p_value(0.021), p_value(0.0004), p_value(0.0999)] == ["p = .021", "p < .001", "p = .100"]


def test_apa_paragraph_is_written_from_the_numbers(paper):
    result, s = paper
    text = results_paragraph(result, s)
    a = s.anova
    assert f"F(5, 25) = {a.f:.2f}, p = .021" in text and "F(5, 25) = 3.26" in text
    assert f"ηp² = {unit(a.eta_sq_partial)}, 90% CI [{unit(a.eta_sq_partial_ci[0])}, {unit(a.eta_sq_partial_ci[1])}]" \
        in text
    assert f"ηG² = {unit(a.eta_sq_generalised)}" in text and f"ε = {unit(a.epsilon_gg)}" in text
    assert f"χ²(14) = {a.sphericity.chi2:.2f}, p = {unit(a.sphericity.p, 3)}" in text
    cd_cc = next(p for p in s.pairs if (p.a, p.b) == ("CD", "CC"))
    assert (f"CD (M = 98.3 %) vs CC (M = 85.0 %), t(5) = 6.32, p_Holm = {unit(cd_cc.p_adjusted, 3)}, "
            f"g = {cd_cc.hedges_g:.2f}, 95% CI [{cd_cc.hedges_g_ci[0]:.2f}, {cd_cc.hedges_g_ci[1]:.2f}]") in text
    assert "Of the 15 pairwise comparisons" in text and "one was significant" in text
    assert "lowest for EI (66.7 %, [54.1, 77.3])" in text
    assert not re.search(r"\b0\.\d", text.split("Mauchly")[0].replace("9.0", ""))  # no leading zeros on p, η², ε


def test_apa_paragraph_reports_the_corrected_test_when_sphericity_fails(paper):
    from dataclasses import replace

    result, s = paper
    failed = replace(s, anova=replace(s.anova, sphericity=replace(s.anova.sphericity, p=0.01, holds=False)))
    text = results_paragraph(result, failed)
    a = s.anova
    assert f"F({a.df_num_gg:.2f}, {a.df_den_gg:.2f}) = 3.26, p = {unit(a.p_gg, 3)}, Greenhouse-Geisser corrected" in text
    assert "did not differ significantly" in text and "indicated a violation of sphericity" in text


def test_latex_table_holds_table_1(paper):
    result, _ = paper
    tex = latex_confusion(result)
    assert tex.count("\\begin{tabular}{lrrrrrrr}") == 1 and "\\toprule" in tex and "\\bottomrule" in tex
    assert "EI & 3.3 & 3.3 & 0.0 & 8.3 & \\textbf{66.7} & 18.3 & 60 \\\\" in tex
    assert "Pattern & CD & CI & CC & ED & EI & EC & $n$ \\\\" in tex
    rows = [line for line in tex.splitlines() if line.endswith("\\\\") and line.split(" & ")[0] in PATTERNS]
    assert len(rows) == 6 and all(line.count("&") == 7 for line in rows)
    assert tex.count("{") == tex.count("}")
    assert latex_escape("EI_stronger & 50%") == "EI\\_stronger \\& 50\\%"


def test_analyze_writes_latex_vector_figures_and_the_statistics(paper_files, tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.main(["study", "analyze", str(paper_files[0].parent), "--out", str(out), "--latex", "--format",
                     "pdf,svg,png", "--style", "paper", "--dpi", "150"]) == 0
    capsys.readouterr()
    assert (out / "confusion.tex").read_text() == latex_confusion(analyze(load_trials(paper_files)))
    for stem in ("confusion", "recognition"):
        facts = pdf_vector_facts(out / f"{stem}.pdf")
        assert facts["images"] == [], f"{stem}.pdf has raster images {facts['images']}"
        assert facts["size_pt"][0] == pytest.approx(3.5 * 72, abs=0.5)
        assert (out / f"{stem}.svg").stat().st_size > 5000
        import matplotlib.image

        assert matplotlib.image.imread(out / f"{stem}.png").shape[1] == round(3.5 * 150)
    report = (out / "report.md").read_text()
    assert "## Results" in report and "Mauchly's test of sphericity: W = 0.0025" in report
    assert "| EI | 40/60 | 66.7 | [54.1, 77.3] |" in report
    results = json.loads((out / "results.json").read_text())
    assert results["statistics"]["anova"]["epsilon_gg"] == pytest.approx(0.3466, abs=1e-4)
    assert results["statistics"]["rate_ci_method"] == "wilson"
    assert cli.main(["study", "analyze", str(paper_files[0].parent), "--latex"]) == 0
    assert capsys.readouterr().out.startswith("% Generated by swarmtouch study analyze")
    assert cli.main(["study", "analyze", str(paper_files[0].parent), "--format", "gif"]) == 2
    assert "format gif: use one or more of png, pdf, svg" in capsys.readouterr().err


def test_markdown_without_statistics_is_unchanged(paper):
    result, s = paper
    assert "## Results" not in markdown_report(result) and "## Results" in markdown_report(result, statistics=s)


def test_every_pair_is_once_in_the_report(paper):
    result, s = paper
    report = markdown_report(result, statistics=s)
    for a, b in itertools.combinations(PATTERNS, 2):
        assert report.count(f"| {a} - {b} |") == 1


def test_two_subjects_of_six_patterns_give_epsilon_without_mauchly(paper_files):
    trials = [t for t in load_trials(paper_files) if t.subject in ("P1", "P2")]
    result = analyze(trials)
    s = study_statistics(result)
    assert s.anova.sphericity is None and "needs more subjects" in s.anova.sphericity_note
    assert s.anova.epsilon_gg == pytest.approx(1 / 5)  # two subjects: a rank-1 covariance, the lower bound
    assert s.anova.p_gg == pytest.approx(stats.f.sf(s.anova.f, 1.0, 1.0))  # df (5, 5) x epsilon 1/5


def test_the_sums_of_squares_fallback_equals_pingouin(long):
    from swarmtouch.study.statistics import _sums_of_squares

    table = pg.rm_anova(long, dv="rate", within="pattern", subject="subject", detailed=True, effsize="ng2")
    ss_effect, ss_error, ng2 = _sums_of_squares(long.rename(columns={"rate": "rate_pct"}))
    assert (ss_effect, ss_error, ng2) == pytest.approx((table.iloc[0]["SS"], table.iloc[1]["SS"], table.iloc[0]["ng2"]),
                                                       rel=1e-12)


def test_two_subjects_of_three_patterns_where_pingouins_mauchly_divides_by_zero(paper_files):
    keep = ("CD", "EI", "EC")
    trials = [t for t in load_trials(paper_files) if t.subject in ("P1", "P5") and t.pattern in keep
              and t.response in keep]
    with pytest.raises(ZeroDivisionError):  # the pingouin limit the fallback is for
        pg.rm_anova(rates_long(trials), dv="rate", within="pattern", subject="subject")
    s = study_statistics(analyze(trials))
    assert s.anova.sphericity is None and 0 <= s.anova.eta_sq_generalised <= s.anova.eta_sq_partial <= 1
