"""``hoexp montecarlo PLAN ...``: argument parsing and the command .

    hoexp montecarlo experiment_plans/roggenkamper2016_yaw.yaml \\
        [--conditions C0,C3] [--fn 0.05,0.1] [--realizations 100] [--seed S] [--kc 10] \\
        [--average-runs N] [--hpx-conditions C2,C3] [--grid n_a=1-7,...] \\
        [--workers N | --scheduler ADDRESS] [--out DIR] [--experiment PATH ...]
"""

from __future__ import annotations

import time
from pathlib import Path

from hoexp.cli.common import parse_grid
from hoexp.errors import ExitStatus, UsageError

__all__ = ["add_parsers", "add_montecarlo_command", "cmd_montecarlo", "default_out"]


def add_montecarlo_command(subparsers) -> None:
    """Add the ``montecarlo`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "montecarlo",
        help="offline Monte Carlo study of the simulated pilot (paper Fig. 9, Table 5)",
        description="Simulate closed-loop runs of the simulated pilot per condition and noise intensity F_n, "
        "identify each with the ARX/mBIC engine and summarise (fig9.csv, realizations.csv, fig9.png). "
        "Results are stored per realization: an interrupted study resumes, a finished one is not "
        "recomputed.",
    )
    p.add_argument(
        "plan", metavar="PLAN", help="plan file (YAML) or the name of a shipped plan, e.g. roggenkamper2016_yaw"
    )
    p.add_argument(
        "--conditions",
        default=None,
        metavar="C1,C2,...",
        help="comma-separated conditions (default: all of the plan's)",
    )
    p.add_argument(
        "--fn",
        default=None,
        metavar="LIST",
        help="comma-separated remnant intensities F_n, each in [0, 1) (default: 0.05,0.1,0.15,0.2,0.25,0.3)",
    )
    p.add_argument(
        "--realizations",
        type=int,
        default=100,
        metavar="N",
        help="realizations per condition and F_n, >= 1 (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=None, metavar="N", help="study seed, >= 0 (default: the plan's seed)")
    p.add_argument(
        "--kc",
        type=float,
        default=None,
        metavar="KC",
        help="controlled-element gain Kc (default: the plan's controlled_element.gain_kc)",
    )
    p.add_argument(
        "--average-runs",
        type=int,
        default=1,
        metavar="N",
        help="identify the sample-by-sample average of N runs per realization (independent remnants), as the "
        "experiment averages a subject's measurement runs (default 1: single runs, as the paper)",
    )
    p.add_argument(
        "--hpx-conditions",
        default=None,
        metavar="C1,C2,...",
        help="conditions whose output response must still be found (>= 95 %%) up to the recommended c "
        "(default: those with motion and k_px > 0)",
    )
    p.add_argument(
        "--grid",
        default=None,
        metavar="SPEC",
        help="ARX order grid, e.g. 'n_a=1-7,n_be=1-8,n_ke=0-12,n_bx=0-5,n_kx=0-9' "
        "(default: the plan's, 43,680 models for the paper plan)",
    )
    p.add_argument(
        "--block-size",
        type=int,
        default=20,
        metavar="N",
        help="realizations simulated as one batch per task, >= 1 (default: %(default)s)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: all cores; 0: run in this process); not with --scheduler",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--out", default=None, metavar="DIR", help="study folder (default: reports/montecarlo/<plan>-kc<Kc>[-avg<N>])"
    )
    p.add_argument(
        "--experiment",
        nargs="+",
        default=None,
        metavar="PATH",
        help="recorded sessions (files or folders) to compare with: r^2 per condition and F_n",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.set_defaults(func=cmd_montecarlo)


add_parsers = add_montecarlo_command


def _split(text: str | None) -> list[str] | None:
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    return items or None


def _f_ns(text: str | None):
    items = _split(text)
    if items is None:
        return None
    try:
        return [float(v) for v in items]
    except ValueError:
        raise UsageError(f"--fn {text!r}: give comma-separated numbers in [0, 1), e.g. 0.05,0.1,0.15") from None


def default_out(plan_name: str, kc: float, average_runs: int = 1) -> Path:
    """``reports/montecarlo/<plan>-kc<Kc>``, ``-avg<N>`` appended for averaged runs: Kc and N are part of the name."""
    tail = f"-avg{average_runs}" if average_runs > 1 else ""
    return Path("reports") / "montecarlo" / f"{plan_name}-kc{kc:g}{tail}"


def cmd_montecarlo(args) -> int:
    """Run the command; returns the exit status (:attr:`~hoexp.errors.ExitStatus.PARTIAL` if some identifications failed)."""
    from hoexp.montecarlo.recommend import condition_roles
    from hoexp.montecarlo.report import montecarlo
    from hoexp.montecarlo.simulate import with_kc
    from hoexp.montecarlo.study import make_spec
    from hoexp.plan import load_plan, resolve_plan_path
    from hoexp.reports.report import grid_from_plan

    if args.workers is not None and args.workers < 0:
        raise UsageError(f"--workers {args.workers}: give 0 (in this process) or a positive number")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers and --scheduler exclude each other (the scheduler has its own workers)")
    plan = with_kc(load_plan(resolve_plan_path(args.plan)), args.kc)
    grid = parse_grid(args.grid) or grid_from_plan(plan)
    spec = make_spec(
        plan,
        conditions=_split(args.conditions),
        f_ns=_f_ns(args.fn),
        realizations=args.realizations,
        seed=args.seed,
        grid=grid,
        block_size=args.block_size,
        average_runs=args.average_runs,
    )
    positive = _split(args.hpx_conditions)
    condition_roles(spec.plan, spec.conditions, positive)  # a bad --hpx-conditions fails now
    out = Path(args.out) if args.out else default_out(plan.name, spec.kc, spec.average_runs)
    if args.experiment:
        missing = [p for p in args.experiment if not Path(p).exists()]
        if missing:
            raise UsageError(f"--experiment: no such file or folder: {', '.join(missing)}")
    print(
        f"Monte Carlo study of {plan.name}: Kc = {spec.kc:g}, conditions {', '.join(spec.conditions)}, "
        f"F_n {', '.join(f'{f:g}' for f in spec.f_ns)}, {spec.realizations} realizations each"
        + (f" (each the average of {spec.average_runs} runs)" if spec.average_runs > 1 else "")
        + f", seed {spec.seed}, {grid.size} ARX models per identification -> {out}",
        flush=True,
    )
    t0 = time.perf_counter()
    rep = montecarlo(
        spec,
        out,
        experiment_paths=args.experiment,
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not args.no_progress,
        positive=positive,
    )
    wall = time.perf_counter() - t0
    run = rep.run
    print(
        f"{run.existing} realizations were stored already, {run.computed} computed in {run.wall_s:.1f} s "
        f"(command {wall:.1f} s)"
    )
    if run.identify_s:
        per = sum(run.identify_s) / len(run.identify_s)
        sim = sum(run.simulate_s) / len(run.simulate_s)
        print(f"per realization on a worker: identification {per:.3f} s, simulation {sim * 1000:.1f} ms")
    if rep.experiment:
        rec = sorted({k for e in rep.experiment.values() for k in e["kc"] if k is not None})
        if rec and rec != [spec.kc]:
            print(
                f"note: the experiment was recorded with Kc = {', '.join(f'{k:g}' for k in rec)}, "
                f"the study simulates Kc = {spec.kc:g}"
            )
    print()
    print(rep.text())
    errors = [r["error"] for r in rep.results if "error" in r]
    for msg in errors:
        print(f"  error: {msg}")
    print(f"\nreport: {out.resolve()}")
    return ExitStatus.PARTIAL if errors else ExitStatus.OK
