"""``hoexp analyze`` (batch identification of recordings) and ``hoexp analysis-service``."""

from __future__ import annotations

from pathlib import Path

from hoexp.cli.common import parse_c_values, parse_grid, serve, zenoh_args
from hoexp.errors import ExitStatus, HoexpError, UsageError

GRID_HELP = (
    "ARX order grid, e.g. 'n_a=1-7,n_be=1-8,n_ke=0-12,n_bx=0-5,n_kx=0-9' "
    "(default: the plan's, 43,680 models for the paper plan)"
)


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "analyze",
        help="ARX/mBIC identification of recorded measurement runs or of other setups' tables, with figures",
        description="Identify every completed measurement run (MCAP) and every table of another setup (CSV, MAT, "
        "Parquet with named columns, any rate >= 25 Hz; see docs/foreign-data.md), per run and averaged per "
        "subject and condition, into tables, JSON and the paper's figures.",
    )
    add_dataset_args(p, "reports/analysis")
    p.add_argument("--grid", default=None, metavar="SPEC", help=GRID_HELP)
    p.add_argument(
        "--c",
        default=None,
        metavar="LIST",
        help="mBIC penalty values c for the tables, comma-separated, each > 0, e.g. 1,3,5,10 (default: the plan's)",
    )
    p.add_argument(
        "--c-from",
        default=None,
        metavar="STUDY_DIR",
        help="add the c a Monte Carlo study recommends (its recommended_c.json; the geometric mean of the "
        "interval at --fn, else at the F_n that fitted the experiment best); the recordings must match its Kc "
        "and plan",
    )
    p.add_argument(
        "--fn", type=float, default=None, metavar="F_N", help="with --c-from: the study's noise level F_n to use"
    )
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.add_argument(
        "--exclude-below-quality",
        action="store_true",
        help="leave runs whose quality verdict is 'below quality' (the plan's quality limits) out of the "
        "subject x condition averages; they are still identified on their own and listed as skipped",
    )
    add_table_args(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        "analysis-service",
        help="analyse every recording announced on zenoh as it closes",
        description="Identifies every completed measurement run announced on zenoh as its recording closes (only "
        "files inside ROOT), writes its report to OUT and publishes a summary (or the error) on zenoh; at start it "
        "catches up on runs under ROOT without a result.",
    )
    p.add_argument("--out", default="reports/live", metavar="DIR", help="report folder (default: %(default)s)")
    zenoh_args(p)
    p.add_argument("--grid", default=None, metavar="SPEC", help=GRID_HELP)
    p.add_argument(
        "--c",
        default=None,
        metavar="LIST",
        help="mBIC penalty values c of the summary, comma-separated, e.g. 1,3,5,10 (default: the plan's)",
    )
    p.add_argument(
        "--recordings",
        required=True,
        metavar="ROOT",
        help="the recordings root: announced files are read only inside it; completed measurement runs "
        "under it without a result are analysed at start (catches up after a restart)",
    )
    p.add_argument("--no-catch-up", action="store_true", help="do not scan ROOT for unanalysed runs at start")
    p.set_defaults(func=cmd_analysis_service, extra="station")


def add_dataset_args(p, out_default: str) -> None:
    """PATH..., ``--out`` and ``--scheduler``: what ``hoexp analyze`` and ``hoexp fit`` read, where they
    write, and on which Dask scheduler they run."""
    p.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="recordings (MCAP files or folders, e.g. a whole session) and/or tables (.csv, .tsv, .mat, .parquet "
        "files or folders of them: <subject>/<condition>/<run>.csv)",
    )
    p.add_argument("--out", default=out_default, metavar="DIR", help="report folder (default: %(default)s)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler (extra 'cluster'; default: a local Dask cluster "
        "if Dask is installed, else a local process pool)",
    )


