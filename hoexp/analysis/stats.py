"""Statistics of the critical c over conditions (paper Sec. IV.A, Fig. 8b and its footnote).

One-way repeated-measures ANOVA of each subject's critical c over the conditions, with
Mauchly's test of sphericity, the Greenhouse–Geisser ε and the corrected degrees of freedom and
p, a normality check of the model's residuals (Shapiro–Wilk; Kolmogorov–Smirnov with estimated
mean and variance, i.e. Lilliefors, as the paper's footnote), pairwise paired t-tests with
Holm's correction and effect sizes. The numbers come from pingouin (extra ``stats``:
``rm_anova(correction=True)``, ``sphericity``, ``epsilon``, ``pairwise_tests``), not from
formulas written here; the unit test checks them against the textbook formulas.

:func:`rm_anova_critical_c` takes one ``{subject, condition, critical_c}`` dict per subject and
condition and returns a JSON-ready dict (see its docstring); pandas and pingouin are imported
inside it.

Rules, written out because a reader of ``stats.json`` needs them:

* A critical c of ``inf`` (an output response is selected at every c) enters as ``cap`` (the
  top of the stored c sweep, where Fig. 8b draws it); each such cell is listed.
* A subject without a value in every condition is left out (complete cases), and named.
* Mauchly's test needs a non-singular covariance of the k − 1 contrasts, i.e. at least k
  subjects; with fewer (or a singular matrix) the result says so instead of failing, and the
  Greenhouse–Geisser correction is applied (the conservative choice).
* The paper's sentence uses the Greenhouse–Geisser corrected df and p when Mauchly's test
  rejects sphericity (p < ``alpha``) or cannot be computed, else the uncorrected ones; ε is
  always given.
"""

from __future__ import annotations

import math

__all__ = ["rm_anova_critical_c", "sentence", "format_p"]


def format_p(p: float) -> str:
    """``p = 0.004``, ``p < 0.001``; ``p = nan`` if undefined."""
    if p is None or not math.isfinite(p):
        return "p = nan"
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def sentence(df1: float, df2: float, f: float, p: float, eps: float) -> str:
    """The paper's way: ``F(2.0, 8.0) = 15.77, p = 0.004, ε = 0.50``."""
    return f"F({df1:.1f}, {df2:.1f}) = {f:.2f}, {format_p(p)}, ε = {eps:.2f}"


