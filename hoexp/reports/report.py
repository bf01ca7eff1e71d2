"""Analysis of recorded runs: per-run and run-averaged identification, tables and JSON.

:func:`analyze_recording` identifies one recording (the measurement window of e, x, u at the
tick rate) and returns a JSON-ready summary. :func:`analyze_paths` takes files or folders,
analyses every completed measurement run (on Dask), identifies the run-averaged data of each
subject and condition as the paper does (its Figs. 6 and 8 use the average of the five
measurement runs), and writes ``runs.csv``, ``conditions.csv``, one JSON per run and the
figures into the report folder.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from hoexp.analysis.grid import ArxGrid
from hoexp.analysis.identification import Identification, identify
from hoexp.errors import HoexpError, RecordingError
from hoexp.plan import Plan, parse_plan
from hoexp.plan.names import SAFE_NAME

C_SWEEP = np.round(np.arange(0.0, 60.0 + 1e-9, 0.1), 10)
"""The dense c sweep stored with every result (figures; the exact critical c is separate)."""


def grid_from_plan(plan: Plan) -> ArxGrid:
    g = plan.analysis.grid
    return ArxGrid(
        **{k: range(getattr(g, k).low, getattr(g, k).high + 1) for k in ("n_a", "n_be", "n_ke", "n_bx", "n_kx")}
    )


def _plan_of(run) -> Plan | None:
    text = run.metadata.get("plan_yaml") or ""
    try:
        return parse_plan(text, source=f"{run.path} (recorded plan)") if text else None
    except HoexpError:
        return None


def _finite(v: float):
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf") if not math.isnan(v) else None


def summarize(ident: Identification, c_values, *, fc=None) -> dict:
    """JSON-ready summary of one identification: critical c, selection at `c_values`, sweep."""
    selected = []
    for c in c_values:
        m = ident.selected(c)
        selected.append(
            dict(
                c=float(c),
                n_a=m.n_a,
                n_be=m.n_be,
                n_bx=m.n_bx,
                n_ke=m.n_ke,
                n_kx=m.n_kx,
                d=m.d,
                V=m.V,
                VAF=m.VAF,
                has_output_response=m.has_output_response,
                a=m.a.tolist(),
                b_e=m.b_e.tolist(),
                b_x=m.b_x.tolist(),
            )
        )
    c_lo, c_hi, rows = ident.selection_breakpoints()
    out = dict(
        n_models=int(ident.size),
        N=int(ident.N),
        fs_hz=float(ident.fs_hz),
        critical_c=_finite(float(ident.critical_c)),
        selected=selected,
        sweep=dict(
            c=C_SWEEP.tolist(),
            output_response=ident.output_response(C_SWEEP).astype(int).tolist(),
            vaf=np.round(ident.vaf(C_SWEEP), 6).tolist(),
        ),
        envelope=[
            dict(c_from=float(lo), orders=[int(ident.models[r][k]) for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx")])
            for lo, r in zip(c_lo, rows)
        ],
    )
    if fc is not None:
        out["fc"] = dict(
            omega=fc.omega.tolist(), H_pe=[[z.real, z.imag] for z in fc.H_pe], H_px=[[z.real, z.imag] for z in fc.H_px]
        )
    return out


def window_signals(run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, e, x) of the measurement window; RecordingError if the window is incomplete."""
    w = run.window()
    plan = _plan_of(run)
    expected = plan.timing.n_window if plan else None
    n = len(w["u"])
    if n == 0 or (expected is not None and n != expected):
        raise RecordingError(
            f"{run.path}: the measurement window has {n} samples"
            + (f", the plan needs {expected}" if expected else "")
            + "; the run is incomplete"
        )
    return w["u"], w["e"], w["x"]


def _fc(plan: Plan | None, u, e, x, fs_hz):
    if plan is None:
        return None
    from hoexp.analysis.fc import fc_estimates

    try:
        return fc_estimates(
            u,
            e,
            x,
            fs_hz,
            [s.n for s in plan.forcing.target],
            [s.n for s in plan.forcing.disturbance],
            plan.timing.measurement_window_s,
        )
    except (ValueError, np.linalg.LinAlgError):
        return None


def _settings(plan, grid, c_values) -> tuple[float, ArxGrid, list[float]]:
    """Sample rate, grid and c values of an identification: as given, else the plan's, else the
    schema's defaults (a recording whose plan cannot be read)."""
    from hoexp.plan import Analysis

    fs = float(plan.timing.tick_rate_hz) if plan else 100.0
    grid = grid or (grid_from_plan(plan) if plan else ArxGrid())
    return fs, grid, list(c_values or (plan.analysis if plan else Analysis()).c_values)


def analyze_recording(path, *, grid: ArxGrid | None = None, c_values=None) -> dict:
    """Identify one recorded run. Raises RecordingError (naming the file) for a bad file."""
    from hoexp.recording import read_run

    run = read_run(path)
    plan = _plan_of(run)
    u, e, x = window_signals(run)
    fs, grid, c_values = _settings(plan, grid, c_values)
    ident = identify(u, e, x, fs, grid=grid)
    md = run.metadata
    head = dict(
        file=str(path),
        plan_name=md.get("plan_name"),
        plan_sha256=md.get("plan_sha256"),
        subject=md.get("subject"),
        condition=md.get("condition"),
        run_id=md.get("run_id"),
        run_kind=md.get("run_kind"),
        seed=md.get("seed"),
        complete=run.complete,
        rms_e_deg=float(np.sqrt(np.mean(e**2))),
        quality=run.quality,
        quality_details=(run.end_event or {}).get("quality"),
    )
    return {**head, **summarize(ident, c_values, fc=_fc(plan, u, e, x, fs))}


