"""``hoexp fit``: the operator-model fit of every run and run average, Table 4 and Fig. 10.

Every completed measurement run (:func:`~hoexp.reports.report.measurement_runs`) and every
subject x condition run average is fitted (:mod:`hoexp.analysis.opfit`) with coloured-residual
95 % bounds (:mod:`hoexp.analysis.opfit_ci`); tables of other setups too, read as
``hoexp analyze`` reads them (:func:`~hoexp.reports.pipeline.split_paths`). The work runs on the
same Dask cluster or local process pool as ``hoexp analyze``.

x_p, what the output response acts on: for a hoexp recording as its plan defines it (the
washout ``K_mf s / (s + omega_mf)`` of x in a motion condition, x in pursuit, none in a
compensatory condition without motion), so the fitted tau_x is the delay from x to u (the
platform's delay included), as in the paper's Table 4; for a table as ``--x-response`` says.

The model starts from rest: a recording's run-in is the pre-roll. A table holds only its
window; with forcing frequencies (a periodic window) its last :data:`PRE_ROLL_S` seconds,
faded in, are put before it, else its first :data:`PRE_ROLL_S` seconds are the pre-roll and
left out of the cost.
"""

from __future__ import annotations

import json
import time

import numpy as np

from hoexp.analysis.opfit import E_KEYS, PARAMETER_KEYS, fit_operator, prepare
from hoexp.analysis.opfit_ci import fit_summary
from hoexp.errors import HoexpError, RecordingError, UsageError
from hoexp.reports.report import _plan_of, group_by_subject_condition, measurement_runs

__all__ = ["parse_x_response", "plan_x_response", "fit_recording", "fit_average", "fit_table", "fit_tables"]

PRE_ROLL_S = 5.0
"""Pre-roll of a table's fit, s."""
SEED = 0
"""Seed of the global stage: the same data give the same fit."""


def parse_x_response(text: str | None):
    """``--x-response``: ``none`` -> None, ``direct`` -> (1, 0), ``washout:K_MF,OMEGA_MF`` -> (K_MF, OMEGA_MF)."""
    if text is None or text == "direct":
        return (1.0, 0.0) if text else "auto"
    if text == "none":
        return None
    if text.startswith("washout:"):
        try:
            k, w = (float(v) for v in text[len("washout:") :].split(","))
        except ValueError:
            k = w = float("nan")
        if np.isfinite(k) and np.isfinite(w) and k > 0 and w >= 0:
            return (k, w)
    raise UsageError(
        f"--x-response {text!r}: give none, direct or washout:K_MF,OMEGA_MF (K_MF > 0, OMEGA_MF >= 0 rad/s)"
    )


def plan_x_response(plan, condition: str):
    """x_p of `condition` as the plan defines it: (K_mf, omega_mf) of the washout, (1, 0) for x, None."""
    cond = plan.conditions[condition]
    if cond.has_motion:
        return (cond.motion.k_mf, cond.motion.omega_mf_rad_s)
    return (1.0, 0.0) if cond.display == "pursuit" else None


def _fit(u, e, x, fs_hz, start, end, x_response) -> dict:
    t0 = time.perf_counter()
    data = prepare(
        u, e, x if x_response is not None else None, fs_hz, start=start, end=end, washout=x_response or (1, 0)
    )
    out = fit_summary(fit_operator(data, seed=SEED), fs_hz)
    out["seconds"] = time.perf_counter() - t0
    return out


def _record(run):
    """(u, e, x, start, end, plan) of a whole recording; the window must be complete."""
    plan = _plan_of(run)
    if plan is None:
        raise RecordingError(f"{run.path}: the recorded plan cannot be read, so x_p and the window are unknown")
    sig = run.signals
    idx = np.flatnonzero(sig["in_window"])
    if len(idx) != plan.timing.n_window or idx[-1] - idx[0] + 1 != len(idx):
        raise RecordingError(
            f"{run.path}: the measurement window has {len(idx)} samples, the plan needs {plan.timing.n_window}"
        )
    end = int(idx[-1]) + 1
    return sig["u"][:end], sig["e"][:end], sig["x"][:end], int(idx[0]), end, plan


def _truth(run, condition) -> dict:
    try:
        extra = json.loads(run.metadata.get("extra_json") or "{}")
    except ValueError:
        return {}
    values = (extra.get("pilot_parameters") or {}).get(str(condition)) or {}
    keys = PARAMETER_KEYS if float(values.get("k_px", 0) or 0) > 0 else E_KEYS
    return {f"true_{k}": float(v) for k, v in values.items() if k in keys}


def _head(rec, plan, **more) -> dict:
    md = rec.metadata
    return dict(plan=md.get("plan_name"), subject=md.get("subject"), condition=md.get("condition"), **more)


def fit_recording(path) -> dict:
    """Fit one recorded measurement run; RecordingError (naming the file) for a bad one."""
    from hoexp.recording import read_run

    run = read_run(path)
    u, e, x, start, end, plan = _record(run)
    cond = run.metadata.get("condition")
    fit = _fit(u, e, x, plan.timing.tick_rate_hz, start, end, plan_x_response(plan, cond))
    return {**_head(run, plan, run=run.metadata.get("run_id"), n_runs=1, source=str(path)), **fit, **_truth(run, cond)}


