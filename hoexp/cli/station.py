"""``hoexp run`` (the loop process, one run), ``hoexp console`` (the operator console),
``hoexp platform`` (the motion-platform stand-in) and ``hoexp display`` (the participant's screen
for a session). All need the ``station`` extra."""

from __future__ import annotations

import json
import math
from pathlib import Path

from hoexp.cli.common import live_view, plan_arg, run_options, serve, zenoh_args
from hoexp.errors import ExitStatus, HoexpError, UsageError


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "run",
        help="the loop process: record one run of a session in real time",
        description="Runs the 100 Hz loop of one run of a plan (subject, condition, kind, index), by default on the "
        "real-time clock against the motion platform on zenoh, records it to one MCAP file and prints one JSON result line. "
        "The console starts one per run; see docs/station.md.",
    )
    plan_arg(p)
    p.add_argument("--subject", required=True, metavar="ID", help="subject id, one of the plan's design.subjects")
    p.add_argument(
        "--condition", required=True, metavar="NAME", help="condition of the run, one of the plan's, e.g. C3"
    )
    p.add_argument(
        "--kind",
        choices=["training", "measurement"],
        required=True,
        help="kind of run: training (for the consistency check) or measurement (analysed)",
    )
    p.add_argument(
        "--index", type=int, required=True, metavar="N", help="run number within the condition and kind, from 1"
    )
    p.add_argument(
        "--attempt",
        type=int,
        default=1,
        metavar="N",
        help="attempt of that slot, from 1 (a repeat is 2, 3, ...; default: %(default)s)",
    )
    p.add_argument(
        "--recordings", default="recordings", metavar="DIR", help="recordings root folder (default: %(default)s)"
    )
    _loop_options(p)
    p.add_argument(
        "--reason-from-stdin",
        action="store_true",
        help="(used by the console) after a stop, wait up to 120 s for the reason, a JSON line "
        '{"reason": "..."} on stdin, for the recording\'s run_end; end of stdin (the console gone) stops the run',
    )
    zenoh_args(p)
    p.set_defaults(func=cmd_run, extra="station")

    p = sub.add_parser(
        "console",
        help="the operator console (Textual UI; --auto: the whole session unattended)",
        description="The experimenter's console for a subject's session: uses the running router, platform and "
        "display or starts them, runs each run as a `hoexp run` loop process, shows progress and quality, and resumes a session. "
        "--auto runs the whole session without a UI. See docs/station.md.",
    )
    plan_arg(p)
    p.add_argument(
        "--subject", default=None, metavar="ID", help="subject id (the UI asks if omitted; --auto: the plan's first)"
    )
    p.add_argument(
        "--recordings", default="recordings", metavar="DIR", help="recordings root folder (default: %(default)s)"
    )
    p.add_argument(
        "--auto",
        action="store_true",
        help="run the whole session unattended, no UI (default pilot: the simulated one); prints a summary",
    )
    _loop_options(p, pilot_default=None)
    zenoh_args(p)
    p.set_defaults(func=cmd_console, extra="station")

    p = sub.add_parser(
        "platform",
        help="the motion-platform stand-in process (30 ms delay) on zenoh",
        description="Stands in for the motion platform: receives the loop's motion setpoints on zenoh and reports "
        "the platform state after the plan's platform delay (30 ms), within its actuator limits, and holds the "
        "platform's liveliness token. See docs/station.md.",
    )
    plan_arg(p, "plan whose platform section to apply (delay, actuator, limits)")
    zenoh_args(p)
    p.set_defaults(func=cmd_platform, extra="station")

    p = sub.add_parser(
        "display",
        help="the participant's display for a whole session (one window; runs of `hoexp run --display session`)",
        description="Owns the participant's window for the session: between-run screens (waiting, countdown, "
        "feedback, break) and each run's tracking display, fed by the loop over zenoh. Window settings come from the "
        "plan's display.window section; the options below override them. See docs/station.md.",
    )
    plan_arg(p, "plan whose display.window section to use (size, full screen, monitor, refresh rate)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--fullscreen",
        dest="fullscreen",
        action="store_true",
        default=None,
        help="fill the monitor (default: the plan's display.window.fullscreen, else windowed)",
    )
    mode.add_argument("--windowed", dest="fullscreen", action="store_false", help="a window of --size")
    p.add_argument(
        "--size",
        default=None,
        metavar="WxH",
        help="window size in px, e.g. 1920x1080 (windowed; default: the plan's display.window.size_px, else 800x600)",
    )
    p.add_argument(
        "--monitor",
        type=int,
        default=None,
        metavar="N",
        help="monitor index, from 0 (default: the plan's display.window.monitor, else 0)",
    )
    p.add_argument(
        "--refresh-hz",
        type=float,
        default=None,
        metavar="HZ",
        help="frame rate, Hz: the monitor's refresh rate (default: the plan's display.window.refresh_hz, else 60)",
    )
    p.add_argument(
        "--screenshot-dir", default=None, metavar="DIR", help="save a PNG of the screen at each change of screen"
    )
    zenoh_args(p)
    p.set_defaults(func=cmd_display, extra="station")


