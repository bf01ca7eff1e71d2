"""``hoexp fit``: the operator-model fit (paper Sec. III.C, Appendix A) with 95 % bounds."""

from __future__ import annotations

from pathlib import Path

from hoexp.cli.analysis import add_dataset_args, add_table_args, table_spec
from hoexp.errors import ExitStatus, UsageError


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit the precision operator model (Table 4's seven parameters) with 95 %% bounds, Table 4 and Fig. 10",
        description="Fit H_pe = K_pe (T_L s + 1) e^(-tau_e s) H_nm and H_px = K_px s e^(-tau_x s) H_nm to every "
        "completed measurement run and every subject x condition run average (output error, continuous delays, "
        "95 % bounds corrected for coloured residuals; docs/fit.md): fits.csv, table4.csv (means over subjects), "
        "Fig. 10, and with --plan-out a plan whose simulated pilot is this lab's mean operator.",
    )
    add_dataset_args(p, "reports/fit")
    p.add_argument(
        "--plan-out",
        default=None,
        metavar="FILE",
        help="write a copy of the recordings' plan whose simulated_pilot.parameters are the fitted means "
        "(for `hoexp montecarlo FILE`)",
    )
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local worker processes (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    add_table_args(p)
    p.add_argument(
        "--x-response",
        default=None,
        metavar="none|direct|washout:K_MF,OMEGA_MF",
        help="for tables: what the output response acts on: none (error response only), direct (x_p = x) or "
        "washout:K_MF,OMEGA_MF (x_p = K_MF s/(s + OMEGA_MF) x, rad/s) (default: direct if the table has x, "
        "else none; recordings: as their plan defines it)",
    )
    p.set_defaults(func=cmd_fit)


def cmd_fit(args) -> int:
    from hoexp.reports.opfit import parse_x_response
    from hoexp.reports.opfit_report import fit_paths

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: give at least 1")
    result = fit_paths(
        args.paths,
        Path(args.out),
        scheduler=args.scheduler,
        workers=args.workers,
        tables=table_spec(args),
        x_response=parse_x_response(args.x_response),
        plan_out=args.plan_out,
        progress=not args.no_progress,
    )
    training = [p for p, why in result["skipped"] if why == "a training run"]
    if training:
        print(f"  skipped {len(training)} training runs")
    for path, why in result["skipped"]:
        if why != "a training run":
            print(f"  skipped {path}: {why}")
    for path, msg in result["errors"]:
        print(f"  error: {path}: {msg}")
    if "plan_out" in result:
        print(f"fitted plan: {Path(result['plan_out']).resolve()}")
    print(f"report: {Path(args.out).resolve()}")
    return ExitStatus.PARTIAL if result["errors"] else ExitStatus.OK