def add_table_args(p) -> None:
    """The options that say how tables of other setups are read (``hoexp analyze``, ``hoexp fit``)."""
    t = p.add_argument_group(
        "tables of other setups",
        "how CSV/MAT/Parquet files are read (ignored for MCAP recordings); giving any of --u, --e, --x, --time, "
        "--fs also reads files of other endings as tables",
    )
    t.add_argument("--u", metavar="COL", default=None, help="column of the control output u (default: u)")
    t.add_argument("--e", metavar="COL", default=None, help="column of the tracking error e (default: e)")
    t.add_argument(
        "--x",
        metavar="COL",
        default=None,
        help="column of the controlled-element output x (default: x if the file has it; without x the error "
        "input alone is identified, n_bx = 0)",
    )
    rate = t.add_mutually_exclusive_group()
    rate.add_argument("--fs", metavar="HZ", type=float, default=None, help="sample rate, Hz (any rate >= 25 Hz)")
    rate.add_argument(
        "--time",
        metavar="COL",
        default=None,
        help="time column, s (default: a column named time, t or time_s); constant step within 1 %%",
    )
    t.add_argument(
        "--forcing-freqs",
        metavar="LIST|YAML",
        default=None,
        help="forcing frequencies for the FC estimates (Fig. 7's points), rad/s: a comma-separated list (split "
        "into target and disturbance from the data) or a YAML file (target: [...], disturbance: [...], "
        "window_s: ...; or a hoexp plan); without it no FC points",
    )
    t.add_argument(
        "--window-s",
        metavar="S",
        type=float,
        default=None,
        help="measurement window length, s (default: the longest stretch periodic in the forcing frequencies, "
        "else the whole file), taken at the end of the data unless --start-s",
    )
    t.add_argument("--start-s", metavar="S", type=float, default=None, help="window start in the file's time, s")
    t.add_argument("--subject", default=None, metavar="ID", help="subject of every table (default: from the folders)")
    t.add_argument(
        "--condition", default=None, metavar="NAME", help="condition of every table (default: from the folders)"
    )


def c_from(args, grid, c_values):
    """``--c-from STUDY_DIR [--fn F]``: the c values with the study's recommended c, and its
    description (None without --c-from). See :mod:`hoexp.montecarlo.cfrom`."""
    if args.c_from is None:
        if args.fn is not None:
            raise UsageError("--fn chooses the noise level of a Monte Carlo study: give --c-from STUDY_DIR too")
        return c_values, None
    from hoexp.montecarlo.cfrom import c_from_study, describe

    info = c_from_study(args.c_from, args.paths, f_n=args.fn, grid=grid)
    print(describe(info))
    for note in ([info["grid_note"]] if info["grid_note"] else []) + info["notes"]:
        print(f"note: {note}")
    return sorted({*(c_values or info["plan_c_values"]), info["c"]}), info


def cmd_analyze(args) -> int:
    from hoexp.reports.pipeline import analyze_paths

    grid = parse_grid(args.grid)
    if grid is not None:
        print(f"ARX grid: {grid.size} models")
    c_values, c_info = c_from(args, grid, parse_c_values(args.c))
    result = analyze_paths(
        args.paths,
        Path(args.out),
        scheduler=args.scheduler,
        grid=grid,
        c_values=c_values,
        progress=not args.no_progress,
        tables=table_spec(args),
        exclude_below_quality=args.exclude_below_quality,
    )
    for path, why in result["skipped"]:
        print(f"  skipped {path}: {why}")
    if c_info is not None:
        from hoexp.montecarlo.cfrom import averaging_note, selection_lines, write_c_from

        if note := averaging_note(c_info, result["groups"]):
            c_info["notes"].append(note)
            print(f"note: {note}")
        print("\n".join(selection_lines(result["groups"], c_info["c"])))
        print(f"c and its source: {write_c_from(Path(args.out), c_info).resolve()}")
    from hoexp.reports.stats_report import stats_lines

    print("\n".join(stats_lines(result["stats"])))
    print(f"report: {Path(args.out).resolve()}")
    return ExitStatus.PARTIAL if result["errors"] else ExitStatus.OK


def table_spec(args):
    """The ``--u/--e/--x/--fs/--time/--forcing-freqs/--window-s/--start-s/--subject/--condition`` options."""
    from hoexp.exchange.forcing_window import parse_forcing
    from hoexp.exchange.foreign import TableSpec

    columns = {k: getattr(args, k) for k in ("u", "e", "x", "time")}
    return TableSpec(
        u=columns["u"] or "u",
        e=columns["e"] or "e",
        x=columns["x"],
        time=columns["time"],
        fs_hz=args.fs,
        window_s=args.window_s,
        start_s=args.start_s,
        forcing=parse_forcing(args.forcing_freqs) if args.forcing_freqs else None,
        subject=args.subject,
        condition=args.condition,
        sniff=any(v is not None for v in columns.values()) or args.fs is not None,
    )


def cmd_analysis_service(args) -> int:
    from hoexp.reports.service import AnalysisService

    grid, c_values = parse_grid(args.grid), parse_c_values(args.c)
    recordings = Path(args.recordings)
    if not recordings.is_dir():  # a typo must not create an empty folder the loop never writes to
        raise HoexpError(
            f"--recordings {recordings}: no such folder (give the recordings root the loop and sessions write to)"
        )
    return serve(
        args,
        lambda z: AnalysisService(
            z,
            args.station,
            Path(args.out),
            grid=grid,
            c_values=c_values,
            log=lambda m: print(m, flush=True),
            recordings=recordings,
            catch_up=not args.no_catch_up,
        ),
        f"analysis service ready: station {args.station}, recordings in {recordings.resolve()}, "
        f"reports in {Path(args.out).resolve()}",
    )
