"""How many times faster than real time a headless session runs (issue 2's goal: >= 200x).

Run on one core:

    taskset -c 1 .venv/bin/python benchmarks/bench_session.py [--plan roggenkamper2016_yaw] [--subject 3]

Reports the simulated run time (all ticks of all runs), the wall time of the session (imports
the one-off numba compilation and the remnant-gain computation excluded), their ratio,
and the per-tick cost with and without recording. :func:`tick_us`, :func:`recorded_tick_us`
and :func:`session_speed` are also what ``benchmarks/run.py`` measures.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def tick_us(plan, condition: str, repeat: int = 1, timer=time.perf_counter) -> float:
    """Fast-clock cost of one tick without recording, us (min over `repeat` whole runs, compiled; `timer`:
    wall time by default, or e.g. :func:`time.process_time`)."""
    from hoexp.sim.clock import FastClock, run_ticks
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.sim.tick import TrackingLoop

    loop = TrackingLoop(plan, condition)
    src = ModelPilotSource(plan, condition, k_n=1.0)
    plat = PlatformModel(plan.platform, plan.timing.dt_s)
    run_ticks(loop, src, plat, FastClock(), lambda s: None, n_ticks=100)  # compile once
    best = float("inf")
    for _ in range(repeat):
        t0 = timer()
        run_ticks(loop, src, plat, FastClock(), lambda s: None)
        best = min(best, timer() - t0)
    return best / loop.n_ticks * 1e6


def recorded_tick_us(plan_arg: str, condition: str, repeat: int = 1, timer=time.perf_counter) -> float:
    """Fast-clock cost of one tick of a recorded run (:func:`~hoexp.experiment.run.execute_run` to a
    new MCAP file: tick, sink, quality watch, writer), us (min over `repeat` runs, compiled)."""
    from hoexp.experiment.headless import load_plan_arg
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource

    path, plan, text, sha = load_plan_arg(plan_arg)
    source = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, 0.15))
    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat + 1):  # the first run loads the compiled kernels
            spec = RunSpec(plan, text, sha, "bench", condition, "measurement", i + 1)
            platform = PlatformModel(plan.platform, plan.timing.dt_s)
            t0 = timer()
            result = execute_run(spec, os.path.join(tmp, f"run{i}.mcap"), source, platform)
            if i:
                best = min(best, (timer() - t0) / result.ticks)
    return best * 1e6


def session_speed(plan_arg: str, subject: str) -> dict:
    """Run one headless session into a temporary folder.

    Returns
    -------
    dict
        ``runs``, ``ticks``, ``simulated_s`` (simulated run time, s), ``wall_s`` (session wall time, s)
        and ``cpu_s`` (this process's CPU time for the whole call, s).
    """
    from hoexp.experiment.headless import headless_session
    from hoexp.plan import load_plan, resolve_plan_path

    plan = load_plan(resolve_plan_path(plan_arg))
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = time.process_time()
        session, wall = headless_session(plan_arg, subject, tmp, log=lambda s: None)
        cpu = time.process_time() - cpu0
        progress, _ = session.progress()
    runs = sum(len(p.training_rms) + len(p.measurement_rms) for p in progress)
    ticks = runs * plan.timing.n_ticks
    return dict(runs=runs, ticks=ticks, simulated_s=ticks * plan.timing.dt_s, wall_s=wall, cpu_s=cpu)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", default="roggenkamper2016_yaw")
    ap.add_argument("--subject", default="3")
    args = ap.parse_args()

    from hoexp.plan import load_plan, resolve_plan_path

    plan = load_plan(resolve_plan_path(args.plan))
    us = tick_us(plan, plan.condition_order(args.subject)[0])
    s = session_speed(args.plan, args.subject)
    print(
        f"plan {plan.name}, subject {args.subject}: {s['runs']} runs, {s['ticks']} ticks = {s['simulated_s']:.1f} s simulated"
    )
    print(f"session wall time {s['wall_s']:.2f} s -> {s['simulated_s'] / s['wall_s']:.0f}x real time")
    print(f"per tick: {us:.1f} us without recording, {s['wall_s'] / s['ticks'] * 1e6:.1f} us with recording")


if __name__ == "__main__":
    main()
