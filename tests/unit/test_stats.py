"""The ANOVA of the critical c (hoexp.analysis.stats) against the textbook formulas, written here
with numpy/scipy: SS_conditions, SS_error, F, the Greenhouse–Geisser ε from the double-centred
covariance, the corrected df and p, Mauchly's W; and the cases a small study meets (a singular
covariance, an infinite critical c, a subject missing a condition)."""

from __future__ import annotations

import json

import numpy as np
import pingouin  # noqa: F401  (in the lock with the 'stats' part: missing is a failure, not a skip)
import pytest
from scipy import stats as sps

from hoexp.analysis.stats import rm_anova_critical_c, sentence
from hoexp.reports.stats_report import stats_lines, write_stats

# 8 subjects x 4 conditions: a condition effect, a subject effect and a much larger spread in C3
# than elsewhere (sphericity violated), fixed numbers so that the test reads as a known data set.
KNOWN = np.array(
    [
        [4.1, 5.0, 9.2, 20.5],
        [3.2, 4.1, 7.7, 9.8],
        [5.0, 6.3, 10.1, 31.0],
        [2.9, 3.8, 6.9, 7.1],
        [4.4, 5.1, 8.8, 24.6],
        [3.7, 4.9, 8.1, 12.2],
        [4.8, 5.5, 9.9, 28.3],
        [3.1, 4.4, 7.2, 8.9],
    ]
)
CONDITIONS = ["C0", "C1", "C2", "C3"]


def rows_of(table, conditions=CONDITIONS):
    return [
        dict(subject=f"S{i + 1}", condition=c, critical_c=float(v))
        for i, row in enumerate(table)
        for c, v in zip(conditions, row)
    ]


def textbook(y):
    """F, df, ε_GG, corrected p and Mauchly's W of a one-way repeated-measures design, by hand."""
    n, k = y.shape
    grand = y.mean()
    ss_cond = n * np.sum((y.mean(axis=0) - grand) ** 2)
    ss_subj = k * np.sum((y.mean(axis=1) - grand) ** 2)
    ss_total = np.sum((y - grand) ** 2)
    ss_error = ss_total - ss_cond - ss_subj
    df1, df2 = k - 1, (k - 1) * (n - 1)
    f = (ss_cond / df1) / (ss_error / df2)
    s = np.cov(y, rowvar=False)
    dc = s - s.mean(axis=0, keepdims=True) - s.mean(axis=1, keepdims=True) + s.mean()  # double-centred
    eps = np.trace(dc) ** 2 / ((k - 1) * np.trace(dc @ dc))
    p_gg = sps.f.sf(f, eps * df1, eps * df2)
    # Mauchly: orthonormal contrasts (the eigenvectors of the centring matrix with eigenvalue 1)
    w, v = np.linalg.eigh(np.eye(k) - np.ones((k, k)) / k)
    c = v[:, w > 0.5]
    m = c.T @ s @ c
    d = k - 1
    mauchly_w = np.linalg.det(m) / (np.trace(m) / d) ** d
    with np.errstate(divide="ignore", invalid="ignore"):  # W <= 0 for a singular covariance
        chi2 = -(n - 1 - (2 * d**2 + d + 2) / (6 * d)) * np.log(mauchly_w)
    return dict(
        ss_cond=ss_cond,
        ss_error=ss_error,
        F=f,
        df1=df1,
        df2=df2,
        p_unc=sps.f.sf(f, df1, df2),
        eps=eps,
        p_gg=p_gg,
        W=mauchly_w,
        chi2=chi2,
        p_mauchly=sps.chi2.sf(chi2, d * (d + 1) / 2 - 1),
        np2=ss_cond / (ss_cond + ss_error),
    )


def test_anova_matches_the_textbook_formulas():
    res = rm_anova_critical_c(rows_of(KNOWN))
    ref = textbook(KNOWN)
    a = res["anova"]
    assert res["status"] == "ok" and res["n_subjects"] == 8 and res["k"] == 4
    assert a["ss_effect"] == pytest.approx(ref["ss_cond"], rel=1e-10)
    assert a["ss_error"] == pytest.approx(ref["ss_error"], rel=1e-10)
    assert a["F"] == pytest.approx(ref["F"], rel=1e-10)
    assert (a["df1"], a["df2"]) == (ref["df1"], ref["df2"])
    assert a["p_unc"] == pytest.approx(ref["p_unc"], rel=1e-8)
    assert a["eps_gg"] == pytest.approx(ref["eps"], rel=1e-10)
    assert a["df1_gg"] == pytest.approx(ref["eps"] * ref["df1"], rel=1e-10)
    assert a["df2_gg"] == pytest.approx(ref["eps"] * ref["df2"], rel=1e-10)
    assert a["p_gg"] == pytest.approx(ref["p_gg"], rel=1e-8)
    assert a["np2"] == pytest.approx(ref["np2"], rel=1e-10)
    mau = res["mauchly"]
    assert mau["computed"] and mau["W"] == pytest.approx(ref["W"], rel=1e-8)
    assert mau["chi2"] == pytest.approx(ref["chi2"], rel=1e-8)
    # pingouin adds R's second-order term to the chi-square p; the first-order p is close
    assert mau["p"] == pytest.approx(ref["p_mauchly"], abs=0.02)
    # this data set violates sphericity: the reported df and p are the corrected ones
    assert mau["sphericity"] is False and res["correction"] == "greenhouse-geisser"
    assert (res["df1"], res["df2"], res["p"]) == pytest.approx((a["df1_gg"], a["df2_gg"], a["p_gg"]))
    assert res["sentence"] == sentence(a["df1_gg"], a["df2_gg"], a["F"], a["p_gg"], a["eps_gg"])
    assert res["sentence"].startswith(f"F({ref['eps'] * 3:.1f}, {ref['eps'] * 21:.1f}) = {ref['F']:.2f}, p ")


