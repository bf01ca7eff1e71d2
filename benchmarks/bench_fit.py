"""Benchmark of ``hoexp fit``'s operator-model fit on one measurement run.

Usage::

    .venv/bin/python benchmarks/bench_fit.py [--repeat 5] [--condition C3] [--f-n 0.15]

Dataset: the paper plan's simulated pilot in the closed loop (Table 4 operator of
``--condition``, remnant at ``F_n``), the whole record at 100 Hz (8 s run-in as pre-roll,
81.92 s window). Measured on one core (thread pools set to 1 before numpy is imported): wall
time of :func:`hoexp.analysis.opfit.prepare` + :func:`~hoexp.analysis.opfit.fit_operator` +
the coloured-residual bounds (min and median of ``--repeat`` calls); the target is <= 3 s.
:func:`fit_record` and :func:`fit_once` are also what ``benchmarks/run.py`` measures.
"""

from __future__ import annotations

import argparse
import os
import sys

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

PAPER_PLAN = os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "experiment_plans", "roggenkamper2016_yaw.yaml"
)


def fit_record(condition: str = "C3", f_n: float = 0.15):
    """One simulated run of the paper plan: ``(plan, rec, first, end)``, ``rec`` = (u, e, x) x ticks, deg."""
    from hoexp.plan import load_plan
    from hoexp.sim.clock import FastClock, run_ticks
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.sim.tick import TrackingLoop

    plan = load_plan(PAPER_PLAN)
    loop = TrackingLoop(plan, condition)
    src = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, f_n), seed=1)
    first, end = loop.window
    rec = np.empty((3, end))

    def sink(s):
        rec[:, s.k] = s.u[0], s.e[0], s.x[0]

    run_ticks(loop, src, PlatformModel(plan.platform, plan.timing.dt_s), FastClock(), sink, n_ticks=end)
    return plan, rec, first, end


def fit_once(plan, condition: str, rec, first: int, end: int):
    """``prepare`` + ``fit_operator`` + the coloured-residual bounds of one run: ``(fit, summary)``."""
    from hoexp.analysis.opfit import fit_operator, prepare
    from hoexp.analysis.opfit_ci import fit_summary
    from hoexp.reports.opfit import plan_x_response

    xr = plan_x_response(plan, condition)
    data = prepare(*rec[:2], rec[2] if xr else None, 100.0, start=first, end=end, washout=xr or (1, 0))
    fit = fit_operator(data)
    return fit, fit_summary(fit, 100.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=5, help="timed fits (default 5)")
    p.add_argument("--condition", default="C3", help="condition of the paper plan (default C3)")
    p.add_argument("--f-n", type=float, default=0.15, help="remnant intensity F_n (default 0.15)")
    args = p.parse_args()

    cond = args.condition
    plan, rec, first, end = fit_record(cond, args.f_n)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        fit, summary = fit_once(plan, cond, rec, first, end)
        times.append(time.perf_counter() - t0)
    print(
        f"condition {cond}, F_n {args.f_n}, {end} samples ({end - first} in the window), {fit.nfev} model evaluations"
    )
    print(
        "  " + ", ".join(f"{k} {summary[k]:.4g} [{summary[k + '_lo']:.4g}, {summary[k + '_hi']:.4g}]" for k in fit.keys)
    )
    print(
        f"fit time per run: min {min(times):.2f} s, median {np.median(times):.2f} s over {len(times)} (target <= 3 s)"
    )


if __name__ == "__main__":
    main()