def _num(v):
    """A JSON-safe float (NaN and inf become None)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _wide(values: list[dict], cap: float):
    """The subject x condition table (pandas), the capped cells and the incomplete subjects."""
    import pandas as pd

    capped, cells = [], {}
    for r in values:
        v = r.get("critical_c")
        if v in ("inf", math.inf) or (isinstance(v, float) and math.isinf(v) and v > 0):
            capped.append(dict(subject=str(r["subject"]), condition=str(r["condition"])))
            v = cap
        elif v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        cells[(str(r["subject"]), str(r["condition"]))] = float(v)
    if not cells:
        return pd.DataFrame(), capped, []
    wide = pd.Series(cells).unstack()
    incomplete = sorted(str(s) for s in wide.index[wide.isna().any(axis=1)])
    return wide.dropna(axis=0, how="any").sort_index(axis=0).sort_index(axis=1), capped, incomplete


def _residuals(wide):
    """Residuals of the additive subject + condition model: y_ij - mean_i. - mean_.j + mean_.."""
    y = wide.to_numpy(float)
    return (y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()).ravel()


def _mauchly(wide, alpha: float) -> dict:
    import numpy as np
    import pingouin as pg

    n, k = wide.shape
    d = k - 1
    if d <= 1:
        return dict(
            computed=True, W=1.0, chi2=None, dof=0, p=1.0, sphericity=True, note="two conditions: sphericity holds"
        )
    cov = np.cov(wide.to_numpy(float), rowvar=False)
    centred = cov - cov.mean(axis=0) - cov.mean(axis=1, keepdims=True) + cov.mean()
    rank = int(np.linalg.matrix_rank(centred, tol=1e-10 * max(float(np.abs(centred).max()), 1e-300)))
    if n - 1 < d or rank < d:
        return dict(
            computed=False,
            W=None,
            chi2=None,
            dof=None,
            p=None,
            sphericity=None,
            note=f"Mauchly's test not possible: {n} subjects give a contrast covariance of rank {rank} < k - 1 = {d} "
            f"(singular; it needs at least {k} subjects with a value in every condition)",
        )
    res = pg.sphericity(wide, method="mauchly", alpha=alpha)
    return dict(
        computed=True,
        W=_num(res.W),
        chi2=_num(res.chi2),
        dof=int(res.dof),
        p=_num(res.pval),
        sphericity=bool(res.spher),
        note=("sphericity holds" if res.spher else "sphericity violated") + f" (Mauchly {format_p(float(res.pval))})",
    )


def _normality(resid) -> dict:
    import numpy as np
    from scipy import stats

    out: dict = dict(n=int(resid.size))
    if resid.size < 3 or float(np.std(resid)) == 0.0:
        out.update(
            shapiro_W=None, shapiro_p=None, ks_D=None, ks_p=None, normal=None, note="too few or constant residuals"
        )
        return out
    w, p = stats.shapiro(resid)
    out.update(shapiro_W=_num(w), shapiro_p=_num(p))
    try:
        from statsmodels.stats.diagnostic import lilliefors

        d, pk = lilliefors(resid, dist="norm", pvalmethod="table")
        out.update(ks_D=_num(d), ks_p=_num(pk))
    except (ValueError, ImportError):
        out.update(ks_D=None, ks_p=None)
    out["normal"] = bool(p > 0.05)
    out["note"] = (
        f"residuals {'consistent with' if out['normal'] else 'not'} normal (Shapiro-Wilk W = {w:.3f}, p = {p:.3f}"
        + (f"; Kolmogorov-Smirnov (Lilliefors) D = {out['ks_D']:.3f}, p = {out['ks_p']:.3f}" if out["ks_D"] else "")
        + ")"
    )
    return out


def _posthoc(long) -> list[dict]:
    import pingouin as pg

    tab = pg.pairwise_tests(
        data=long, dv="critical_c", within="condition", subject="subject", padjust="holm", effsize="hedges"
    )
    rows = []
    for _, r in tab.iterrows():
        p_holm = _num(r["p_corr"]) if "p_corr" in tab.columns else _num(r["p_unc"])  # one pair: nothing to correct
        rows.append(
            dict(
                a=str(r["A"]),
                b=str(r["B"]),
                t=_num(r["T"]),
                dof=_num(r["dof"]),
                p_unc=_num(r["p_unc"]),
                p_holm=p_holm,
                hedges_g=_num(r["hedges"]),
                significant=bool(p_holm is not None and p_holm < 0.05),
            )
        )
    return rows


def rm_anova_critical_c(values: list[dict], *, cap: float = 60.0, alpha: float = 0.05) -> dict:
    """The repeated-measures ANOVA of the critical c over conditions.

    Parameters
    ----------
    values : list of dict
        ``subject``, ``condition``, ``critical_c`` (a float, ``"inf"`` or None) per subject and condition.
    cap : float
        The value an infinite critical c enters as.
    alpha : float
        Level of Mauchly's test (and of the post-hoc tests' verdicts).

    Returns
    -------
    dict
        ``status`` (``"ok"`` or ``"not computed"`` with ``reason``), ``subjects``, ``conditions``,
        ``n_subjects``, ``k``, ``data`` (the table used), ``capped``, ``left_out``, ``means``,
        ``anova`` (F, df1, df2, p_unc, eps_gg, df1_gg, df2_gg, p_gg, ss/ms of effect and error,
        ng2, np2), ``mauchly``, ``correction`` (``"greenhouse-geisser"`` or ``"none"``) and why,
        ``df1``/``df2``/``p`` as reported, ``normality``, ``posthoc``, ``sentence``.
    """
    import pandas as pd
    import pingouin as pg

    wide, capped, left_out = _wide(values, cap)
    out: dict = dict(dv="critical_c", cap=cap, capped=capped, left_out=left_out, alpha=alpha)
    n, k = wide.shape if wide.size else (0, 0)
    out.update(n_subjects=int(n), k=int(k))
    if n < 2 or k < 2:
        out.update(
            status="not computed",
            reason=f"{n} subjects with a critical c in every one of {k} conditions; the ANOVA needs at least 2 "
            "subjects and 2 conditions",
            sentence=None,
        )
        return out
    out.update(
        subjects=[str(s) for s in wide.index],
        conditions=[str(c) for c in wide.columns],
        data={str(s): {str(c): float(wide.loc[s, c]) for c in wide.columns} for s in wide.index},
        means={str(c): float(wide[c].mean()) for c in wide.columns},
    )
    long = wide.rename_axis(index="subject", columns="condition").stack().rename("critical_c").reset_index()
    long = pd.DataFrame(long)
    aov = pg.rm_anova(
        data=long, dv="critical_c", within="condition", subject="subject", correction=True, detailed=True, effsize="np2"
    )
    eff, err = aov.iloc[0], aov.iloc[1]
    ng2 = pg.rm_anova(data=long, dv="critical_c", within="condition", subject="subject", effsize="ng2")["ng2"].iloc[0]
    eps = float(pg.epsilon(wide, correction="gg"))
    df1, df2, f = float(eff["DF"]), float(err["DF"]), float(eff["F"])
    p_unc = float(eff["p_unc"])
    p_gg = float(eff["p_GG_corr"]) if "p_GG_corr" in aov.columns else p_unc
    out["anova"] = dict(
        F=_num(f),
        df1=df1,
        df2=df2,
        p_unc=_num(p_unc),
        eps_gg=_num(eps),
        df1_gg=_num(df1 * eps),
        df2_gg=_num(df2 * eps),
        p_gg=_num(p_gg),
        ss_effect=_num(eff["SS"]),
        ss_error=_num(err["SS"]),
        ms_effect=_num(eff["MS"]),
        ms_error=_num(err["MS"]),
        np2=_num(eff["np2"]),
        ng2=_num(ng2),
    )
    out["mauchly"] = _mauchly(wide, alpha)
    spher = out["mauchly"]["sphericity"]
    if k > 2 and spher is not True:
        out["correction"] = "greenhouse-geisser"
        out["correction_why"] = (
            "Mauchly's test rejected sphericity" if spher is False else "Mauchly's test could not be computed"
        )
        out.update(df1=df1 * eps, df2=df2 * eps, p=_num(p_gg))
    else:
        out["correction"] = "none"
        out["correction_why"] = "two conditions" if k == 2 else "Mauchly's test found no violation of sphericity"
        out.update(df1=df1, df2=df2, p=_num(p_unc))
    out["normality"] = _normality(_residuals(wide))
    out["posthoc"] = _posthoc(long)
    out["status"] = "ok"
    out["sentence"] = sentence(out["df1"], out["df2"], f, out["p"] if out["p"] is not None else math.nan, eps)
    return out