def analyze_average(paths, *, grid: ArxGrid | None = None, c_values=None) -> dict:
    """Identify the run-averaged window of several runs of one subject and condition.

    The forcing functions repeat exactly in every run, so averaging the time traces keeps
    the operator's response to them and divides the remnant's variance by the run count.
    """
    from hoexp.recording import read_run

    runs = [read_run(p) for p in paths]
    sig = [window_signals(r) for r in runs]
    u, e, x = (np.mean([s[i] for s in sig], axis=0) for i in range(3))
    plan = _plan_of(runs[0])
    fs, grid, c_values = _settings(plan, grid, c_values)
    ident = identify(u, e, x, fs, grid=grid)
    md = runs[0].metadata
    head = dict(
        files=[str(p) for p in paths],
        plan_name=md.get("plan_name"),
        subject=md.get("subject"),
        condition=md.get("condition"),
        n_runs=len(runs),
        rms_e_deg=float(np.sqrt(np.mean(e**2))),
    )
    return {**head, **summarize(ident, c_values, fc=_fc(plan, u, e, x, fs))}


def measurement_runs(paths) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The completed measurement runs among `paths` (files or folders), and the skipped ones."""
    from hoexp.experiment.run import parse_run_id
    from hoexp.recording import expand_paths, read_run

    keep, skipped = [], []
    latest: dict[tuple, tuple[int, Path]] = {}
    for p in expand_paths(paths):
        if p.name.endswith(".recovered.mcap"):
            skipped.append((p, "recovered copy of an interrupted run"))
            continue
        try:
            run = read_run(p)
        except RecordingError as exc:
            skipped.append((p, str(exc)))
            continue
        end = run.end_event or {}
        if run.metadata.get("run_kind") != "measurement":
            skipped.append((p, f"a {run.metadata.get('run_kind')} run"))
        elif not run.complete or end.get("status") != "completed":
            why = f": {end['reason']}" if end.get("reason") else ""  # an abort's reason (the operator's, a signal)
            skipped.append((p, f"not a completed run (status {end.get('status', 'unknown')}{why})"))
        else:
            # A slot recorded again (the operator repeated it) counts once: its latest attempt.
            # The slot's identity includes the plan (name and fingerprint): runs of two plans never collapse.
            md = run.metadata
            parsed = parse_run_id(str(md.get("run_id", "")))
            kind, index, attempt = parsed if parsed else (str(p), 0, 1)
            slot = (md.get("plan_name"), md.get("plan_sha256"), md.get("subject"), md.get("condition"), kind, index)
            if slot in latest:
                held_attempt, held = latest[slot]
                if held_attempt == attempt:  # two files of one run (a copy?): keep the first, name both
                    skipped.append(
                        (
                            p,
                            f"the same run (plan {md.get('plan_name')}, subject {md.get('subject')}, "
                            f"{md.get('condition')}, {md.get('run_id')}) as {held}",
                        )
                    )
                    continue
                newer, older = ((attempt, p), held) if attempt > held_attempt else ((held_attempt, held), p)
                skipped.append((older, f"superseded by a later attempt at the same run: {newer[1]}"))
                if newer[1] is held:
                    continue
            latest[slot] = (attempt, p)
    keep = sorted(p for _, p in latest.values())
    return keep, skipped


def safe_stem(*parts) -> str:
    """A file stem from metadata values; anything unsafe is replaced by a hash."""
    text = "_".join(str(p) for p in parts)
    if all(SAFE_NAME.match(str(p) or "") for p in parts):
        return text
    return "run_" + hashlib.sha256(text.encode()).hexdigest()[:16]


def write_tables(out: Path, runs: list[dict], groups: list[dict]) -> None:
    """``runs.csv`` (one row per run) and ``conditions.csv`` (one per subject and condition)."""
    # every c of any result (runs of plans with other c values, tables with the default ones): a
    # column per c in the order first met, blank where a result lacks it
    c_values = list(dict.fromkeys(s["c"] for r in list(runs) + list(groups) for s in r["selected"]))

    def rows(items, keys):
        for r in items:
            row = {k: r.get(k) for k in keys}
            row["critical_c"] = r["critical_c"]
            for s in r["selected"]:
                tag = f"c{s['c']:g}"
                row[f"{tag}_orders"] = "({n_a},{n_be},{n_bx},{n_ke},{n_kx})".format(**s)
                row[f"{tag}_vaf"] = round(s["VAF"], 3)
                row[f"{tag}_output_response"] = int(s["has_output_response"])
            yield row

    for name, items, keys in (
        ("runs.csv", runs, ["subject", "condition", "run_id", "rms_e_deg", "quality", "file"]),
        ("conditions.csv", groups, ["subject", "condition", "n_runs", "rms_e_deg"]),
    ):
        fields = keys + ["critical_c"] + [f"c{c:g}_{k}" for c in c_values for k in ("orders", "vaf", "output_response")]
        with open(out / name, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=fields)
            w.writeheader()
            for row in rows(items, keys):
                w.writerow(row)


def group_by_subject_condition(results: list[dict]) -> dict[tuple[str, str, str], list[str]]:
    """The files of each (plan, subject, condition): the runs averaged together."""
    groups: dict[tuple[str, str, str], list[str]] = defaultdict(list)
    for r in results:
        groups[(str(r.get("plan_name")), str(r["subject"]), str(r["condition"]))].append(r["file"])
    return dict(sorted(groups.items()))


def write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")
    tmp.replace(path)  # a reader never sees a half-written file