def test_residual_normality_and_posthoc():
    res = rm_anova_critical_c(rows_of(KNOWN))
    y = KNOWN
    resid = (y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()).ravel()
    assert res["normality"]["shapiro_W"] == pytest.approx(sps.shapiro(resid)[0], rel=1e-10)
    # Lilliefors: the Kolmogorov-Smirnov D of the residuals standardised with their own mean and SD
    z = (resid - resid.mean()) / resid.std(ddof=1)
    assert res["normality"]["ks_D"] == pytest.approx(sps.kstest(z, "norm").statistic, rel=1e-10)
    assert 0 < res["normality"]["ks_p"] <= 1
    pairs = {(r["a"], r["b"]): r for r in res["posthoc"]}
    assert len(pairs) == 6
    r = pairs[("C0", "C1")]
    t = sps.ttest_rel(y[:, 0], y[:, 1])
    assert r["t"] == pytest.approx(t.statistic, rel=1e-8) and r["p_unc"] == pytest.approx(t.pvalue, rel=1e-8)
    # Holm: the smallest p times 6, the others step down, never below the one before
    keys = list(pairs)
    p = np.array([pairs[k]["p_unc"] for k in keys])
    order = np.argsort(p)
    holm = np.minimum(1, np.maximum.accumulate((len(p) - np.arange(len(p))) * p[order]))
    assert [pairs[keys[i]]["p_holm"] for i in order] == pytest.approx(holm)


def test_the_papers_sentence():
    assert sentence(2.0, 8.0, 15.77, 0.004, 0.50) == "F(2.0, 8.0) = 15.77, p = 0.004, ε = 0.50"
    assert sentence(4, 16, 30.0, 1e-6, 1.0) == "F(4.0, 16.0) = 30.00, p < 0.001, ε = 1.00"


def test_too_few_subjects_for_mauchly_is_said_not_failed():
    rng = np.random.default_rng(3)
    table = rng.normal(10, 2, (3, 5)) + np.arange(5) * 3  # 3 subjects, 5 conditions: rank 2 < 4
    res = rm_anova_critical_c(rows_of(table, ["C0", "C1", "C2", "C3", "P0"]))
    assert res["status"] == "ok"
    assert res["mauchly"]["computed"] is False and "not possible" in res["mauchly"]["note"]
    assert res["correction"] == "greenhouse-geisser" and "could not be computed" in res["correction_why"]
    ref = textbook(table)
    assert res["anova"]["F"] == pytest.approx(ref["F"], rel=1e-10)
    assert res["anova"]["eps_gg"] == pytest.approx(ref["eps"], rel=1e-8)
    assert res["p"] == pytest.approx(ref["p_gg"], rel=1e-8)
    json.dumps(res, allow_nan=False)  # JSON-safe: no NaN or inf


def test_infinite_critical_c_is_capped_and_incomplete_subjects_left_out():
    rows = rows_of(KNOWN)
    rows[3]["critical_c"] = "inf"  # S1, C3
    rows = [r for r in rows if not (r["subject"] == "S8" and r["condition"] == "C2")]
    res = rm_anova_critical_c(rows, cap=60.0)
    assert res["capped"] == [dict(subject="S1", condition="C3")]
    assert res["left_out"] == ["S8"] and res["n_subjects"] == 7
    assert res["data"]["S1"]["C3"] == 60.0


def test_nothing_to_test():
    res = rm_anova_critical_c(rows_of(KNOWN[:1]))
    assert res["status"] == "not computed" and "at least 2" in res["reason"]


def test_stats_files_and_lines(tmp_path):
    groups = [dict(plan_name="roggenkamper2016_yaw", **r) for r in rows_of(KNOWN)]
    data = write_stats(tmp_path, groups)
    on_disk = json.loads((tmp_path / "stats.json").read_text(encoding="utf-8"))
    assert on_disk["analyses"][0]["sentence"] == data["analyses"][0]["sentence"]
    assert on_disk["analyses"][0]["plan"] == "roggenkamper2016_yaw"
    lines = (tmp_path / "posthoc.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("plan,a,b,t") and len(lines) == 7
    text = "\n".join(stats_lines(data))
    assert data["analyses"][0]["sentence"] in text and "Greenhouse-Geisser" in text
    one = write_stats(tmp_path, groups[:4])  # one subject: said, not computed
    assert one["analyses"][0]["status"] == "not computed"
