"""The Monte Carlo study: tasks, per-realization storage, resumption, Dask (paper Sec. III.C, IV.B).

A study is every (condition, F_n, realization) of a :class:`StudySpec`. One task simulates a
block of realizations of one condition and F_n as one batch (:func:`run_block`) and identifies
each on the ARX grid. Every realization's result is one small JSON file

    <out>/results/<condition>/fn<F_n>/r<index>_s<seed>.json

written atomically (temporary file, then rename) by the client as tasks finish, so an
interrupted study leaves only complete files and resumes by skipping them; the summary tables
and figures are rebuilt from the files. ``<out>/study.json`` records what the results depend
on (plan fingerprint, Kc, ARX grid, number of averaged runs) and the simulated pilot's
parameters per condition; a folder holding results of another Kc, grid, plan or
``--average-runs`` is refused rather than mixed.

With ``average_runs = N > 1`` every realization is the sample-by-sample average of N runs of
the same condition and F_n with independent remnants (seeds :func:`run_seeds`), identified once,
as the experiment's subject averages are (:func:`hoexp.reports.report.analyze_average`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoexp.analysis.grid import ArxGrid
from hoexp.analysis.identification import identify
from hoexp.errors import HoexpError, UsageError
from hoexp.montecarlo.simulate import average_runs_of, f_n_key, run_seeds, simulate_block
from hoexp.plan import Plan
from hoexp.reports.report import C_SWEEP
from hoexp.sim.closed_loop import remnant_gain

__all__ = [
    "DEFAULT_F_NS",
    "SELECTED_C",
    "StudySpec",
    "make_spec",
    "missing_realizations",
    "result_path",
    "run_block",
]

DEFAULT_F_NS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
"""The paper's six noise intensity levels."""
SELECTED_C = (1.0, 3.0, 5.0, 10.0)
"""Penalties at which each realization's selected orders are stored."""
MAX_AVERAGE_RUNS = 50
"""Largest ``--average-runs`` (a plan has at most 50 runs)."""


@dataclass(frozen=True)
class StudySpec:
    """What to simulate and how to identify it.

    Attributes
    ----------
    plan : Plan
        The plan with the study's Kc applied.
    conditions : tuple of str
    f_ns : tuple of float
    realizations : int
        Realizations per condition and F_n (indices ``0 .. realizations - 1``).
    seed : int
        Study seed (see :func:`hoexp.montecarlo.simulate.realization_seed`).
    grid : ArxGrid
    k_n : dict
        Remnant intensity K_n per ``(condition, f_n)``.
    block_size : int
        Realizations simulated as one batch in one task.
    average_runs : int
        Runs averaged sample by sample into each realization before its identification (1: the
        paper's single runs).
    """

    plan: Plan
    conditions: tuple[str, ...]
    f_ns: tuple[float, ...]
    realizations: int
    seed: int
    grid: ArxGrid
    k_n: dict = field(repr=False)
    block_size: int = 20
    average_runs: int = 1

    @property
    def kc(self) -> float:
        return float(self.plan.controlled_element.gain_kc)

    @property
    def total(self) -> int:
        return len(self.conditions) * len(self.f_ns) * self.realizations


def make_spec(
    plan: Plan,
    *,
    conditions=None,
    f_ns=None,
    realizations: int = 100,
    seed: int | None = None,
    grid: ArxGrid | None = None,
    block_size: int = 20,
    average_runs: int = 1,
) -> StudySpec:
    """Check the study's settings against the plan and compute K_n for every (condition, F_n).

    Parameters
    ----------
    plan : Plan
        Plan with a ``simulated_pilot`` section and the study's Kc (see ``with_kc``).
    conditions : sequence of str, optional
        Default: all conditions of the plan.
    f_ns : sequence of float, optional
        Default: :data:`DEFAULT_F_NS`.
    realizations : int
    seed : int, optional
        Default: the plan's seed.
    grid : ArxGrid, optional
        Default: the paper's 43,680-model grid.
    block_size : int
    average_runs : int
        Runs averaged into each realization (1 to :data:`MAX_AVERAGE_RUNS`).

    Raises
    ------
    HoexpError
        Unknown condition (names the allowed ones), F_n outside [0, 1) or not reachable in a
        condition's loop, no simulated pilot, non-positive counts, `average_runs` out of range.
    """
    if plan.simulated_pilot is None:
        raise HoexpError(f"plan {plan.name!r} has no simulated_pilot section; the Monte Carlo study needs one")
    allowed = list(plan.conditions)
    conditions = tuple(conditions or allowed)
    bad = [c for c in conditions if c not in plan.conditions]
    if bad:
        raise HoexpError(
            f"--conditions: unknown condition(s) {', '.join(bad)} in plan {plan.name!r} (allowed: {', '.join(allowed)})"
        )
    if len(set(conditions)) != len(conditions):
        raise UsageError(f"--conditions: a condition is listed twice: {', '.join(conditions)}")
    f_ns = tuple(DEFAULT_F_NS if f_ns is None else f_ns)
    if not f_ns:
        raise UsageError("--fn: give at least one noise intensity F_n")
    for f in f_ns:
        if not (isinstance(f, (int, float)) and math.isfinite(f) and 0 <= f < 1):
            raise UsageError(f"--fn: F_n = {f} must be a number in [0, 1) (F_n = var(n) / var(u))")
    f_ns = tuple(sorted({f_n_key(f) / 1e6 for f in f_ns}))
    if int(realizations) < 1 or int(block_size) < 1:
        raise UsageError(f"--realizations {realizations} and the block size {block_size} must be >= 1")
    if isinstance(average_runs, bool) or not (
        isinstance(average_runs, (int, np.integer)) and 1 <= average_runs <= MAX_AVERAGE_RUNS
    ):
        raise UsageError(
            f"--average-runs {average_runs}: give a whole number of runs from 1 to {MAX_AVERAGE_RUNS} "
            "(1: single runs, as the paper simulates; 5: the experiment's five measurement runs)"
        )
    seed = plan.seed if seed is None else int(seed)
    if seed < 0:
        raise UsageError(f"--seed {seed}: the seed must be >= 0")
    k_n = {}
    for c in conditions:
        for f in f_ns:
            try:
                k_n[(c, f)] = remnant_gain(plan, c, f)
            except ValueError as exc:
                raise HoexpError(f"--fn {f:g}: {exc}") from None
    return StudySpec(
        plan, conditions, f_ns, int(realizations), seed, grid or ArxGrid(), k_n, int(block_size), int(average_runs)
    )


