"""The recommended interval of c from a study's curves (issue 14; paper Sec. IV.B).

The paper tunes c so that C0 has no false positives and C2/C3 no false negatives. Per F_n:

* lower bound: the smallest c from which on every condition without an output response stays at
  a fraction <= :data:`~hoexp.montecarlo.summary.FALSE_POSITIVE_MAX` of realizations selecting H_px;
* upper bound: the largest c up to which every condition with one stays at >=
  :data:`~hoexp.montecarlo.summary.TRUE_POSITIVE_MIN`;

each with the range its Clopper-Pearson band allows, and "empty" when lower > upper. Written to
``recommended_c.json``; computation only (:mod:`hoexp.montecarlo.figures` draws).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoexp.errors import HoexpError
from hoexp.montecarlo.summary import (
    CI_LEVEL,
    CI_METHOD,
    FALSE_POSITIVE_MAX,
    TRUE_POSITIVE_MIN,
    Curve,
    clopper_pearson,
)
from hoexp.plan import Plan
from hoexp.reports.report import C_SWEEP

_TOL = 1e-12  # fractions are k / n: compare with the thresholds without rounding surprises

__all__ = [
    "Criteria",
    "c_from_which",
    "c_up_to_which",
    "condition_roles",
    "format_recommended",
    "recommended_c",
    "recommended_interval",
    "write_recommended_c",
]


@dataclass(frozen=True)
class Criteria:
    """What a recommended interval requires.

    Attributes
    ----------
    fp_max : float
        The allowed fraction of false positives (conditions without an output response).
    tp_min : float
        The required fraction of realizations selecting H_px (conditions with one).
    level : float
        Confidence level of the Clopper-Pearson intervals behind the bounds' ranges.
    """

    fp_max: float = FALSE_POSITIVE_MAX
    tp_min: float = TRUE_POSITIVE_MIN
    level: float = CI_LEVEL


def c_from_which(c, ok) -> float | None:
    """The smallest c of the sweep from which on `ok` holds at every larger c (None if not at the end)."""
    ok = np.asarray(ok, dtype=bool)
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(np.asarray(c)[bad[-1] + 1 if bad.size else 0])


def c_up_to_which(c, ok) -> float | None:
    """The largest c of the sweep up to which `ok` holds at every smaller c (None if not at the start)."""
    ok = np.asarray(ok, dtype=bool)
    if ok.size == 0 or not ok[0]:
        return None
    bad = np.flatnonzero(~ok)
    return float(np.asarray(c)[bad[0] - 1 if bad.size else -1])


def _midpoint(lower: float, upper: float) -> float:
    """The c of an interval that ``hoexp analyze --c-from`` uses: the geometric mean (c scales
    the penalty: 3 and 10 give 5.48), the arithmetic one if the interval starts at 0."""
    mid = math.sqrt(lower * upper) if lower > 0 else (lower + upper) / 2
    return round(mid, 2)


def recommended_interval(
    negatives,
    positives,
    criteria: Criteria = Criteria(),
) -> dict:
    """The interval of c that avoids false positives and false negatives, from selection curves.

    Parameters
    ----------
    negatives : sequence of Curve
        Curves of conditions without an output response (every selected H_px is a false positive).
    positives : sequence of Curve
        Curves of conditions with one (every model without H_px is a false negative).
    criteria : Criteria
        The allowed false-positive fraction `fp_max`, the required true-positive fraction
        `tp_min` and the confidence level of the bounds' ranges.

    Returns
    -------
    dict
        ``lower``: the smallest c of the sweep from which on every negative curve stays <= `fp_max`;
        ``upper``: the largest c up to which every positive curve stays >= `tp_min`;
        ``lower_ci``: [c from which the *lower* CI bound stays <= `fp_max` (optimistic), c from which
        the *upper* CI bound does (conservative)]; ``upper_ci``: [c up to which the lower CI bound
        stays >= `tp_min` (conservative), c up to which the upper CI bound does (optimistic)];
        ``conservative``: [lower_ci[1], upper_ci[0]]; ``empty``: no c satisfies both (a bound not
        reached in the sweep, or lower > upper; None if a class of curves is missing);
        ``upper_at_sweep_end``: the positive curves stay >= `tp_min` to the sweep's end (the true
        upper bound lies beyond); ``c``: the geometric mean of lower and upper (None if empty).
        A bound whose class of curves is missing is None, with a ``note``.
    """
    fp_max, tp_min, level = criteria.fp_max, criteria.tp_min, criteria.level
    negatives, positives = list(negatives), list(positives)
    grids = [np.asarray(cur.c) for cur in negatives + positives]
    if not grids:
        raise ValueError("recommended_interval needs at least one curve")
    c = grids[0]
    if any(g.shape != c.shape or np.any(g != c) for g in grids[1:]):
        raise ValueError("the curves of a recommended interval must share their c values")

    def cis(curves_):
        return [clopper_pearson(cur.count, cur.n, level) for cur in curves_]

    out: dict = dict(lower=None, upper=None, lower_ci=[None, None], upper_ci=[None, None], notes=[])
    if negatives:
        ci = cis(negatives)
        out["lower"] = c_from_which(c, np.all([cur.fraction <= fp_max + _TOL for cur in negatives], axis=0))
        out["lower_ci"] = [
            c_from_which(c, np.all([lo <= fp_max + _TOL for lo, _ in ci], axis=0)),
            c_from_which(c, np.all([hi <= fp_max + _TOL for _, hi in ci], axis=0)),
        ]
        if out["lower"] is None:
            out["notes"].append(f"false positives above {100 * fp_max:g} % up to the end of the sweep")
    else:
        out["notes"].append("no condition without an output response: no lower bound")
    if positives:
        ci = cis(positives)
        out["upper"] = c_up_to_which(c, np.all([cur.fraction >= tp_min - _TOL for cur in positives], axis=0))
        out["upper_ci"] = [
            c_up_to_which(c, np.all([lo >= tp_min - _TOL for lo, _ in ci], axis=0)),
            c_up_to_which(c, np.all([hi >= tp_min - _TOL for _, hi in ci], axis=0)),
        ]
        if out["upper"] is None:
            out["notes"].append(f"output responses found in fewer than {100 * tp_min:g} % already at c = {c[0]:g}")
    else:
        out["notes"].append("no condition with an output response: no upper bound")
    lower, upper = out["lower"], out["upper"]
    out["upper_at_sweep_end"] = upper is not None and upper == float(c[-1])
    if not (negatives and positives):
        out["empty"] = None
    else:
        out["empty"] = lower is None or upper is None or lower > upper
        if lower is not None and upper is not None and lower > upper:
            out["notes"].append(f"empty: the lower bound {lower:g} lies above the upper bound {upper:g}")
    out["c"] = None if out["empty"] in (True, None) else _midpoint(lower, upper)
    cons_lo, cons_hi = out["lower_ci"][1], out["upper_ci"][0]
    out["conservative"] = [cons_lo, cons_hi]
    out["conservative_empty"] = (
        None if out["empty"] is None else (cons_lo is None or cons_hi is None or cons_lo > cons_hi)
    )
    out["note"] = "; ".join(out.pop("notes"))
    return out


def condition_roles(plan: Plan, conditions, positive=None) -> tuple[list[str], list[str], str]:
    """Which of the study's conditions bound c from below and which from above.

    Negative (lower bound): the conditions whose simulated pilot has no output response
    (``k_px = 0``; C0 in the paper plan). Positive (upper bound): by default the conditions with
    motion whose pilot has ``k_px > 0`` (C1, C2, C3), else `positive`.

    Returns
    -------
    (negatives, positives, rule)

    Raises
    ------
    HoexpError
        If a condition of `positive` is not in the study or its pilot has no output response.
    """
    pars = plan.simulated_pilot.parameters
    conditions = list(conditions)
    negatives = [c for c in conditions if pars[c].k_px == 0]
    if positive is None:
        positives = [c for c in conditions if pars[c].k_px > 0 and plan.conditions[c].has_motion]
        return negatives, positives, "conditions with motion and k_px > 0 (default)"
    positive = list(dict.fromkeys(positive))
    unknown = [c for c in positive if c not in conditions]
    if unknown:
        raise HoexpError(
            f"--hpx-conditions: {', '.join(unknown)} not among the study's conditions ({', '.join(conditions)})"
        )
    none = [c for c in positive if pars[c].k_px == 0]
    if none:
        raise HoexpError(
            f"--hpx-conditions: the simulated pilot of {', '.join(none)} has no output response (k_px = 0); "
            f"a missing H_px there is no false negative"
        )
    return negatives, positive, "--hpx-conditions"


def recommended_c(
    curve_map: dict[tuple[str, float], Curve],
    plan: Plan,
    *,
    conditions=None,
    positive=None,
    average_runs: int = 1,
    fingerprint: str | None = None,
    criteria: Criteria = Criteria(),
) -> dict:
    """The content of ``recommended_c.json``: per F_n the :func:`recommended_interval`.

    Parameters
    ----------
    curve_map : dict
        ``(condition, f_n) -> Curve`` of one study (one Kc).
    plan : Plan
        The study's plan (Kc applied): which conditions have an output response.
    conditions : sequence of str, optional
        The study's conditions (default: those of `curve_map`).
    positive : sequence of str, optional
        The conditions that bound c from above (default: motion and k_px > 0).
    average_runs : int
        Runs averaged into each realization (recorded in the file).
    fingerprint : str, optional
        The study's plan fingerprint (recorded, checked by ``hoexp analyze --c-from``).
    criteria : Criteria
        What the intervals require (see :func:`recommended_interval`).
    """
    conditions = list(conditions or dict.fromkeys(c for c, _ in curve_map))
    negatives, positives, rule = condition_roles(plan, conditions, positive)
    f_ns = sorted({f for _, f in curve_map})
    intervals = []
    for f in f_ns:
        neg = [curve_map[(c, f)] for c in negatives if (c, f) in curve_map]
        pos = [curve_map[(c, f)] for c in positives if (c, f) in curve_map]
        n = {c: curve_map[(c, f)].n for c in conditions if (c, f) in curve_map}
        entry = dict(f_n=f, n_realizations=n)
        if neg or pos:
            entry.update(recommended_interval(neg, pos, criteria))
        else:
            entry.update(lower=None, upper=None, empty=None, c=None, note="no curves")
        intervals.append(entry)
    return dict(
        plan_name=plan.name,
        plan_fingerprint=fingerprint,
        kc=float(plan.controlled_element.gain_kc),
        average_runs=int(average_runs),
        negative_conditions=negatives,
        positive_conditions=positives,
        positive_rule=rule,
        false_positive_max=criteria.fp_max,
        true_positive_min=criteria.tp_min,
        ci_method=CI_METHOD,
        ci_level=criteria.level,
        c_sweep=dict(start=float(C_SWEEP[0]), stop=float(C_SWEEP[-1]), step=round(float(C_SWEEP[1] - C_SWEEP[0]), 10)),
        midpoint="geometric mean of lower and upper (arithmetic if lower = 0), rounded to 0.01",
        intervals=intervals,
    )


def write_recommended_c(path: Path, rec: dict) -> Path:
    """``recommended_c.json`` (see :func:`recommended_c`)."""
    tmp = Path(path).with_name(f".{Path(path).name}.tmp")
    tmp.write_text(json.dumps(rec, indent=1), encoding="utf-8")
    tmp.replace(path)
    return Path(path)


def _c(v, stop: float | None = None) -> str:
    """A bound for the text table: '-' if not reached, '+' if it is the sweep's end (lies beyond)."""
    return "-" if v is None else f"{v:g}" + ("+" if stop is not None and v == stop else "")


