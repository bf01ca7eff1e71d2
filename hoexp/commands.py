"""Implementations of the ``hoexp`` subcommands (argument parsing lives in :mod:`hoexp.cli`)."""

from __future__ import annotations

import time
from pathlib import Path

from .errors import HoexpError
from .plan import load_plan, plan_sha256, resolve_plan_path
from .montecarlo.cli import cmd_montecarlo  # noqa: F401  (dispatched by name)
from .replay_cli import cmd_replay  # noqa: F401  (dispatched by name)
from .station_commands import cmd_console, cmd_run  # noqa: F401  (dispatched by name)


def add_more_commands(sub) -> None:
    """Subcommands of the later parts (analysis, station, replay)."""
    p = sub.add_parser("analyze", help="ARX/mBIC identification of recorded measurement runs, with figures")
    p.add_argument("paths", nargs="+", help="recordings: MCAP files or folders (e.g. a whole session)")
    p.add_argument("--out", default="reports/analysis", help="report folder (default: reports/analysis)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--grid", default=None,
                   help="ARX order grid, e.g. 'n_a=1-7,n_be=1-8,n_ke=0-12,n_bx=0-5,n_kx=0-9' (default: the plan's)")
    p.add_argument("--c", default=None, help="c values for the tables, e.g. 1,3,5,10 (default: the plan's)")
    p.add_argument("--no-progress", action="store_true")

    from .montecarlo.cli import add_montecarlo_command
    from .replay_cli import add_replay_command
    from .station_commands import add_station_commands

    add_station_commands(sub, _zenoh_args)
    add_montecarlo_command(sub)
    add_replay_command(sub)

    p = sub.add_parser("platform", help="the motion-platform stand-in process (30 ms delay) on zenoh")
    p.add_argument("plan", help="plan whose platform section to apply (delay, actuator, limits)")
    _zenoh_args(p)

    p = sub.add_parser("analysis-service", help="analyse every recording announced on zenoh as it closes")
    p.add_argument("--out", default="reports/live", help="report folder (default: reports/live)")
    _zenoh_args(p)
    p.add_argument("--grid", default=None, help="ARX order grid (as for analyze)")
    p.add_argument("--c", default=None, help="c values of the summary, e.g. 1,3,5,10 (default: the plan's)")
    p.add_argument("--recordings", default=None,
                   help="also analyse completed measurement runs under this folder that have no result yet "
                        "(catches up after a restart)")


def _zenoh_args(p) -> None:
    p.add_argument("--station", default="lab", help="station name in the zenoh keys (default: lab)")
    p.add_argument("--endpoint", default=None, help="loopback zenoh endpoint (default: tcp/127.0.0.1:7447 "
                   "or $HOEXP_ZENOH_ENDPOINT)")
    p.add_argument("--zenoh-config", default=None, help="zenoh config file (replaces the loopback defaults)")


