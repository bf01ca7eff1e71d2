"""``stats.json`` and ``posthoc.csv`` of ``hoexp analyze``: the ANOVA of Fig. 8b's critical c.

One repeated-measures ANOVA per plan over the subject x condition run averages
(:func:`hoexp.analysis.stats.rm_anova_critical_c`). Without the optional part ``stats`` the
file says so and nothing fails: the ANOVA is the only part of ``hoexp analyze`` that needs it.
"""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

from hoexp.reports.report import C_SWEEP, write_json

__all__ = ["anova_of_groups", "write_stats", "stats_lines", "POSTHOC_FIELDS"]

POSTHOC_FIELDS = ["plan", "a", "b", "t", "dof", "p_unc", "p_holm", "hedges_g", "significant"]
NEEDS = "needs the optional part 'stats' (pingouin): pip install 'hoexp[stats]'"


def anova_of_groups(groups: list[dict]) -> dict:
    """``{"analyses": [...]}``: one ANOVA per plan of the run averages (tables of other setups: plan None)."""
    by_plan: dict[str, list[dict]] = {}
    for g in groups:
        by_plan.setdefault(str(g.get("plan_name")), []).append(g)
    few = {p: len({str(g["subject"]) for g in items}) for p, items in by_plan.items()}
    if all(n < 2 for n in few.values()):  # nothing to test: no need to import the statistics part
        return dict(
            analyses=[
                dict(
                    plan=None if p == "None" else p,
                    status="not computed",
                    reason=f"{few[p]} subject: the ANOVA over conditions needs at least 2",
                    sentence=None,
                )
                for p in sorted(by_plan)
            ]
        )
    try:
        import pingouin  # noqa: F401

        from hoexp.analysis.stats import rm_anova_critical_c
    except ImportError:
        return dict(
            analyses=[
                dict(plan=None if p == "None" else p, status="not computed", reason=NEEDS, sentence=None)
                for p in sorted(by_plan)
            ]
        )
    analyses = []
    for plan, items in sorted(by_plan.items()):
        with warnings.catch_warnings():  # a singular case is reported in the result, not as warnings
            warnings.simplefilter("ignore")
            res = rm_anova_critical_c(items, cap=float(C_SWEEP[-1]))
        analyses.append(dict(plan=None if plan == "None" else plan, **res))
    return dict(analyses=analyses)


def write_stats(out: Path, groups: list[dict]) -> dict:
    """Write ``stats.json`` and ``posthoc.csv`` into `out`; returns what stats.json holds."""
    data = anova_of_groups(groups)
    write_json(Path(out) / "stats.json", data)
    with open(Path(out) / "posthoc.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=POSTHOC_FIELDS)
        w.writeheader()
        for a in data["analyses"]:
            for r in a.get("posthoc") or []:
                w.writerow({"plan": a.get("plan"), **{k: _fmt(r.get(k)) for k in POSTHOC_FIELDS[1:]}})
    return data


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else ""
    return "" if v is None else v


def stats_lines(data: dict) -> list[str]:
    """What ``hoexp analyze`` prints: per plan the sentence (or why there is none) and its notes."""
    lines = []
    for a in data.get("analyses", []):
        head = f"critical c over conditions ({a.get('plan') or 'tables'})"
        if a.get("status") != "ok":
            lines.append(f"{head}: no ANOVA: {a.get('reason')}")
            continue
        lines.append(
            f"{head}: repeated-measures ANOVA, {a['n_subjects']} subjects x {a['k']} conditions: {a['sentence']}"
            + (" (Greenhouse-Geisser corrected)" if a["correction"] == "greenhouse-geisser" else " (uncorrected)")
        )
        lines.append(f"  {a['mauchly']['note']}; {a['normality']['note']}")
        sig = [f"{r['a']}-{r['b']}" for r in a["posthoc"] if r["significant"]]
        lines.append("  post-hoc (paired t, Holm): " + (", ".join(sig) + " differ" if sig else "no pair differs"))
        if a["capped"]:
            cells = ", ".join(f"{c['subject']}/{c['condition']}" for c in a["capped"])
            lines.append(f"  critical c = inf entered as {a['cap']:g}: {cells}")
        if a["left_out"]:
            lines.append(f"  left out (not every condition): {', '.join(a['left_out'])}")
    return lines
