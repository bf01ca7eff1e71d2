"""``hoexp study``: the results section stage by stage — analyze, fit, Monte Carlo — and the report.

Folders under the study folder ``OUT``::

    analysis/     hoexp analyze of the recordings: Figs. 6-8, runs.csv, conditions.csv, stats.json
    fit/          hoexp fit: fits.csv, table4.csv, Fig. 10, fitted_plan.yaml (this lab's mean operator)
    montecarlo/   hoexp montecarlo of the fitted plan against the recordings: Fig. 9, r2.csv (Table 5),
                  recommended_c.json
    report.html   everything above in one self-contained file (:mod:`hoexp.study.html`)
    study.json    the stages of the last call: reused or computed, seconds, what they depended on

Every stage is resumable (:mod:`hoexp.study.stages`): a finished stage whose inputs, settings
and upstream outputs are unchanged is reused, so a second call finishes in seconds. The pool /
Dask client is opened only when a stage has work, and shared by the stages.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from hoexp import __version__
from hoexp.errors import HoexpError, PlanError
from hoexp.study.stages import check_folder, clear_stage, recordings_fingerprint, valid_record, write_record

__all__ = ["StudyOptions", "run_study", "STAGES"]

STAGES = ("analyze", "fit", "montecarlo")
# rough seconds per item on one worker, for the first time-left estimate (later ones are scaled by
# what the finished stages took): an identification of 43,680 models with reading the run, a fit,
# a Monte Carlo realization (simulation + identification)
PER_ITEM_S = {"analyze": 0.3, "fit": 0.9, "montecarlo": 0.25}


@dataclass
class StudyOptions:
    skip: set = field(default_factory=set)
    montecarlo_from: Path | None = None
    realizations: int = 100
    f_ns: list | None = None
    kc: float | None = None
    average_runs: int = 1
    seed: int | None = None
    grid: object = None  # ArxGrid, or None for the plan's
    c_values: list | None = None
    hpx_conditions: list | None = None
    scheduler: str | None = None
    workers: int | None = None
    progress: bool = True


class _Client:
    """The shared pool / Dask client, opened at the first stage that has work."""

    def __init__(self, scheduler, workers):
        self.scheduler, self.workers, self.client = scheduler, workers, None

    def get(self):
        if self.client is None:
            from hoexp.parallel import open_client

            self.client = open_client(self.scheduler, self.workers)
        return self.client

    def n_workers(self) -> int:
        return self.workers or os.cpu_count() or 1

    def close(self):
        if self.client is not None:
            from hoexp.parallel import close_client

            close_client(self.client)


def _dur(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min" if s < 5400 else f"{s / 3600:.1f} h"


class _Progress:
    """One line per stage: what it does and the time left (first from PER_ITEM_S, then scaled)."""

    def __init__(self, items: dict[str, int], workers: int, log):
        self.items, self.workers, self.log, self.scale = items, workers, log, 1.0
        self.todo = [s for s in STAGES if items.get(s)]

    def skip(self, stage: str) -> None:
        """A stage that is reused: no time left for it."""
        if stage in self.todo:
            self.todo.remove(stage)

    def estimate(self, stage: str) -> float:
        return self.scale * PER_ITEM_S[stage] * self.items.get(stage, 0) / self.workers

    def start(self, i: int, stage: str, what: str) -> float:
        left = sum(self.estimate(s) for s in self.todo)
        self.log(f"[{i}/3] {stage:<10} {what}: about {_dur(self.estimate(stage))} (study: about {_dur(left)} left)")
        return time.perf_counter()

    def done(self, i: int, stage: str, t0: float) -> float:
        took = time.perf_counter() - t0
        if stage in self.todo:
            predicted = self.estimate(stage)
            self.todo.remove(stage)
            if predicted > 0:
                self.scale *= min(max(took / predicted, 0.2), 5.0)
        self.log(f"[{i}/3] {stage:<10} done in {took:.1f} s")
        return took


def _measurement_count(root: Path) -> tuple[int, int]:
    """Measurement-run files and subject x condition folders under `root` (for the estimate only)."""
    files = [p for p in root.rglob("measurement-*.mcap") if not p.name.endswith(".recovered.mcap")]
    return len(files), len({p.parent for p in files})


def _grid_key(grid):
    if grid is None:
        return None
    from hoexp.montecarlo.study import grid_dict

    return grid_dict(grid)


def run_study(plan_arg: str, recordings, out, opts: StudyOptions, *, log=print) -> dict:
    """Run or reuse each stage, write ``report.html`` and ``study.json``; returns the study summary."""
    from hoexp.plan import load_plan, plan_sha256, resolve_plan_path

    plan_path = resolve_plan_path(plan_arg)
    plan = load_plan(plan_path)
    sha = plan_sha256(plan_path)
    root = Path(recordings)
    if not root.is_dir():
        raise HoexpError(f"--recordings {root}: no such folder")
    if (root / plan.name).is_dir():  # the recordings root of several plans: this plan's folder
        root = root / plan.name
    fp = recordings_fingerprint(root)
    if not fp["files"]:
        raise HoexpError(f"--recordings {root}: no recordings (*.mcap) there")
    out = Path(out)
    for name in ("analysis", "fit", "montecarlo"):
        check_folder(out / name, name)
    out.mkdir(parents=True, exist_ok=True)
    n_meas, n_groups = _measurement_count(root)
    mc_items = 0
    if "montecarlo" not in opts.skip and opts.montecarlo_from is None:
        from hoexp.montecarlo.study import DEFAULT_F_NS

        n_f = len(opts.f_ns or DEFAULT_F_NS)
        mc_items = len(plan.conditions) * n_f * opts.realizations
    items = {s: 0 if s in opts.skip else n_meas + n_groups for s in ("analyze", "fit")}
    items["montecarlo"] = mc_items
    pool = _Client(opts.scheduler, opts.workers)
    progress = _Progress(items, pool.n_workers(), log)
    base = dict(hoexp=__version__, recordings=fp, plan_sha256=sha)
    summary = dict(
        plan=dict(name=plan.name, path=str(plan_path), sha256=sha), recordings=str(root), out=str(out), stages={}
    )
    t_all = time.perf_counter()
    try:
        summary["stages"]["analyze"] = _analyze(1, root, out / "analysis", base, opts, pool, progress, plan.name, sha)
        summary["stages"]["fit"] = _fit(2, root, out / "fit", base, opts, pool, progress, plan_path)
        summary["stages"]["montecarlo"] = _montecarlo(3, root, out, base, opts, pool, progress, plan_path)
    finally:
        pool.close()
    for entry in summary["stages"].values():  # study.json names the outputs' count, stage.json lists them
        if entry.get("record"):
            rec = dict(entry["record"])
            rec["outputs"] = len(rec.get("outputs") or {})
            entry["record"] = rec
    summary["seconds"] = round(time.perf_counter() - t_all, 3)
    from hoexp.study.html import write_report

    t0 = time.perf_counter()
    summary["report"] = str(write_report(out, summary, opts))
    summary["report_seconds"] = round(time.perf_counter() - t0, 3)
    tmp = out / "study.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1, default=str), encoding="utf-8")
    os.replace(tmp, out / "study.json")
    return summary


def _reused(i, stage, rec, log, why="reused") -> dict:
    log(f"[{i}/3] {stage:<10} {why} (finished {rec['finished']} in {rec['seconds']:.1f} s)")
    return dict(status="reused" if why == "reused" else "skipped", seconds=rec["seconds"], record=rec, call_s=0.0)


def _skipped(i, stage, folder: Path, progress) -> dict:
    from hoexp.study.stages import STAGE_FILE

    progress.skip(stage)
    try:
        rec = json.loads((folder / STAGE_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        progress.log(f"[{i}/3] {stage:<10} skipped (--skip); nothing of it in {folder}")
        return dict(status="skipped", record=None, call_s=0.0)
    return _reused(i, stage, rec, progress.log, why="skipped (--skip), earlier outputs kept")


def _analyze(i, root, folder, base, opts, pool, progress, plan_name, sha) -> dict:
    from hoexp.reports.pipeline import analyze_paths

    key = dict(base, stage="analyze", grid=_grid_key(opts.grid), c_values=opts.c_values)
    if "analyze" in opts.skip:
        return _skipped(i, "analyze", folder, progress)
    if (rec := valid_record(folder, key)) is not None:
        progress.skip("analyze")
        return _reused(i, "analyze", rec, progress.log)
    clear_stage(folder)
    t0 = progress.start(i, "analyze", f"ARX/mBIC identification of {progress.items['analyze']} runs and averages")
    res = analyze_paths(
        [root], folder, grid=opts.grid, c_values=opts.c_values, client=pool.get(), progress=opts.progress, log=None
    )
    plans = sorted({(str(r.get("plan_name")), str(r.get("plan_sha256"))) for r in res["runs"]})
    if plans != [(plan_name, sha)]:
        found = ", ".join(f"{n} ({s[:12]})" for n, s in plans)
        raise HoexpError(
            f"{root}: the measurement runs are of the plan(s) {found}, not of {plan_name} ({sha[:12]}): give the plan "
            "the recordings were made with, or a folder of its recordings only"
        )
    took = progress.done(i, "analyze", t0)
    info = dict(
        runs=len(res["runs"]),
        groups=len(res["groups"]),
        errors=[f"{f}: {m}" for f, m in res["errors"]],
        skipped=len(res["skipped"]),
        runs_per_cell={f"{g['subject']}/{g['condition']}": g["n_runs"] for g in res["groups"]},
    )
    from hoexp.reports.stats_report import stats_lines

    for line in stats_lines(res["stats"]):
        progress.log(f"      {line}")
    return dict(status="computed", record=write_record(folder, "analyze", key, took, info), call_s=took)


def _fit(i, root, folder, base, opts, pool, progress, plan_path) -> dict:
    from hoexp.reports.opfit_report import fit_paths, fitted_plan_text

    key = dict(base, stage="fit")
    if "fit" in opts.skip:
        return _skipped(i, "fit", folder, progress)
    if (rec := valid_record(folder, key)) is not None:
        progress.skip("fit")
        return _reused(i, "fit", rec, progress.log)
    clear_stage(folder)
    t0 = progress.start(i, "fit", f"operator-model fits of {progress.items['fit']} runs and averages")
    res = fit_paths([root], folder, client=pool.get(), progress=opts.progress, log=None)
    info = dict(fits=len(res["runs"]) + len(res["averages"]), errors=[f"{f}: {m}" for f, m in res["errors"]])
    try:
        text = fitted_plan_text(Path(plan_path).read_text(encoding="utf-8"), res["table4"], source=str(plan_path))
        (folder / "fitted_plan.yaml").write_text(text, encoding="utf-8")
    except (HoexpError, PlanError) as exc:
        info["fitted_plan_error"] = str(exc)
        progress.log(f"      note: {exc}; the Monte Carlo simulates the plan's own operators")
    took = progress.done(i, "fit", t0)
    return dict(status="computed", record=write_record(folder, "fit", key, took, info), call_s=took)


def _montecarlo(i, root, out, base, opts, pool, progress, plan_path) -> dict:
    from hoexp.montecarlo.cfrom import study_c

    if opts.montecarlo_from is not None:
        folder = Path(opts.montecarlo_from)
        for name in ("study.json", "recommended_c.json", "fig9.png"):
            if not (folder / name).is_file():
                raise HoexpError(f"--montecarlo-from {folder}: no {name} there (not a finished hoexp montecarlo study)")
        progress.log(f"[{i}/3] {'montecarlo':<10} the study in {folder} is used as it is (--montecarlo-from)")
        entry = dict(status="reused", folder=str(folder), record=None, call_s=0.0, source="--montecarlo-from")
    elif "montecarlo" in opts.skip:
        entry = dict(_skipped(i, "montecarlo", out / "montecarlo", progress), folder=str(out / "montecarlo"))
        if entry["record"] is None:
            return entry
    else:
        entry = _run_montecarlo(i, root, out / "montecarlo", base, opts, pool, progress, plan_path)
    try:
        entry["recommended"] = study_c(entry["folder"], f_n=None)
    except HoexpError as exc:
        entry["recommended_error"] = str(exc)
    return entry


def _run_montecarlo(i, root, folder, base, opts, pool, progress, plan_path) -> dict:
    from hoexp.montecarlo.report import montecarlo
    from hoexp.montecarlo.simulate import with_kc
    from hoexp.montecarlo.study import make_spec
    from hoexp.plan import load_plan, plan_sha256
    from hoexp.reports.report import grid_from_plan

    fitted = folder.parent / "fit" / "fitted_plan.yaml"
    mc_plan = fitted if fitted.is_file() else Path(plan_path)
    key = dict(
        base,
        stage="montecarlo",
        plan=str(mc_plan.name),
        mc_plan_sha256=plan_sha256(mc_plan),
        realizations=opts.realizations,
        f_ns=opts.f_ns,
        kc=opts.kc,
        average_runs=opts.average_runs,
        seed=opts.seed,
        grid=_grid_key(opts.grid),
        hpx_conditions=opts.hpx_conditions,
    )
    if (rec := valid_record(folder, key)) is not None:
        progress.skip("montecarlo")
        return dict(_reused(i, "montecarlo", rec, progress.log), folder=str(folder))
    clear_stage(folder)
    plan = with_kc(load_plan(mc_plan), opts.kc)
    spec = make_spec(
        plan,
        f_ns=opts.f_ns,
        realizations=opts.realizations,
        seed=opts.seed,
        grid=opts.grid or grid_from_plan(plan),
        average_runs=opts.average_runs,
    )
    source = "the fitted plan" if mc_plan == fitted else "the plan's own operators (no fitted plan)"
    what = (
        f"{len(spec.conditions)} conditions x {len(spec.f_ns)} F_n x {spec.realizations} realizations of {source}, "
        "against the recordings"
    )
    t0 = progress.start(i, "montecarlo", what)
    rep = montecarlo(
        spec, folder, experiment_paths=[root], client=pool.get(), progress=opts.progress, positive=opts.hpx_conditions
    )
    errors = [r["error"] for r in rep.results if "error" in r]
    took = progress.done(i, "montecarlo", t0)
    info = dict(plan=str(mc_plan), source=source, kc=spec.kc, errors=errors, text=rep.text())
    rec = write_record(folder, "montecarlo", key, took, info)
    return dict(status="computed", record=rec, call_s=took, folder=str(folder))
