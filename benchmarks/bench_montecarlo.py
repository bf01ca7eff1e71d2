"""Cost of the Monte Carlo study (issue 5's goal: the paper's full study in under 15 minutes).

    .venv/bin/python benchmarks/bench_montecarlo.py                 # one-core costs + extrapolation
    .venv/bin/python benchmarks/bench_montecarlo.py --full          # ... then run the full study
    .venv/bin/python benchmarks/bench_montecarlo.py --full --kc 4 --out reports/montecarlo/bench-kc4

One core (this process, threads pinned to 1): the closed-loop simulation of one block of
realizations as one batch (per run, for several batch sizes) and the identification of one
realization on the paper's 43,680-model grid (numba already compiled). From these the study's
wall time on W workers is extrapolated as total * (t_sim + t_id) / W. ``--full`` then runs the
paper's study (5 conditions x 6 F_n x 100 realizations) with ``hoexp.montecarlo.montecarlo`` on a
local Dask cluster of ``--workers`` processes into a fresh folder (unless ``--out`` holds one:
then it resumes) and reports the measured wall time, cluster start-up included.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")


def one_core(plan, condition: str, f_n: float, repeats: int, batches=(1, 5, 20, 50), timer=time.perf_counter) -> dict:
    """Simulation per run (s, min of 3 per batch size in `batches`) and identification (s, min and
    median of `repeats`) of one realization on one core, timed by `timer`; also what ``benchmarks/run.py`` measures."""
    from hoexp.analysis import ArxGrid, identify
    from hoexp.montecarlo import realization_seed, simulate_block
    from hoexp.sim.closed_loop import remnant_gain

    k_n = remnant_gain(plan, condition, f_n)
    sim = {}
    for b in batches:
        seeds = [realization_seed(1, condition, f_n, r) for r in range(b)]
        simulate_block(plan, condition, k_n, seeds[:1])  # load compiled kernels
        times = []
        for _ in range(3):
            t0 = timer()
            sig = simulate_block(plan, condition, k_n, seeds)
            times.append(timer() - t0)
        sim[b] = min(times) / b
    grid = ArxGrid()
    identify(sig.u[0], sig.e[0], sig.x[0], sig.fs_hz, grid=grid)  # compile / load the cache
    ids = []
    for i in range(repeats):
        t0 = timer()
        identify(sig.u[i % sig.u.shape[0]], sig.e[i % sig.u.shape[0]], sig.x[i % sig.u.shape[0]], sig.fs_hz, grid=grid)
        ids.append(timer() - t0)
    return dict(
        sim_per_run=sim,
        id_min=min(ids),
        id_median=statistics.median(ids),
        grid_size=grid.size,
        ticks=plan.timing.n_run_in + plan.timing.n_window,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="roggenkamper2016_yaw")
    ap.add_argument("--repeats", type=int, default=10, help="identifications timed on one core")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--full", action="store_true", help="run the paper's full study and time it")
    ap.add_argument("--kc", type=float, default=None)
    ap.add_argument("--realizations", type=int, default=100)
    ap.add_argument("--out", default=None, help="study folder of --full (default: a temporary folder)")
    ap.add_argument("--experiment", nargs="+", default=None, help="recordings to compare with (--full)")
    args = ap.parse_args()

    from hoexp.montecarlo import DEFAULT_F_NS, make_spec, montecarlo, with_kc
    from hoexp.plan import load_plan, resolve_plan_path

    plan = with_kc(load_plan(resolve_plan_path(args.plan)), args.kc)
    m = one_core(plan, "C3", 0.15, args.repeats)
    print(f"plan {plan.name}, Kc = {plan.controlled_element.gain_kc:g}, {os.cpu_count()} cores")
    print(
        f"simulation of one run ({m['ticks']} ticks) on one core, per run: "
        + ", ".join(f"batch {b}: {t * 1000:.1f} ms" for b, t in m["sim_per_run"].items())
    )
    print(
        f"identification ({m['grid_size']} models) on one core: min {m['id_min']:.3f} s, median {m['id_median']:.3f} s"
    )
    n = len(plan.conditions) * len(DEFAULT_F_NS) * args.realizations
    per = m["id_median"] + m["sim_per_run"][20]
    print(
        f"extrapolated: {n} realizations x {per:.3f} s = {n * per:.0f} s on one core, "
        f"{n * per / args.workers:.0f} s on {args.workers} workers"
    )
    if not args.full:
        return
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.mkdtemp(prefix="hoexp-mc-bench-")
        out = tmp
    try:
        spec = make_spec(plan, realizations=args.realizations)
        t0 = time.perf_counter()
        rep = montecarlo(spec, out, n_workers=args.workers, experiment_paths=args.experiment)
        wall = time.perf_counter() - t0
        run = rep.run
        print(
            f"full study: {run.computed} computed ({run.existing} already stored) in {wall:.1f} s wall "
            f"({wall / 60:.1f} min; study loop {run.wall_s:.1f} s) on {args.workers} workers"
        )
        if run.computed:
            ids = run.identify_s
            print(
                f"per realization on a worker: identification mean {statistics.mean(ids):.3f} s "
                f"(median {statistics.median(ids):.3f} s), simulation mean "
                f"{statistics.mean(run.simulate_s) * 1000:.1f} ms; wall per realization "
                f"{run.wall_s / run.computed * 1000:.1f} ms = {run.wall_s / run.computed * args.workers:.3f} "
                f"worker-s"
            )
        print()
        print(rep.text())
        print(f"\nreport: {out}")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
