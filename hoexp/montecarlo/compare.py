"""Simulation against experiment: experiment curves, r^2 per condition and F_n (paper Table 5).

The experiment curve of a condition is the paper's Fig. 6a curve: for every subject the five
measurement runs are averaged (:func:`hoexp.analysis.report.analyze_average`, as ``hoexp
analyze`` does), the averaged window is identified on the study's ARX grid, and the curve is
the fraction of subjects whose selected model has an output response at each c of the sweep.

The coefficient of determination compares a simulation curve s(c) with the experiment curve
y(c) over the sweep points c_i (:data:`hoexp.analysis.report.C_SWEEP`, 0 to 60 by 0.1), the
experiment taken as the observation and the simulation as the prediction:

    r^2 = 1 - sum_i (y_i - s_i)^2 / sum_i (y_i - mean(y))^2

It is 1 for identical curves and can be negative for a simulation worse than the experiment's
own mean; it is undefined (NaN) for a constant experiment curve. The squared Pearson
correlation of the two curves is reported beside it (the paper does not say which it used).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from hoexp.errors import HoexpError, RecordingError
from hoexp.montecarlo.summary import Curve
from hoexp.reports.report import C_SWEEP, analyze_average, measurement_runs

__all__ = [
    "best_f_n",
    "compare_with_experiment",
    "experiment_curves",
    "format_r2_table",
    "pearson_r2",
    "r_squared",
    "write_experiment",
    "write_r2",
]


def r_squared(simulation, experiment) -> float:
    """Coefficient of determination of `simulation` as a prediction of `experiment`.

    Examples
    --------
    >>> r_squared([0, 1, 2], [0, 1, 2])
    1.0
    >>> r_squared([1, 1, 1], [0, 1, 2])
    0.0
    """
    s, y = np.asarray(simulation, float), np.asarray(experiment, float)
    if s.shape != y.shape:
        raise ValueError(f"curves of different lengths: {s.shape} and {y.shape}")
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot == 0:
        return math.nan
    return 1.0 - float(np.sum((y - s) ** 2)) / ss_tot


def pearson_r2(simulation, experiment) -> float:
    """Squared Pearson correlation of the two curves (NaN if either is constant)."""
    s, y = np.asarray(simulation, float), np.asarray(experiment, float)
    if s.std() == 0 or y.std() == 0:
        return math.nan
    return float(np.corrcoef(s, y)[0, 1] ** 2)


def run_key(path) -> tuple[str, str, float | None]:
    """(condition, subject, Kc of the recorded plan or None) of one recording."""
    from hoexp.plan import parse_plan
    from hoexp.recording import read_run

    md = read_run(path).metadata
    kc = None
    if md.get("plan_yaml"):
        try:
            kc = float(parse_plan(md["plan_yaml"], source=str(path)).controlled_element.gain_kc)
        except HoexpError:
            kc = None
    return str(md.get("condition")), str(md.get("subject")), kc


def _groups(paths, client) -> tuple[dict[tuple[str, str], list[str]], dict[tuple[str, str], set]]:
    files, _ = measurement_runs(paths)
    keys = client.gather(client.map(run_key, files, pure=False)) if client is not None else map(run_key, files)
    groups: dict[tuple[str, str], list[str]] = defaultdict(list)
    kcs: dict[tuple[str, str], set] = defaultdict(set)
    for f, (cond, subject, kc) in zip(files, keys):
        groups[(cond, subject)].append(str(f))
        kcs[(cond, subject)].add(kc)
    return dict(sorted(groups.items())), kcs


def experiment_curves(paths, grid, *, client=None) -> dict[str, dict]:
    """Per condition the experiment curve from recorded sessions.

    Parameters
    ----------
    paths : sequence of path
        Recordings (files or folders, e.g. a recordings root with several subjects).
    grid : ArxGrid
        The study's grid (experiment and simulation must be identified alike).
    client : dask.distributed.Client, optional
        Identify the subject averages on this client; in-process otherwise.

    Returns
    -------
    dict
        ``condition -> dict(curve=Curve, subjects=[...], critical_c=[...], n_runs=[...], kc=[...])``
        (``kc``: the Kc values of the recorded plans).

    Raises
    ------
    HoexpError
        If no completed measurement run is found.
    """
    groups, kcs = _groups(paths, client)
    if not groups:
        raise HoexpError("--experiment: no completed measurement runs found in " + ", ".join(map(str, paths)))
    keys = list(groups)
    if client is not None:
        futures = client.map(analyze_average, [groups[k] for k in keys], grid=grid, c_values=[1.0], pure=False)
        results = client.gather(futures)
    else:
        results = [analyze_average(groups[k], grid=grid, c_values=[1.0]) for k in keys]
    by_cond: dict[str, list[dict]] = defaultdict(list)
    for (cond, _), res in zip(keys, results):
        by_cond[cond].append(res)
    out = {}
    for cond, items in by_cond.items():
        resp = np.array([r["sweep"]["output_response"] for r in items], float)
        vaf = np.array([r["sweep"]["vaf"] for r in items], float)
        if resp.shape[1] != C_SWEEP.size:
            raise RecordingError(
                f"--experiment: the sweep of {cond} has {resp.shape[1]} points, expected {C_SWEEP.size}"
            )
        out[cond] = dict(
            curve=Curve(C_SWEEP.copy(), resp.mean(axis=0), np.nanmean(vaf, axis=0), len(items)),
            subjects=[r["subject"] for r in items],
            n_runs=[r["n_runs"] for r in items],
            critical_c=[r["critical_c"] for r in items],
            kc=sorted({k for key in keys if key[0] == cond for k in kcs[key]}, key=str),
        )
    return out


def compare_with_experiment(sim: dict[tuple[str, float], Curve], experiment: dict[str, dict]) -> list[dict]:
    """r^2 and Pearson r^2 of every simulated (condition, F_n) whose condition was recorded.

    Returns
    -------
    list of dict
        ``condition, f_n, r2, pearson_r2, n_subjects, n_realizations, best`` (``best`` marks
        the highest r^2 of each condition).
    """
    rows = []
    for (cond, f_n), cur in sim.items():
        if cond not in experiment:
            continue
        exp = experiment[cond]["curve"]
        rows.append(
            dict(
                condition=cond,
                f_n=f_n,
                r2=r_squared(cur.fraction, exp.fraction),
                pearson_r2=pearson_r2(cur.fraction, exp.fraction),
                n_subjects=exp.n,
                n_realizations=cur.n,
                best=False,
            )
        )
    best = best_f_n(rows)
    for r in rows:
        r["best"] = best.get(r["condition"]) == r["f_n"]
    return rows


def best_f_n(rows: list[dict]) -> dict[str, float]:
    """Per condition the F_n of the highest r^2; key ``"mean"``: highest mean r^2 over conditions."""
    by_cond: dict[str, list[dict]] = defaultdict(list)
    by_fn: dict[float, list[float]] = defaultdict(list)
    for r in rows:
        if not math.isnan(r["r2"]):
            by_cond[r["condition"]].append(r)
            by_fn[r["f_n"]].append(r["r2"])
    out = {c: max(items, key=lambda r: r["r2"])["f_n"] for c, items in by_cond.items()}
    n_cond = len(by_cond)
    complete = {f: v for f, v in by_fn.items() if len(v) == n_cond}
    if complete:
        out["mean"] = max(complete, key=lambda f: float(np.mean(complete[f])))
    return out


def write_r2(path: Path, rows: list[dict]) -> Path:
    """``r2.csv``: condition, f_n, r2, pearson_r2, n_subjects, n_realizations, best."""
    fields = ["condition", "f_n", "r2", "pearson_r2", "n_subjects", "n_realizations", "best"]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(
                {
                    **r,
                    "f_n": f"{r['f_n']:g}",
                    "r2": f"{r['r2']:.4f}",
                    "pearson_r2": f"{r['pearson_r2']:.4f}",
                    "best": int(r["best"]),
                }
            )
    return path


def write_experiment(path: Path, experiment: dict[str, dict]) -> Path:
    """``experiment.csv``: condition, c, output_response_fraction, mean_vaf, n_subjects."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["condition", "c", "output_response_fraction", "mean_vaf", "n_subjects"])
        for cond, e in experiment.items():
            cur = e["curve"]
            for c, frac, vaf in zip(cur.c, cur.fraction, cur.mean_vaf):
                w.writerow([cond, f"{c:g}", f"{frac:.6g}", f"{vaf:.4f}", cur.n])
    return path


def format_r2_table(rows: list[dict]) -> str:
    """Table 5 layout: one line per condition, one column per F_n; * marks the best F_n."""
    f_ns = sorted({r["f_n"] for r in rows})
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    cell = {(r["condition"], r["f_n"]): r for r in rows}
    lines = ["r^2       " + "".join(f"F_n={f:<7g}" for f in f_ns)]
    for c in conds:
        parts = []
        for f in f_ns:
            r = cell.get((c, f))
            text = "" if r is None else f"{r['r2']:.4f}" + ("*" if r["best"] else " ")
            parts.append(f"{text:<11}")
        lines.append(f"{c:<10}" + "".join(parts))
    best = best_f_n(rows)
    if "mean" in best:
        lines.append(f"best F_n on average over the conditions: {best['mean']:g}")
    return "\n".join(lines)