def fit_average(paths) -> dict:
    """Fit the sample-by-sample average of several recorded runs of one subject and condition
    (whole records, run-in included: the forcing functions repeat exactly in every run)."""
    from hoexp.recording import read_run

    runs = [read_run(p) for p in paths]
    recs = [_record(r) for r in runs]
    if len({(r[3], r[4]) for r in recs}) != 1:
        raise RecordingError(f"{paths[0]}: the runs of this subject and condition have windows at different ticks")
    u, e, x = (np.mean([r[i] for r in recs], axis=0) for i in range(3))
    _, _, _, start, end, plan = recs[0]
    cond = runs[0].metadata.get("condition")
    fit = _fit(u, e, x, plan.timing.tick_rate_hz, start, end, plan_x_response(plan, cond))
    head = _head(runs[0], plan, run="average", n_runs=len(runs), source=";".join(map(str, paths)))
    return {**head, **fit, **_truth(runs[0], cond)}


def _table_record(u, e, x, fs_hz, periodic: bool):
    n_pre = int(round(PRE_ROLL_S * fs_hz))
    if not periodic or n_pre >= len(u):
        return u, e, x, min(n_pre, len(u) // 4), len(u)
    fade = 0.5 * (1 - np.cos(np.pi * np.clip(np.arange(n_pre) / (0.4 * n_pre), 0, 1)))

    def ext(s):
        return None if s is None else np.r_[fade * s[-n_pre:], s]

    return ext(u), ext(e), ext(x), n_pre, n_pre + len(u)


def _table_x_response(run, x_response):
    if x_response == "auto":
        return (1.0, 0.0) if run.has_x else None
    if x_response is not None and not run.has_x:
        raise RecordingError(f"{run.path}: --x-response needs an x column, the table has none (give --x-response none)")
    return x_response


def fit_table(run, x_response="auto") -> dict:
    """Fit one table of another setup (:class:`~hoexp.exchange.foreign.ForeignRun`)."""
    xr = _table_x_response(run, x_response)
    u, e, x, start, end = _table_record(run.u, run.e, run.x, run.fs_hz, run.has_forcing)
    fit = _fit(u, e, x if xr else None, run.fs_hz, start, end, xr)
    head = dict(plan=None, subject=run.subject, condition=run.condition, run=run.run_id, n_runs=1, source=str(run.path))
    return {**head, **fit}


def fit_tables(runs, x_response="auto") -> dict:
    """Fit the sample-by-sample average of several tables of one subject and condition."""
    if len({(r.n, r.fs_hz) for r in runs}) != 1:
        raise RecordingError(f"{runs[0].path}: the tables of this subject and condition differ in length or rate")
    xr = _table_x_response(runs[0], x_response)
    mean = [np.mean([getattr(r, k) for r in runs], axis=0) for k in ("u", "e")]
    x = np.mean([r.x for r in runs], axis=0) if xr else None
    u, e, x, start, end = _table_record(mean[0], mean[1], x, runs[0].fs_hz, runs[0].has_forcing)
    fit = _fit(u, e, x, runs[0].fs_hz, start, end, xr)
    first = runs[0]
    head = dict(plan=None, subject=first.subject, condition=first.condition, run="average", n_runs=len(runs))
    return {**head, "source": ";".join(str(r.path) for r in runs), **fit}


def fit_all(paths, *, tables=None, x_response="auto", client=None, progress=False, log=print) -> dict:
    """Fit every run and run average of `paths` (see :func:`hoexp.reports.pipeline.split_paths`).

    Returns
    -------
    dict
        ``runs`` and ``averages`` (row dicts), ``errors`` (file, message), ``skipped`` (file, reason).
    """
    from hoexp.exchange.foreign import ForeignDataError, TableSpec, load_run
    from hoexp.reports.pipeline import _run_all, split_paths

    spec = tables or TableSpec()
    rec_paths, table_paths, errors = split_paths(paths, spec)
    files, skipped = measurement_runs(rec_paths) if rec_paths else ([], [])
    foreign = []
    for path, root in table_paths:
        try:
            foreign.append(load_run(path, spec, root=root))
        except ForeignDataError as exc:
            errors.append((str(path), str(exc)))
    if not files and not foreign:
        why = "".join(f"\n  {f}: {reason}" for f, reason in (skipped + errors)[:20])
        raise HoexpError("no completed measurement runs or tables to fit in " + ", ".join(map(str, paths)) + why)
    tasks = {str(f): (fit_recording, (f,), {}) for f in files}
    tasks.update({str(r.path): (fit_table, (r,), dict(x_response=x_response)) for r in foreign})
    done = _run_all(client, tasks, progress, "runs")
    runs = []
    for key in tasks:
        status, value = done[key]
        (runs if status == "ok" else errors).append(value if status == "ok" else (key, value))
    fitted = [dict(file=r["source"], plan_name=r["plan"], subject=r["subject"], condition=r["condition"]) for r in runs]
    recorded = {str(f) for f in files}
    groups = {
        ("recording",) + k: (fit_average, (v,), {})
        for k, v in group_by_subject_condition([r for r in fitted if r["file"] in recorded]).items()
        if len(v) > 1
    }
    by_group: dict[tuple, list] = {}
    for r in foreign:
        by_group.setdefault(("table", r.subject, r.condition), []).append(r)
    groups.update(
        {k: (fit_tables, (v,), dict(x_response=x_response)) for k, v in sorted(by_group.items()) if len(v) > 1}
    )
    done = _run_all(client, groups, progress, "averages")
    averages = []
    for key in groups:
        status, value = done[key]
        (averages if status == "ok" else errors).append(value if status == "ok" else ("/".join(key[1:]), value))
    if log:
        log(f"fitted {len(runs)} runs and {len(averages)} subject x condition averages")
    return dict(runs=runs, averages=averages, errors=errors, skipped=skipped)


def keys_of(rows) -> list[str]:
    """The parameter keys present in `rows`, in :data:`PARAMETER_KEYS` order."""
    present = {k for r in rows for k in PARAMETER_KEYS if k in r}
    return [k for k in PARAMETER_KEYS if k in present] or list(E_KEYS)
