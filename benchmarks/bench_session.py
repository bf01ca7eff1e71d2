"""How many times faster than real time a headless session runs (issue 2's goal: >= 200x).

Run on one core:

    taskset -c 1 .venv/bin/python benchmarks/bench_session.py [--plan roggenkamper2016_yaw] [--subject 3] [--repeat 3]

Reports the simulated run time (all ticks of all runs), the wall time of the session (imports
and the one-off numba compilation excluded, remnant-gain computation included), their ratio,
and the per-tick cost with and without recording. The tick alone (no recording, the first
condition of the subject's order) is timed `--repeat` times and reported as min / median: the
machine is shared, so the minimum is the figure to compare.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", default="roggenkamper2016_yaw")
    ap.add_argument("--subject", default="3")
    ap.add_argument("--repeat", type=int, default=3, help="runs of the tick alone (min and median reported)")
    args = ap.parse_args()

    from hoexp.experiment.headless import headless_session
    from hoexp.plan import load_plan, resolve_plan_path
    from hoexp.sim.clock import FastClock, run_ticks
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.sim.tick import TrackingLoop

    plan = load_plan(resolve_plan_path(args.plan))
    c = plan.condition_order(args.subject)[0]
    loop = TrackingLoop(plan, c)
    src = ModelPilotSource(plan, c, k_n=1.0)
    plat = PlatformModel(plan.platform, plan.timing.dt_s)
    run_ticks(loop, src, plat, FastClock(), lambda s: None, n_ticks=100)  # compile once
    tick_us = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        run_ticks(loop, src, plat, FastClock(), lambda s: None)
        tick_us.append((time.perf_counter() - t0) / loop.n_ticks * 1e6)
    tick_us.sort()

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        session, wall = headless_session(args.plan, args.subject, tmp, log=lambda s: None)
        progress, _ = session.progress()
    runs = sum(len(p.training_rms) + len(p.measurement_rms) for p in progress)
    ticks = runs * plan.timing.n_ticks
    simulated = ticks * plan.timing.dt_s
    print(f"plan {plan.name}, subject {args.subject}: {runs} runs, {ticks} ticks = {simulated:.1f} s simulated")
    print(f"session wall time {wall:.2f} s -> {simulated / wall:.0f}x real time")
    print(
        f"per tick ({c}): {tick_us[0]:.1f} us without recording (min of {len(tick_us)}, median "
        f"{tick_us[len(tick_us) // 2]:.1f}), {wall / ticks * 1e6:.1f} us with recording (session)"
    )


if __name__ == "__main__":
    main()