def format_recommended(rec: dict) -> str:
    """Plain-text table of ``recommended_c.json``."""
    neg = ",".join(rec["negative_conditions"]) or "-"
    pos = ",".join(rec["positive_conditions"]) or "-"
    stop = rec.get("c_sweep", {}).get("stop")
    lines = [
        f"recommended c (Kc = {rec['kc']:g}, {rec['average_runs']} run(s) averaged per realization): "
        f"from the c where {neg} selects H_px in <= {100 * rec['false_positive_max']:g} % "
        f"to the c up to which {pos} select it in >= {100 * rec['true_positive_min']:g} %;",
        f"ranges of the bounds from the {100 * rec['ci_level']:g} % {rec['ci_method']} intervals "
        f"('-': not reached in the sweep, '+': the sweep's end)",
        f"{'F_n':<6} {'lower':>6} {'range':<13} {'upper':>6} {'range':<13} {'interval':<14} {'c':<6} n",
    ]
    for e in rec["intervals"]:
        lo_ci, up_ci = e.get("lower_ci", [None, None]), e.get("upper_ci", [None, None])
        if e.get("empty") is None:
            interval = "undefined"
        elif e["empty"]:
            interval = "empty"
        else:
            interval = f"{_c(e['lower'])} - {_c(e['upper'], stop)}"
        n = min(e["n_realizations"].values(), default=0)
        line = (
            f"{e['f_n']:<6g} {_c(e.get('lower')):>6} {_c(lo_ci[0]) + ' - ' + _c(lo_ci[1]):<13} "
            f"{_c(e.get('upper'), stop):>6} {_c(up_ci[0], stop) + ' - ' + _c(up_ci[1], stop):<13} "
            f"{interval:<14} {_c(e.get('c')):<6} {n}"
        )
        lines.append(line + (f"   ({e['note']})" if e.get("note") else ""))
    return "\n".join(lines)
