"""A study's recommended c applied to recordings: ``hoexp analyze --c-from STUDY_DIR [--fn F_N]``.

:func:`c_from_study` reads ``recommended_c.json`` of a finished study, picks one noise level —
the ``--fn`` given, else the F_n that fitted the experiment best on average over the conditions
(``r2.csv`` of the study's last call with ``--experiment``) — and returns the c of its interval
that ``hoexp analyze`` reports the selection at: the geometric mean of the lower and the upper
bound (:func:`hoexp.montecarlo.recommend.recommended_interval`). The recordings must have been
made with the study's Kc and plan (the fingerprint of every section the simulation depends on);
anything else is refused with one line.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from hoexp.errors import HoexpError, RecordingError
from hoexp.montecarlo.compare import best_f_n
from hoexp.montecarlo.simulate import average_runs_of, f_n_key
from hoexp.montecarlo.study import grid_dict, plan_fingerprint

__all__ = ["c_from_study", "check_recordings", "describe", "selection_lines", "study_c", "write_c_from"]


def _read_json(path: Path, what: str, prefix: str) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise HoexpError(f"{prefix}: {what}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise HoexpError(f"{prefix}: {path.name} is unreadable ({exc})") from None
    if not isinstance(data, dict):
        raise HoexpError(f"{prefix}: {path.name} is not a JSON object")
    return data


def _best_from_r2(path: Path, prefix: str) -> float | None:
    """The F_n of the highest mean r^2 over the conditions in ``r2.csv`` (None without one)."""
    if not path.exists():
        return None
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [dict(condition=r["condition"], f_n=float(r["f_n"]), r2=float(r["r2"])) for r in csv.DictReader(fh)]
    except (OSError, KeyError, ValueError) as exc:
        raise HoexpError(f"{prefix}: r2.csv is unreadable ({exc})") from None
    return best_f_n(rows).get("mean")


def study_c(study, *, f_n: float | None = None) -> dict:
    """The recommended c of a study folder at one F_n.

    Parameters
    ----------
    study : path
        A folder written by ``hoexp montecarlo`` (``study.json``, ``recommended_c.json``).
    f_n : float, optional
        The noise level; default: the best on average against the experiment (``r2.csv``).

    Returns
    -------
    dict
        ``c, f_n, f_n_from, lower, upper, lower_ci, upper_ci, upper_at_sweep_end, study, kc,
        plan_name, plan_fingerprint, average_runs, grid, negative_conditions,
        positive_conditions, midpoint``.

    Raises
    ------
    HoexpError
        One line: not a study folder, no or a broken ``recommended_c.json``, no F_n to choose
        (lists the available ones), an F_n the study does not have, an empty interval.
    """
    folder = Path(study)
    prefix = f"--c-from {study}"
    if not folder.is_dir():
        raise HoexpError(f"{prefix}: no such study folder")
    meta = _read_json(folder / "study.json", "not a Monte Carlo study folder (no study.json)", prefix)
    rec = _read_json(
        folder / "recommended_c.json",
        "the study has no recommended_c.json yet; run its 'hoexp montecarlo' command again with "
        f"--out {study} (nothing is recomputed) to write it",
        prefix,
    )
    intervals = rec.get("intervals")
    if not isinstance(intervals, list) or not intervals or "kc" not in meta:
        raise HoexpError(f"{prefix}: recommended_c.json or study.json lacks its intervals or Kc")
    if rec.get("kc") != meta.get("kc") or rec.get("plan_fingerprint") != meta.get("plan_fingerprint"):
        raise HoexpError(f"{prefix}: recommended_c.json does not belong to this study.json (Kc or plan differ)")
    available = ", ".join(f"{e['f_n']:g}" for e in intervals)
    if f_n is None:
        f_n = _best_from_r2(folder / "r2.csv", prefix)
        if f_n is None:
            raise HoexpError(
                f"{prefix}: the study has no comparison with an experiment (r2.csv) to choose the noise "
                f"level from; give --fn (available: {available})"
            )
        f_n_from = "the best F_n on average over the conditions against the experiment (r2.csv)"
    else:
        f_n_from = "--fn"
    entry = next((e for e in intervals if f_n_key(e["f_n"]) == f_n_key(f_n)), None)
    if entry is None:
        raise HoexpError(f"{prefix}: the study has no F_n = {f_n:g} (available: {available})")
    if entry.get("c") is None:
        usable = ", ".join(f"{e['f_n']:g}" for e in intervals if e.get("c") is not None) or "none"
        why = entry.get("note") or "no interval"
        raise HoexpError(
            f"{prefix}: no recommended c at F_n = {f_n:g} ({why}); F_n with a non-empty interval: {usable}"
        )
    return dict(
        c=float(entry["c"]),
        f_n=float(entry["f_n"]),
        f_n_from=f_n_from,
        lower=entry["lower"],
        upper=entry["upper"],
        lower_ci=entry.get("lower_ci"),
        upper_ci=entry.get("upper_ci"),
        upper_at_sweep_end=bool(entry.get("upper_at_sweep_end")),
        n_realizations=entry.get("n_realizations"),
        study=str(folder.resolve()),
        kc=float(meta["kc"]),
        plan_name=meta.get("plan_name"),
        plan_fingerprint=meta.get("plan_fingerprint"),
        average_runs=average_runs_of(meta),
        grid=meta.get("grid"),
        negative_conditions=rec.get("negative_conditions"),
        positive_conditions=rec.get("positive_conditions"),
        midpoint=rec.get("midpoint"),
    )


def check_recordings(info: dict, paths) -> list:
    """The plans of the completed measurement runs among `paths`, each checked against the study.

    Raises
    ------
    HoexpError
        If a recording holds no readable plan, or was made with another Kc or another plan
        (the fingerprint of the sections the simulation depends on) than the study's.
    """
    from hoexp.plan import parse_plan
    from hoexp.recording import read_run
    from hoexp.reports.report import measurement_runs

    prefix = f"--c-from {info['study']}"
    files, _ = measurement_runs(paths)
    plans = []
    for f in files:
        try:
            md = read_run(f).metadata
            plan = parse_plan(md.get("plan_yaml") or "", source=f"{f} (recorded plan)") if md.get("plan_yaml") else None
        except (RecordingError, HoexpError):
            plan = None
        if plan is None:
            raise HoexpError(f"{prefix}: {f} holds no readable plan, so its Kc and plan cannot be checked")
        kc = float(plan.controlled_element.gain_kc)
        if kc != info["kc"]:
            raise HoexpError(
                f"{prefix}: the study simulates Kc = {info['kc']:g}, but {f} was recorded with Kc = {kc:g}; "
                "use a study of the recordings' Kc"
            )
        if plan_fingerprint(plan) != info["plan_fingerprint"]:
            raise HoexpError(
                f"{prefix}: the study was computed for another plan than {f} was recorded with (plan "
                f"{plan.name!r}; the conditions, forcing, timing, stick, platform or simulated pilot differ)"
            )
        plans.append(plan)
    return plans


def c_from_study(study, paths, *, f_n: float | None = None, grid=None) -> dict:
    """:func:`study_c` checked against the recordings `paths` (:func:`check_recordings`).

    Returns the :func:`study_c` dict plus ``plan_c_values`` (the recorded plan's c values) and
    ``grid_note`` (set when the analysis grid — `grid`, else the recorded plan's — differs from
    the study's: the recommended c then belongs to another model set).
    """
    info = study_c(study, f_n=f_n)
    plans = check_recordings(info, paths)
    info["plan_c_values"] = list(plans[0].analysis.c_values) if plans else []
    info["grid_note"] = ""
    info["notes"] = []
    if not plans:
        info["notes"].append(
            f"no hoexp recording among the inputs: the study's Kc = {info['kc']:g} and plan could not be checked "
            "against the data; its c holds only for the same task (controlled element, forcing, pilot)"
        )
    if info.get("upper_at_sweep_end"):
        info["notes"].append(
            f"the upper bound {info['upper']:g} is the end of the study's c sweep, not a measured limit: "
            "the c used depends on the sweep"
        )
    if plans or grid is not None:
        from hoexp.reports.report import grid_from_plan

        used = grid_dict(grid if grid is not None else grid_from_plan(plans[0]))
        if info.get("grid") and used != info["grid"]:
            info["grid_note"] = (
                f"the study identified on another ARX grid ({info['grid']}) than this analysis ({used}); "
                "its recommended c belongs to that grid"
            )
    return info


def describe(info: dict) -> str:
    """One line: which c, from which study and noise level, from which interval."""
    end = "+" if info.get("upper_at_sweep_end") else ""
    return (
        f"selected at c = {info['c']:g}: recommended by the Monte Carlo study {info['study']} "
        f"(Kc = {info['kc']:g}, {info['average_runs']} run(s) averaged, F_n = {info['f_n']:g} from "
        f"{info['f_n_from']}; interval {info['lower']:g} - {info['upper']:g}{end}, geometric mean)"
    )


def averaging_note(info: dict, groups: list[dict]) -> str:
    """A note when the analysed groups average another number of runs than the study's realizations
    (their noise, and so the c that separates the conditions, differ; "" if they agree)."""
    counts = sorted({int(g["n_runs"]) for g in groups if g.get("n_runs")})
    study_n = int(info.get("average_runs") or 1)
    if not counts or counts == [study_n]:
        return ""
    given = ", ".join(map(str, counts))
    return (
        f"the study identified averages of {study_n} run(s) per realization, these groups average {given} run(s): "
        f"less averaged data are noisier, so compare like with like (`hoexp montecarlo --average-runs {counts[-1]}`)"
    )


def write_c_from(out, info: dict) -> Path:
    """``c_from.json`` in the analysis report folder: the c used and where it came from."""
    path = Path(out) / "c_from.json"
    data = {k: v for k, v in info.items() if k != "plan_c_values"}
    data["text"] = describe(info)
    path.write_text(json.dumps(data, indent=1), encoding="utf-8")
    return path


def selection_lines(groups: list[dict], c: float) -> list[str]:
    """Per subject and condition average of an analysis: the model selected at `c`."""
    lines = [f"selection at c = {c:g} (run averages):"]
    for g in groups:
        sel = next((s for s in g["selected"] if abs(s["c"] - c) < 1e-9), None)
        if sel is None:
            continue
        orders = "({n_a},{n_be},{n_bx},{n_ke},{n_kx})".format(**sel)
        lines.append(
            f"  subject {g['subject']} {g['condition']}: orders {orders}, VAF {sel['VAF']:.1f} %, "
            f"H_px {'yes' if sel['has_output_response'] else 'no'}"
        )
    return lines
