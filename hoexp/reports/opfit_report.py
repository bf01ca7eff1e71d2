"""The outputs of ``hoexp fit``: ``fits.csv``, ``table4.csv``, Fig. 10 and a fitted plan.

* ``fits.csv``: one row per fitted run and run average: source, plan, subject, condition, run
  (its id, or ``average``), n_runs, every parameter with ``<key>_lo``/``<key>_hi`` (95 %
  bounds corrected for coloured residuals) and ``<key>_sd``, VAF (%), cost (deg^2), seconds,
  and ``true_<key>`` where the recording knows its simulated pilot's parameters.
* ``table4.csv``: per plan and condition the mean over subjects of each subject's estimate (its
  run average, else its one run) with a 95 % interval over subjects (t distribution).
* ``fig10_parameters.png``: :func:`hoexp.reports.fig10.fig10`.
* ``--plan-out FILE``: the plan with ``simulated_pilot.parameters`` replaced by the means.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from hoexp.errors import HoexpError, PlanError
from hoexp.reports.opfit import fit_all, keys_of

__all__ = ["fit_paths", "per_subject", "table4", "write_fits", "write_table4", "fitted_plan_text"]

HEAD = ["source", "plan", "subject", "condition", "run", "n_runs"]


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else ""
    return "" if v is None else v


def write_fits(path: Path, rows: list[dict]) -> Path:
    keys = keys_of(rows)
    truth = [f"true_{k}" for k in keys if any(f"true_{k}" in r for r in rows)]
    fields = HEAD + [f"{k}{s}" for k in keys for s in ("", "_lo", "_hi", "_sd")] + ["vaf", "cost", "seconds"] + truth
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k)) for k in fields})
    return path


def per_subject(rows: list[dict]) -> list[dict]:
    """Each (plan, subject, condition)'s estimate: its run average, else its only run."""
    best: dict[tuple, dict] = {}
    for r in rows:
        key = (r["plan"], r["subject"], r["condition"])
        if key not in best or (r["run"] == "average" and best[key]["run"] != "average"):
            best[key] = r
    return [best[k] for k in sorted(best, key=lambda k: tuple(map(str, k)))]


def table4(rows: list[dict]) -> list[dict]:
    """Per (plan, condition): mean over subjects and a 95 % interval over subjects of each parameter."""
    from scipy import stats

    groups: dict[tuple, list[dict]] = {}
    for r in per_subject(rows):
        groups.setdefault((r["plan"], r["condition"]), []).append(r)
    out = []
    for (plan, cond), items in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        row = dict(plan=plan, condition=cond, n_subjects=len(items))
        for key in keys_of(items):
            v = np.array([r[key] for r in items if key in r], float)
            mean = float(v.mean())
            half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else math.nan
            row.update({key: mean, f"{key}_lo": mean - half, f"{key}_hi": mean + half})
        out.append(row)
    return out


def write_table4(path: Path, rows: list[dict]) -> Path:
    keys = keys_of(rows)
    fields = ["plan", "condition", "n_subjects"] + [f"{k}{s}" for k in keys for s in ("", "_lo", "_hi")]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k)) for k in fields})
    return path


def fitted_plan_text(plan_yaml: str, means: list[dict], *, source: str = "the recorded plan") -> str:
    """The plan's YAML with ``simulated_pilot.parameters`` of each fitted condition set to the means.

    Raises PlanError (naming the condition) if the result is no valid plan, e.g. a fitted tau_x
    shorter than the platform delay it includes.
    """
    import yaml

    from hoexp.plan import parse_plan

    data = yaml.safe_load(plan_yaml)
    sp = data.setdefault("simulated_pilot", {})
    params = sp.setdefault("parameters", {})
    for row in means:
        fitted = {k: round(float(row[k]), 4) for k in keys_of([row]) if k in row}
        params[str(row["condition"])] = fitted
    sp.pop("subject_spread", None)  # the fitted means describe this lab's mean operator
    text = (
        f"# {data.get('name')} with simulated_pilot.parameters fitted by `hoexp fit` (means over subjects)\n"
        + yaml.safe_dump(data, sort_keys=False)
    )
    try:
        parse_plan(text, source=f"the fitted copy of {source}")
    except PlanError as exc:
        raise HoexpError(f"--plan-out: the fitted parameters do not make a valid plan: {exc}") from None
    return text


def _plan_yaml_of(rows: list[dict]) -> tuple[str, str]:
    from hoexp.recording import read_run

    plans = {r["plan"] for r in rows}
    if None in plans or len(plans) != 1:
        raise HoexpError(
            "--plan-out needs recordings of one hoexp plan; the fits are of "
            + (", ".join(sorted(str(p) for p in plans)) if None not in plans else "tables of other setups")
        )
    first = rows[0]["source"].split(";")[0]
    return read_run(first).metadata.get("plan_yaml") or "", first


def fit_paths(
    paths,
    out,
    *,
    scheduler=None,
    workers=None,
    tables=None,
    x_response="auto",
    plan_out=None,
    progress=True,
    log=print,
    client=None,
) -> dict:
    """Fit everything in `paths` and write the report into `out` (see the module docstring).

    With `client` (a Dask client or :class:`hoexp.parallel.LocalPool`) the fits run there and the
    client stays open; else one is opened from `scheduler`/`workers` and closed."""
    from hoexp.parallel import close_client, open_client
    from hoexp.reports.fig10 import fig10

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HoexpError(f"{out}: cannot create the report folder ({exc})") from None
    own = client is None
    client = client or open_client(scheduler, workers)
    try:
        result = fit_all(paths, tables=tables, x_response=x_response, client=client, progress=progress, log=log)
    finally:
        if own:
            close_client(client)
    rows = result["runs"] + result["averages"]
    if not rows:
        raise HoexpError("nothing could be fitted:" + "".join(f"\n  {f}: {m}" for f, m in result["errors"][:20]))
    write_fits(out / "fits.csv", rows)
    means = table4(rows)
    write_table4(out / "table4.csv", means)
    fig10(per_subject(rows), means, out / "fig10_parameters.png")
    if plan_out is not None:
        text, first = _plan_yaml_of(rows)
        Path(plan_out).write_text(fitted_plan_text(text, means, source=first), encoding="utf-8")
        result["plan_out"] = str(plan_out)
    result["table4"] = means
    return result