def _loop_options(p, pilot_default="model") -> None:
    p.add_argument(
        "--pilot",
        choices=["model", "joystick", "keyboard", "mouse"],
        default=pilot_default,
        help="who flies: the simulated pilot (model), a joystick, the keyboard's arrow keys or the mouse (default: "
        "model; the console without --auto: joystick)",
    )
    run_options(p, clock="realtime", platform="zenoh")
    p.add_argument(
        "--display",
        nargs="?",
        const="window",
        default="none",
        choices=["none", "window", "session"],
        help="none (default); window (also plain --display): a PFD window per run; session: the `hoexp display` "
        "process (refused if it is not running)",
    )
    p.add_argument(
        "--countdown-s",
        type=float,
        default=3.0,
        metavar="SECONDS",
        help="with a display: get-ready countdown before the run and feedback after it, s (default: 3)",
    )
    p.add_argument(
        "--joystick",
        type=int,
        default=0,
        metavar="INDEX",
        help="with --pilot joystick: the device index, from 0 (default: %(default)s)",
    )
    p.add_argument(
        "--axis",
        type=int,
        default=0,
        metavar="N",
        help="with --pilot joystick: the axis to read, the sidestick's roll axis, from 0 (default: %(default)s)",
    )
    p.add_argument("--invert", action="store_true", help="with --pilot joystick: invert the stick axis")


def _opts(args):
    from hoexp.station.loop import StationOptions

    return StationOptions(
        clock=args.clock,
        speed=args.speed,
        platform=args.platform,
        pilot=args.pilot or "model",
        display=args.display,
        countdown_s=_countdown(args.countdown_s),
        station=args.station,
        f_n=args.f_n,
        joystick_index=args.joystick,
        joystick_axis=args.axis,
        invert=args.invert,
        reason_from_stdin=getattr(args, "reason_from_stdin", False),
    )


_TERMINATED = []
"""Non-empty once SIGTERM came (before the loop module is imported)."""


def _terminated(signum, frame):
    _TERMINATED.append(signum)
    raise KeyboardInterrupt


def _check_pilot_and_display(args) -> None:
    """Keyboard and mouse are read from the loop process's own window, which ``--display session``
    does not open (the participant's window belongs to ``hoexp display``)."""
    if args.display == "session" and args.pilot in ("keyboard", "mouse"):
        raise UsageError(
            f"--pilot {args.pilot} reads the loop's own window, which --display session does not open; "
            "use --display window, or a joystick (or the simulated pilot) with --display session"
        )


def cmd_run(args) -> int:
    import signal

    _check_pilot_and_display(args)

    # The console's abort (SIGTERM), Ctrl-C (SIGINT) or a closed terminal (SIGHUP) may come while this
    # process starts: from here on they end the process with an 'aborted' result line (run_one handles
    # those during the run: motion first, hoexp.station.stopping).
    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(signum, _terminated)
    try:
        return _cmd_run(args)
    except KeyboardInterrupt:
        from hoexp.experiment.run import run_id

        out = dict(run_id=run_id(args.kind, args.index, args.attempt), condition=args.condition, run_kind=args.kind)
        what = {signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP (terminal closed)"}.get(
            _TERMINATED[0] if _TERMINATED else signal.SIGINT, "SIGINT (Ctrl-C)"
        )
        out.update(subject=args.subject, status="aborted", reason=f"{what} before the run began")
        out.update(rms_e_deg=float("nan"))
        print(json.dumps(out), flush=True)
        return 130


def _cmd_run(args) -> int:
    import signal

    from hoexp.experiment.headless import load_plan_arg
    from hoexp.experiment.session import NextRun
    from hoexp.station import loop
    from hoexp.station.loop import EXIT_STATUS, run_one
    from hoexp.station.transport import open_session

    if _TERMINATED:  # a SIGTERM during the imports that a library swallowed
        raise KeyboardInterrupt
    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(signum, loop._interrupt)  # sets loop.ABORTED, checked before the first tick

    path, plan, text, sha = load_plan_arg(args.plan)
    if args.condition not in plan.conditions:
        raise HoexpError(f"--condition {args.condition!r} is not in the plan (allowed: {', '.join(plan.conditions)})")
    if args.index < 1 or args.attempt < 1:
        raise UsageError("--index and --attempt start at 1")
    plan.condition_order(args.subject)  # validates the subject
    zsession = open_session(args.endpoint, args.zenoh_config)
    nxt = NextRun(args.condition, args.kind, args.index, args.attempt, "started by hand or by the console")
    try:
        out = run_one(
            plan,
            text,
            sha,
            args.subject,
            nxt,
            Path(args.recordings),
            _opts(args),
            zsession,
            make_live=live_view(args.rerun),
        )
    finally:
        zsession.close()
    print(json.dumps(out), flush=True)
    return EXIT_STATUS.get(out["status"], ExitStatus.FAULT)


