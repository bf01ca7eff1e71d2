"""The benchmarks of ``benchmarks/run.py``: each a function ``(Context) -> Result``.

Every benchmark times our code through its public entry points (the functions of the
``bench_*.py`` scripts) and a fixed reference of the same work (:mod:`references`) in the same
process, the two *interleaved* (ours, reference, ours, reference, ...) so that both see the same
load, and returns both with ratio = reference time / our time. Times are this process's CPU time
(:func:`time.process_time`, unless the context says wall time), the minimum over the repeats (the
least disturbed one); everything is compiled or warmed up before it is timed. The real-time
benchmark measures tick start lateness against the wall clock.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import references as ref  # noqa: E402
from harness import Result  # noqa: E402

PAPER = "roggenkamper2016_yaw"
SMOKE = "smoke"
CONDITION = "C3"
NAIVE_MODELS = 300
"""Models of the naive identification path timed (a fixed sample of the grid), extrapolated."""
LATENESS_FLOOR_MS = 0.05
"""Lateness counted as on time (Linux's default timer slack), ms: both p99s are floored here."""


class Context:
    """Settings of one run and the data several benchmarks share (made once, lazily; never timed)."""

    def __init__(self, quick: bool = False, timer: Callable[[], float] = time.process_time):
        self.quick = quick
        self.repeat = 1 if quick else 3
        """Interleaved (ours, reference) pairs per benchmark."""
        self.timer = timer
        """CPU time of this process by default (other processes on the core do not inflate it)."""

    @functools.cached_property
    def paper(self):
        from hoexp.plan import load_plan, resolve_plan_path

        return load_plan(resolve_plan_path(PAPER))

    @functools.cached_property
    def arx(self) -> dict:
        """The C3-like 100 Hz dataset of ``bench_arx.py``, its 25 Hz copy and the naive path's sample."""
        from bench_arx import dataset

        from hoexp.analysis import identify, resample

        u, e, x, _ = dataset(0)
        ident = identify(u, e, x, 100.0)  # also compiles / loads the cache
        m = ident.models
        keys = ("n_a", "n_be", "n_bx", "n_ke", "n_kx")
        orders = {tuple(int(m[k][i]) for k in keys) for i in range(len(m))}
        distinct = sorted({o if o[2] else (*o[:4], 0) for o in orders})  # n_kx is idle without B_x
        rng = np.random.default_rng(1)
        sample = [distinct[i] for i in rng.choice(len(distinct), min(NAIVE_MODELS, len(distinct)), replace=False)]
        return dict(
            data=(u, e, x), data25=resample(np.vstack([u, e, x]), 100.0), first_row=ident.first_row,
            sample=sample, n_distinct=len(distinct),
        )  # fmt: skip

    def naive_identify_s(self) -> float:
        """One timing of the naive path on the sample, extrapolated to all distinct fits of the grid, s."""
        a = self.arx
        per = ref.naive_model_s(*a["data25"], a["first_row"], a["sample"], 1, self.timer)
        return per * a["n_distinct"]


def _pairs(ours: Callable[[], float], reference: Callable[[], float], repeat: int) -> tuple[float, float]:
    """Min of `ours()` and of `reference()` over `repeat` interleaved calls (each returns its own time)."""
    a, b = [], []
    for _ in range(repeat):
        a.append(ours())
        b.append(reference())
    return min(a), min(b)


def _timed(fn: Callable[[], object], timer: Callable[[], float]) -> Callable[[], float]:
    def run() -> float:
        t0 = timer()
        fn()
        return timer() - t0

    return run


def session(ctx: Context) -> Result:
    """Headless session of the smoke plan (subject 1: 6 recorded runs), x real time."""
    from bench_session import session_speed, tick_us

    from hoexp.plan import load_plan, resolve_plan_path

    smoke = load_plan(resolve_plan_path(SMOKE))
    for c in smoke.conditions:
        tick_us(smoke, c)  # compile / load the kernels
    key = "cpu_s" if ctx.timer is time.process_time else "wall_s"
    figs = []

    def ours() -> float:
        figs.append(session_speed(SMOKE, "1"))
        return figs[-1][key] / figs[-1]["ticks"]

    def reference() -> float:
        return (
            ref.tick_us(ctx.paper, CONDITION, 1, ctx.timer) + ref.record_us(ctx.paper.timing.n_ticks, 1, ctx.timer)
        ) * 1e-6

    per_tick, ref_per_tick = _pairs(ours, reference, max(ctx.repeat - 1, 1))
    dt = smoke.timing.dt_s
    return Result(
        "session", dt / per_tick, "x real time", dt / ref_per_tick, ref_per_tick / per_tick,
        f"smoke plan, {figs[0]['runs']} runs, {figs[0]['ticks']} ticks; reference: loop + record per tick",
    )  # fmt: skip


def tick(ctx: Context) -> Result:
    """Fast-clock tick without recording, paper plan C3, one run."""
    from bench_session import tick_us

    ours, reference = _pairs(
        lambda: tick_us(ctx.paper, CONDITION, 1, ctx.timer), lambda: ref.tick_us(ctx.paper, CONDITION, 1, ctx.timer),
        ctx.repeat,
    )  # fmt: skip
    return Result("tick", ours, "us/tick", reference, reference / ours, "paper C3, one run, no recording")


def tick_recorded(ctx: Context) -> Result:
    """Fast-clock tick of a recorded run (execute_run to MCAP), paper plan C3."""
    from bench_session import recorded_tick_us

    n = ctx.paper.timing.n_ticks
    ours, reference = _pairs(
        lambda: recorded_tick_us(PAPER, CONDITION, 1, ctx.timer),
        lambda: ref.tick_us(ctx.paper, CONDITION, 1, ctx.timer) + ref.record_us(n, 1, ctx.timer),
        max(ctx.repeat - 1, 1),
    )
    return Result(
        "tick_recorded",
        ours,
        "us/tick",
        reference,
        reference / ours,
        "paper C3, one run to MCAP; reference: loop + record",
    )


def identify(ctx: Context) -> Result:
    """ARX grid identification of one dataset (43,680 models) against the naive per-model path."""
    from hoexp.analysis import identify as ident

    u, e, x = ctx.arx["data"]
    ours, reference = _pairs(_timed(lambda: ident(u, e, x, 100.0), ctx.timer), ctx.naive_identify_s, ctx.repeat)
    return Result(
        "identify", ours, "s/dataset", reference, reference / ours,
        f"bench_arx dataset; naive: {len(ctx.arx['sample'])} of {ctx.arx['n_distinct']} fits, extrapolated",
    )  # fmt: skip


def fit(ctx: Context) -> Result:
    """``hoexp fit``'s operator fit of one paper-plan run against plain least-squares fits (4 starts)."""
    from bench_fit import fit_once, fit_record

    plan, rec, first, end = fit_record(CONDITION)
    problem = ref.fit_problem(ctx.paper)
    nfev = []

    def reference() -> float:
        t, n = ref.fit_s(problem, 100.0, 1, timer=ctx.timer)
        nfev.append(n)
        return t

    ours, reference_s = _pairs(
        _timed(lambda: fit_once(plan, CONDITION, rec, first, end), ctx.timer), reference, max(ctx.repeat - 1, 1)
    )
    return Result("fit", ours, "s/run", reference_s, reference_s / ours, f"paper C3; reference: {nfev[0]} nfev")


def montecarlo(ctx: Context) -> Result:
    """One Monte Carlo realization (simulation in a batch of 4 + identification)."""
    from bench_montecarlo import one_core

    batch = 4
    ctx.arx  # noqa: B018  (the naive sample, made before the timing starts)

    def ours() -> float:
        m = one_core(ctx.paper, CONDITION, 0.15, 2, batches=(batch,), timer=ctx.timer)
        return m["sim_per_run"][batch] + m["id_min"]

    def reference() -> float:
        return ref.per_realization_s(ctx.paper, CONDITION, batch, timer=ctx.timer) + ctx.naive_identify_s()

    ours_s, reference_s = _pairs(ours, reference, max(ctx.repeat - 1, 1))
    return Result(
        "montecarlo", ours_s, "s/realization", reference_s, reference_s / ours_s,
        f"paper C3, F_n 0.15, batch {batch}; reference: loop + naive identification",
    )  # fmt: skip


def realtime(ctx: Context) -> Result:
    """p99 tick start lateness of a real-time smoke-plan run (platform process, PFD thread), against a
    plain ``time.sleep`` loop run meanwhile in another process; ratio capped at 1 (see README)."""
    from bench_realtime import measure

    from hoexp.plan import load_plan

    plan_path = str(HERE.parent / "experiment_plans" / f"{SMOKE}.yaml")
    seconds = load_plan(plan_path).timing.n_ticks * 0.01 + 3.0  # covers the run and its start
    sleeper = subprocess.Popen(
        [sys.executable, str(HERE / "references.py"), "sleep-p99", f"{seconds:.1f}"], stdout=subprocess.PIPE, text=True
    )
    try:
        m = measure(plan_path, CONDITION, None, "inprocess")
        out, _ = sleeper.communicate(timeout=seconds + 60)
    finally:
        if sleeper.poll() is None:
            sleeper.kill()
            sleeper.wait()
    if sleeper.returncode != 0:
        raise RuntimeError(f"the reference sleep loop failed (exit {sleeper.returncode})")
    reference = float(out.split()[0])
    ours = m["p99_ms"]
    ratio = min(1.0, max(reference, LATENESS_FLOOR_MS) / max(ours, LATENESS_FLOOR_MS))
    goal = "" if ours <= 1.0 else "; ABOVE the 1 ms goal"
    note = f"smoke C3, {m['late_ms'].size} ticks, {m['result'].status}, max {m['late_ms'].max():.2f} ms{goal}"
    return Result("realtime", ours, "ms p99 late", reference, ratio, note + "; reference: time.sleep loop")


BENCHMARKS: dict[str, Callable[[Context], Result]] = {
    "session": session,
    "tick": tick,
    "tick_recorded": tick_recorded,
    "identify": identify,
    "fit": fit,
    "montecarlo": montecarlo,
    "realtime": realtime,
}
"""Name -> benchmark, in run order (``realtime`` last: the only one not pinned to a core)."""

PINNED = [n for n in BENCHMARKS if n != "realtime"]

EXTRAS = {"zenoh": "station", "pygame": "station", "textual": "station", "dask": "cluster", "distributed": "cluster"}
"""Module -> the hoexp extra that installs it (for the one-line 'skipped' message)."""


def needs_extra(err: ModuleNotFoundError) -> str:
    """The one-line reason a benchmark was skipped for a missing module."""
    top = (err.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    hint = f": pip install 'hoexp[{extra}]'" if extra else ""
    return f"needs the module {top or err}{hint}"