def plan_fingerprint(plan: Plan) -> str:
    """SHA-256 of everything in the plan that the simulation depends on (Kc included).

    Names, descriptions, the design and the plan's default F_n do not enter.
    """
    keep = ("conditions", "forcing", "timing", "controlled_element", "stick", "platform", "simulated_pilot")
    data = plan.model_dump(mode="json", include=set(keep))
    data["simulated_pilot"]["remnant"].pop("f_n", None)
    for c in data["conditions"].values():
        c.pop("description", None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def grid_dict(grid: ArxGrid) -> dict:
    return {k: list(getattr(grid, k)) for k in ("n_a", "n_be", "n_ke", "n_bx", "n_kx")}


def result_path(out, condition: str, f_n: float, realization: int, seed: int) -> Path:
    """Where one realization's result lives."""
    name = f"r{int(realization):04d}_s{int(seed)}.json"
    return Path(out) / "results" / condition / f"fn{f_n_key(f_n) / 1e6:g}" / name


def _finite(v: float):
    return v if math.isfinite(v) else "inf"


def _identify_one(signals, i: int, grid: ArxGrid) -> dict:
    ident = identify(signals.u[i], signals.e[i], signals.x[i], signals.fs_hz, grid=grid)
    selected = []
    for c in SELECTED_C:
        m = ident.selected(c)
        selected.append(
            dict(
                c=c,
                orders=[m.n_a, m.n_be, m.n_bx, m.n_ke, m.n_kx],
                d=m.d,
                VAF=round(float(m.VAF), 6),
                has_output_response=bool(m.has_output_response),
            )
        )
    c_lo, _, rows = ident.selection_breakpoints()
    tab = ident.models
    envelope = [
        [float(lo), *(int(tab[r][k]) for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx")), round(float(tab[r]["VAF"]), 6)]
        for lo, r in zip(c_lo, rows)
    ]
    return dict(
        n_models=int(ident.size),
        N=int(ident.N),
        critical_c=_finite(float(ident.critical_c)),
        selected=selected,
        envelope=envelope,
        output_response=ident.output_response(C_SWEEP).astype(int).tolist(),
        vaf=np.round(ident.vaf(C_SWEEP), 4).tolist(),
    )


def run_block(
    plan: Plan,
    grid: ArxGrid,
    condition: str,
    f_n: float,
    k_n: float,
    seed: int,
    realizations,
    fingerprint: str,
    average_runs: int = 1,
) -> list[dict]:
    """One task: simulate `realizations` of one condition and F_n as a batch, identify each.

    With ``average_runs = N > 1`` the batch holds N runs per realization (seeds
    :func:`~hoexp.montecarlo.simulate.run_seeds`); each realization's N windows are averaged
    sample by sample and the average is identified once. Runs on a Dask worker (or in-process).
    Returns one JSON-ready dict per realization; a realization whose identification fails
    carries an ``error`` message instead of results.
    """
    realizations = [int(r) for r in realizations]
    n_runs = int(average_runs)
    seeds = [run_seeds(seed, condition, f_n, r, n_runs) for r in realizations]
    t0 = time.perf_counter()
    runs = simulate_block(plan, condition, k_n, [s for per in seeds for s in per])
    sig = runs.averaged(n_runs)
    sim_s = (time.perf_counter() - t0) / len(realizations)
    f_runs = runs.f_n_measured.reshape(len(realizations), n_runs)
    f_avg = sig.f_n_measured
    out = []
    for i, r in enumerate(realizations):
        head = dict(
            condition=condition,
            f_n=f_n,
            k_n=float(k_n),
            kc=float(plan.controlled_element.gain_kc),
            realization=r,
            seed=int(seed),
            entropy=[int(v) for v in seeds[i][0].entropy],
            plan_name=plan.name,
            plan_fingerprint=fingerprint,
            grid_size=int(grid.size),
            average_runs=n_runs,
            # per run var(n)/var(u) (the mean over the runs if several), and of the averaged data
            f_n_measured=round(float(np.mean(f_runs[i])), 6),
            f_avg_measured=round(float(f_avg[i]), 6),
            rms_e_deg=round(float(np.sqrt(np.mean(sig.e[i] ** 2))), 6),
            simulate_s=round(sim_s, 6),
        )
        if n_runs > 1:
            head["f_n_measured_runs"] = [round(float(v), 6) for v in f_runs[i]]
        t1 = time.perf_counter()
        try:
            head.update(_identify_one(sig, i, grid))
        except (ValueError, np.linalg.LinAlgError) as exc:
            head["error"] = f"{condition} F_n={f_n:g} realization {r}: identification failed: {exc}"
        head["identify_s"] = round(time.perf_counter() - t1, 6)
        out.append(head)
    return out


def write_json_atomic(path: Path, data: dict) -> None:
    """Write `data` as JSON to `path` through a temporary file and a rename (never half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, separators=(",", ":"), sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)  # a reader (or a resumed study) never sees a half-written file


def _study_metadata(spec: StudySpec) -> dict:
    return dict(
        plan_name=spec.plan.name,
        plan_fingerprint=plan_fingerprint(spec.plan),
        kc=spec.kc,
        grid=grid_dict(spec.grid),
        grid_size=spec.grid.size,
        average_runs=spec.average_runs,
        c_sweep=dict(start=float(C_SWEEP[0]), stop=float(C_SWEEP[-1]), n=int(C_SWEEP.size)),
        # the operator the study simulates (e.g. a plan fitted by `hoexp fit --plan-out`)
        pilot_parameters={c: spec.plan.simulated_pilot.parameters[c].model_dump(mode="json") for c in spec.conditions},
    )


def prepare_folder(spec: StudySpec, out) -> Path:
    """Create `out` with its ``study.json``, or check that an existing one matches the study.

    Raises
    ------
    HoexpError
        If the folder cannot be created or holds results of another plan, Kc or ARX grid.
    """
    out = Path(out)
    meta = _study_metadata(spec)
    path = out / "study.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
        if path.exists():
            old = json.loads(path.read_text(encoding="utf-8"))
            old["average_runs"] = average_runs_of(old)  # folders of single runs written before the option
            for key, what in (
                ("kc", "Kc"),
                ("plan_fingerprint", "plan (Table 4, forcing, timing, platform)"),
                ("grid", "ARX grid"),
                ("average_runs", "number of averaged runs (--average-runs)"),
            ):
                if old.get(key) != meta[key]:
                    raise HoexpError(
                        f"{out}: this folder holds results computed with another {what} "
                        f"({old.get(key)!r} instead of {meta[key]!r}); use another --out"
                    )
        else:
            write_json_atomic(path, meta)
        for stale in out.glob("results/*/*/.*.tmp"):  # left by a process killed mid-write
            stale.unlink()
    except OSError as exc:
        raise HoexpError(f"{out}: cannot use the study folder ({exc})") from None
    except json.JSONDecodeError as exc:
        raise HoexpError(f"{path}: not a study metadata file ({exc}); use another --out") from None
    return out


def missing_realizations(spec: StudySpec, out) -> list[tuple[str, float, int]]:
    """The (condition, F_n, realization) of the study without a result file in `out`."""
    return [
        (c, f, r)
        for c in spec.conditions
        for f in spec.f_ns
        for r in range(spec.realizations)
        if not result_path(out, c, f, r, spec.seed).exists()
    ]


def block_tasks(spec: StudySpec, todo) -> list[tuple]:
    """The missing (condition, F_n, realization) triples as :func:`run_block` arguments, a block per task."""
    by_level: dict[tuple[str, float], list[int]] = {}
    for c, f, r in todo:
        by_level.setdefault((c, f), []).append(r)
    fp = plan_fingerprint(spec.plan)
    tasks = []
    for (c, f), rs in by_level.items():
        for i in range(0, len(rs), spec.block_size):
            block = rs[i : i + spec.block_size]
            tasks.append((spec.plan, spec.grid, c, f, spec.k_n[(c, f)], spec.seed, block, fp, spec.average_runs))
    return tasks