def cmd_console(args) -> int:
    from hoexp.console.controller import ConsoleController
    from hoexp.experiment.headless import load_plan_arg
    from hoexp.station.transport import endpoint_default

    _check_pilot_and_display(args)
    path, plan, _, _ = load_plan_arg(args.plan)
    subject = args.subject or (plan.design.subjects[0] if args.auto else None)
    loop_args = [
        "--clock",
        args.clock,
        "--speed",
        str(args.speed),
        "--platform",
        args.platform,
        "--pilot",
        args.pilot or ("model" if args.auto else "joystick"),
        "--joystick",
        str(args.joystick),
        "--axis",
        str(args.axis),
    ]
    if args.invert:
        loop_args.append("--invert")
    if args.rerun:
        loop_args += ["--rerun", args.rerun]
    if args.display != "none":
        loop_args += ["--display", args.display, "--countdown-s", str(args.countdown_s)]
    if args.f_n is not None:
        loop_args += ["--f-n", str(args.f_n)]
    endpoint = args.endpoint or endpoint_default()
    if args.zenoh_config:  # the console, its loop processes and their children all use it
        import os

        os.environ["HOEXP_ZENOH_CONFIG"] = str(Path(args.zenoh_config).resolve())
    if not args.auto:
        from hoexp.console.tui import run_tui

        return run_tui(path, plan, subject, Path(args.recordings), endpoint, args.station, loop_args)
    ctl = ConsoleController(
        path, plan, subject, Path(args.recordings), endpoint=endpoint, station=args.station, loop_args=loop_args
    )
    try:
        print(f"console --auto: {plan.name} subject {subject}, order {' '.join(ctl.order)}", flush=True)
        progress = ctl.run_auto()
    finally:
        ctl.close()
    for p in progress:
        mean = sum(p.measurement_rms) / len(p.measurement_rms) if p.measurement_rms else math.nan
        print(
            f"  {p.condition}: {len(p.training_rms)} training, {len(p.measurement_rms)} measurement, "
            f"mean RMS e {mean:.3f} deg; {p.decision}"
        )
    print(f"recordings: {ctl.session_dir}")
    return 0


def cmd_platform(args) -> int:
    from hoexp.experiment.headless import load_plan_arg
    from hoexp.station.platform_link import PlatformServer

    _, plan, _, _ = load_plan_arg(args.plan)
    return serve(
        args,
        lambda z: PlatformServer(z, args.station, plan.platform, plan.timing.tick_rate_hz),
        f"platform ready: station {args.station}, delay {plan.platform.delay_s * 1000:.0f} ms",
    )


def _countdown(value: float) -> float:
    if not (0 <= value <= 60):
        raise HoexpError(f"--countdown-s {value}: allowed 0 to 60 s")
    return value


def cmd_display(args) -> int:
    import os
    import signal
    import threading

    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # stdout is for the "display ready" line

    from hoexp.experiment.headless import load_plan_arg
    from hoexp.station.display_process import DisplayProcess
    from hoexp.station.display_window import resolve_window
    from hoexp.station.transport import open_session

    _, plan, _, _ = load_plan_arg(args.plan)
    window = resolve_window(plan.display.window, args.fullscreen, args.size, args.monitor, args.refresh_hz)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    session = open_session(args.endpoint, args.zenoh_config)
    try:
        display = DisplayProcess(session, args.station, window, args.screenshot_dir)
        w, h = display.size
        mode = "full screen" if window.fullscreen else "windowed"
        print(f"display ready: station {args.station}, {w}x{h} {mode} on monitor {window.monitor}, "
              f"{window.refresh_hz:g} Hz", flush=True)  # fmt: skip
        try:
            display.run(stop)
        except KeyboardInterrupt:
            pass
        finally:
            display.close()
            print(f"display stopped: {display.frames} frames, {display.screen_changes} screens", flush=True)
            if display.drops.total:
                print(f"display: dropped {display.drops.total} malformed message(s): {dict(display.drops.counts)}")
    finally:
        session.close()
    return 0