def _serve(args, start, ready: str) -> int:
    """Open zenoh, start a service, print `ready`, run until SIGTERM or Ctrl-C, close cleanly."""
    import signal
    import threading

    from .transport import open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    session = open_session(args.endpoint, args.zenoh_config)
    service = start(session)
    print(ready, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    service.close()
    session.close()
    return 0


def cmd_platform(args) -> int:
    from .platform_link import PlatformServer

    _, plan, _, _ = _load(args.plan)
    return _serve(args, lambda z: PlatformServer(z, args.station, plan.platform, plan.timing.tick_rate_hz),
                  f"platform ready: station {args.station}, delay {plan.platform.delay_s * 1000:.0f} ms")


def cmd_analysis_service(args) -> int:
    from .analysis.service import AnalysisService

    grid, c_values = parse_grid(args.grid), parse_c_values(args.c)
    recordings = Path(args.recordings) if args.recordings else None
    return _serve(args, lambda z: AnalysisService(z, args.station, Path(args.out), grid=grid, c_values=c_values,
                                                  log=lambda m: print(m, flush=True), recordings=recordings),
                  f"analysis service ready: station {args.station}, reports in {Path(args.out).resolve()}")


def announcer(station: str, endpoint: str | None = None, config_file: str | None = None):
    """A session's ``on_run_closed`` callback that announces each closed file on zenoh."""
    from .transport import key, open_session, publish_json

    session = open_session(endpoint, config_file)
    topic = key(station, "recording", "closed")

    def announce(result, spec):
        publish_json(session, topic, dict(path=str(Path(result.path).resolve()), plan=spec.plan.name,
                                          subject=spec.subject, condition=spec.condition, run_id=spec.run_id,
                                          run_kind=spec.kind, status=result.status))

    announce.session = session
    return announce


def parse_grid(text: str | None):
    """``n_a=1-7,n_be=1-8,...`` -> ArxGrid (missing orders keep the paper's defaults)."""
    if not text:
        return None
    from .analysis import ArxGrid

    ranges = {}
    for part in text.split(","):
        name, _, span = part.strip().partition("=")
        lo, _, hi = span.partition("-")
        if name not in ("n_a", "n_be", "n_ke", "n_bx", "n_kx") or not lo.strip().isdigit() or \
                (hi and not hi.strip().isdigit()):
            raise HoexpError(f"--grid: {part.strip()!r} is not ORDER=LOW-HIGH with ORDER one of n_a, n_be, "
                             "n_ke, n_bx, n_kx and whole numbers")
        lo_i, hi_i = int(lo), int(hi or lo)
        if hi_i < lo_i:
            raise HoexpError(f"--grid: {part.strip()!r}: HIGH must be >= LOW")
        ranges[name] = range(lo_i, hi_i + 1)
    try:
        return ArxGrid(**ranges)
    except ValueError as exc:
        raise HoexpError(f"--grid {text!r}: {exc}") from None


def parse_c_values(text: str | None):
    if not text:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise HoexpError(f"--c {text!r}: give comma-separated numbers, e.g. 1,3,5,10") from None
    if any(not v > 0 for v in values):
        raise HoexpError(f"--c {text!r}: every c must be > 0")
    return values


def cmd_analyze(args) -> int:
    from .analysis.pipeline import analyze_paths

    grid = parse_grid(args.grid)
    if grid is not None:
        print(f"ARX grid: {grid.size} models")
    result = analyze_paths(args.paths, Path(args.out), scheduler=args.scheduler, grid=grid,
                           c_values=parse_c_values(args.c), progress=not args.no_progress)
    for path, why in result["skipped"]:
        print(f"  skipped {path}: {why}")
    print(f"report: {Path(args.out).resolve()}")
    return 1 if result["errors"] else 0


def _load(plan_arg: str):
    path = resolve_plan_path(plan_arg)
    plan = load_plan(path)
    return path, plan, path.read_text(encoding="utf-8"), plan_sha256(path)


def live_factory(target: str | None):
    """``--rerun`` target -> a per-run factory of live rerun sinks (None: no live view).

    ``spawn`` starts a viewer on 127.0.0.1; an address (``rerun+http://...``) connects to one;
    anything else is a folder to save one ``<run-id>.rrd`` per run into.
    """
    if not target:
        return None
    from .replay_live import RerunLiveSink

    def make(spec):
        if target == "spawn":
            return RerunLiveSink.for_spec(spec, spawn=True)
        if target.startswith(("rerun", "http")):
            return RerunLiveSink.for_spec(spec, connect=target)
        folder = Path(target)
        folder.mkdir(parents=True, exist_ok=True)
        return RerunLiveSink.for_spec(spec, save=folder / f"{spec.subject}_{spec.condition}_{spec.run_id}.rrd")

    return make


def headless_session(plan_arg: str, subject: str, recordings: str, *, clock: str = "fast", f_n=None,
                     speed: float = 1.0, on_run_closed=None, log=print, platform: str = "model",
                     zenoh_session=None, station: str = "lab", rerun: str | None = None):
    """Build and run a session with the simulated pilot and the in-process platform model."""
    from .closed_loop import remnant_gain
    from .inputs import ModelPilotSource
    from .platform import PlatformModel
    from .clock import FastClock
    from .session import Session

    path, plan, text, sha = _load(plan_arg)
    if plan.simulated_pilot is None:
        raise HoexpError(f"{path}: the plan has no simulated_pilot section, so --pilot model cannot fly it")
    f_n = plan.simulated_pilot.remnant.f_n if f_n is None else f_n
    if not 0 <= f_n < 1:
        raise HoexpError(f"--f-n {f_n}: F_n must lie in [0, 1)")
    k_n = {c: remnant_gain(plan, c, f_n) for c in plan.conditions}
    if clock == "realtime":
        from .realtime import RealTimeClock

        def make_clock():
            return RealTimeClock(plan.timing.tick_rate_hz, speed=speed)
    else:
        make_clock = FastClock
    if platform == "zenoh":
        if zenoh_session is None:
            raise HoexpError("platform 'zenoh' needs a zenoh session")
        from .platform_link import PlatformLink

        link = PlatformLink(zenoh_session, station, plan.timing.dt_s,
                            silence_timeout_s=plan.platform.silence_timeout_s)

        def make_platform(c):
            if plan.conditions[c].motion.gain > 0:
                link.require_alive()
            return link
    else:
        def make_platform(c):
            return PlatformModel(plan.platform, plan.timing.dt_s)
    session = Session(plan, text, sha, subject, Path(recordings),
                      make_source=lambda c: ModelPilotSource(plan, c, k_n=k_n[c]),
                      make_platform=make_platform,
                      make_clock=make_clock, clock_name=clock, on_run_closed=on_run_closed, log=log,
                      make_live=live_factory(rerun),
                      extra={"pilot": "model", "f_n": f_n, "k_n": k_n})
    t0 = time.perf_counter()
    session.run()
    return session, time.perf_counter() - t0


def cmd_session(args) -> int:
    announce = None if args.no_announce else announcer(args.station, args.endpoint, args.zenoh_config)
    zsession = getattr(announce, "session", None)
    if args.platform == "zenoh" and zsession is None:
        from .transport import open_session

        zsession = open_session(args.endpoint, args.zenoh_config)
    session, wall = headless_session(args.plan, args.subject, args.recordings, clock=args.clock, f_n=args.f_n,
                                     speed=args.speed, on_run_closed=announce, platform=args.platform,
                                     zenoh_session=zsession, station=args.station, rerun=args.rerun)
    print()
    print(session.summary())
    print(f"\nrecordings: {session.session_dir}")
    return 0


def cmd_demo(args) -> int:
    _, plan, _, _ = _load(args.plan)
    subject = args.subject or plan.design.subjects[0]
    session, wall = headless_session(args.plan, subject, args.recordings)
    print()
    print(session.summary())
    print(f"\nrecordings: {session.session_dir}  ({wall:.1f} s wall)")
    if not args.no_analysis:
        try:
            from .analysis.pipeline import analyze_paths
        except ImportError:
            print("analysis: not available in this version")
            return 0
        report = Path(args.report or Path("reports") / plan.name)
        result = analyze_paths([session.session_dir], report)
        print("\nidentification of the run-averaged data (paper Figs. 6-8):")
        for g in result["groups"]:
            at = {s["c"]: s for s in g["selected"]}
            sel = at.get(5.0) or g["selected"][0]
            cc = g["critical_c"]
            cc = f"{cc:.3g}" if isinstance(cc, (int, float)) else str(cc)
            print(f"  subject {g['subject']} {g['condition']}: critical c = {cc}, at c = {sel['c']:g} "
                  f"orders (n_a,n_be,n_bx,n_ke,n_kx) = ({sel['n_a']},{sel['n_be']},{sel['n_bx']},{sel['n_ke']},"
                  f"{sel['n_kx']}), VAF {sel['VAF']:.1f} %, output response: {'yes' if sel['has_output_response'] else 'no'}")
        print(f"report: {report.resolve()}")
    return 0


def cmd_plan(args) -> int:
    from .closed_loop import margins, remnant_gain

    path, plan, _, sha = _load(args.plan)
    print(f"{path}: valid plan {plan.name!r} (sha256 {sha[:12]})")
    print(f"conditions: {', '.join(plan.conditions)}; run {plan.timing.n_ticks} ticks "
          f"({plan.timing.run_in_s} s run-in + {plan.timing.measurement_window_s} s window); Kc = "
          f"{plan.controlled_element.gain_kc}")
    for s in plan.design.subjects:
        print(f"  subject {s}: {' '.join(plan.condition_order(s))}")
    if plan.simulated_pilot is not None:
        f_ns = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
        print("simulated pilot: crossover, phase margin, remnant gain K_n for F_n = " + ", ".join(map(str, f_ns)))
        for c in plan.conditions:
            m = margins(plan, c)
            kn = "  ".join(f"{remnant_gain(plan, c, f):.4f}" for f in f_ns)
            print(f"  {c}: omega_c = {m.crossover_rad_s:.3f} rad/s, PM = {m.phase_margin_deg:.1f} deg, K_n: {kn}")
    return 0


def cmd_recover(args) -> int:
    from .recording import recover

    src = Path(args.file)
    if not src.is_file():
        raise HoexpError(f"{src}: no such file")
    report = recover(src, args.output)
    print(report)
    return 0
