"""``hoexp study PLAN --recordings ROOT --out DIR``: the results section in one command."""

from __future__ import annotations

from pathlib import Path

from hoexp.cli.common import parse_c_values, parse_grid, plan_arg
from hoexp.errors import ExitStatus, UsageError

STAGE_NAMES = ("analyze", "fit", "montecarlo")


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "study",
        help="the results section in one command: analyze, fit, Monte Carlo and one self-contained report.html",
        description="Analyse the recordings (Figs. 6-8, the repeated-measures ANOVA of the critical c), fit the "
        "operator model (Fig. 10, Table 4, the fitted plan), run the Monte Carlo study of the fitted plan against "
        "the recordings (Fig. 9, Table 5, the recommended c) and write DIR/report.html. Every stage reuses what "
        "is finished and valid: a second call finishes in seconds (docs/study.md). Needs the optional part 'stats'.",
    )
    plan_arg(
        p, "the plan the recordings were made with: a YAML file or a shipped plan's name, e.g. roggenkamper2016_yaw"
    )
    p.add_argument(
        "--recordings",
        required=True,
        metavar="ROOT",
        help="the recordings folder (ROOT/<plan>/<subject>/... or a folder of one plan's recordings)",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="study folder: analysis/, fit/, montecarlo/, report.html"
    )
    p.add_argument(
        "--skip",
        default=None,
        metavar="STAGE,...",
        help="stages not to run, comma-separated from analyze, fit, montecarlo (the report shows what a "
        "finished earlier call left of them)",
    )
    p.add_argument(
        "--montecarlo-from",
        default=None,
        metavar="STUDY_DIR",
        help="use this finished `hoexp montecarlo` folder as it is instead of running the Monte Carlo stage",
    )
    p.add_argument(
        "--realizations",
        type=int,
        default=100,
        metavar="N",
        help="Monte Carlo realizations per condition and F_n, >= 1 (default: %(default)s)",
    )
    p.add_argument(
        "--fn",
        default=None,
        metavar="LIST",
        help="Monte Carlo remnant intensities F_n, comma-separated, each in [0, 1) (default: 0.05,0.1,...,0.3)",
    )
    p.add_argument("--kc", type=float, default=None, metavar="KC", help="Monte Carlo Kc (default: the plan's)")
    p.add_argument(
        "--average-runs",
        type=int,
        default=1,
        metavar="N",
        help="Monte Carlo: identify the average of N runs per realization (default 1: single runs, as the paper)",
    )
    p.add_argument("--seed", type=int, default=None, metavar="N", help="Monte Carlo study seed (default: the plan's)")
    p.add_argument(
        "--hpx-conditions",
        default=None,
        metavar="C1,C2,...",
        help="conditions whose output response must be found up to the recommended c (default: motion and k_px > 0)",
    )
    p.add_argument(
        "--grid",
        default=None,
        metavar="SPEC",
        help="ARX order grid of the analysis and the Monte Carlo, e.g. 'n_a=1-7,n_be=1-8,n_ke=0-12,n_bx=0-5,n_kx=0-9' "
        "(default: the plan's)",
    )
    p.add_argument(
        "--c", default=None, metavar="LIST", help="mBIC penalties c of the analysis tables (default: the plan's)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: all cores); not with --scheduler",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler (extra 'cluster'; default: a local Dask cluster if Dask is "
        "installed, else a local process pool)",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show progress bars (the stage lines stay)")
    p.set_defaults(func=cmd_study, extra="stats")


def _list(text):
    return [t.strip() for t in text.split(",") if t.strip()] if text else None


def cmd_study(args) -> int:
    from hoexp.study.run import StudyOptions, run_study

    skip = set(_list(args.skip) or [])
    if bad := skip - set(STAGE_NAMES):
        raise UsageError(f"--skip {args.skip}: {', '.join(sorted(bad))} is no stage (analyze, fit, montecarlo)")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: give at least 1")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers and --scheduler exclude each other (the scheduler has its own workers)")
    if args.realizations < 1:
        raise UsageError(f"--realizations {args.realizations}: give at least 1")
    if args.montecarlo_from and "montecarlo" in skip:
        raise UsageError("--montecarlo-from and --skip montecarlo exclude each other")
    try:
        f_ns = [float(v) for v in _list(args.fn)] if args.fn else None
    except ValueError:
        raise UsageError(f"--fn {args.fn!r}: give comma-separated numbers in [0, 1), e.g. 0.1,0.15") from None
    opts = StudyOptions(
        skip=skip,
        montecarlo_from=Path(args.montecarlo_from) if args.montecarlo_from else None,
        realizations=args.realizations,
        f_ns=f_ns,
        kc=args.kc,
        average_runs=args.average_runs,
        seed=args.seed,
        grid=parse_grid(args.grid),
        c_values=parse_c_values(args.c),
        hpx_conditions=_list(args.hpx_conditions),
        scheduler=args.scheduler,
        workers=args.workers,
        progress=not args.no_progress,
    )
    summary = run_study(args.plan, args.recordings, args.out, opts, log=lambda m: print(m, flush=True))
    rec = (summary["stages"].get("montecarlo") or {}).get("recommended")
    if rec:
        print(f"recommended c = {rec['c']:g} (interval {rec['lower']:g} - {rec['upper']:g}, F_n = {rec['f_n']:g})")
    times = ", ".join(
        f"{name} {e.get('status')} {e.get('call_s', 0.0):.1f} s" for name, e in summary["stages"].items() if e
    )
    print(f"study: {times}; report {summary['report_seconds']:.1f} s; total {summary['seconds']:.1f} s")
    print(f"report: {Path(summary['report']).resolve()}")
    errors = [
        err
        for e in summary["stages"].values()
        if e and e.get("record")
        for err in e["record"]["info"].get("errors", [])
    ]
    for err in errors[:20]:
        print(f"  error: {err}")
    return ExitStatus.PARTIAL if errors else ExitStatus.OK
