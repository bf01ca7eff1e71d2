"""``hoexp session``, ``demo``, ``plan``, ``recover`` and ``plot-mcap``: plans, headless sessions, recordings."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from hoexp.cli.common import live_view, plan_arg, run_options, zenoh_args


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "session",
        help="run (or resume) a subject's whole session of a plan",
        description="Runs a subject's session of a plan in the plan's condition order (Latin square): training "
        "runs until consistent, then the measurement runs, one MCAP file per run under RECORDINGS/<plan>/<subject>/. "
        "A session folder that exists is resumed where it stopped; the pilot is the simulated one.",
    )
    plan_arg(p)
    p.add_argument("--subject", required=True, metavar="ID", help="subject id, one of the plan's design.subjects")
    p.add_argument(
        "--pilot",
        choices=["model"],
        default="model",
        help="who flies: the simulated pilot ('model'); `hoexp console` adds joystick, keyboard, mouse",
    )
    p.add_argument(
        "--recordings", default="recordings", metavar="DIR", help="recordings root folder (default: %(default)s)"
    )
    run_options(p, clock="fast", platform="model")
    p.add_argument(
        "--no-announce",
        action="store_true",
        help="do not announce closed recordings on zenoh for the analysis service (without the "
        "'station' extra nothing is announced)",
    )
    zenoh_args(p)
    p.set_defaults(func=cmd_session)

    p = sub.add_parser(
        "demo",
        help="the smoke plan headless with the simulated pilot, then its analysis",
        description="Records a whole session of a plan (default: the short smoke plan) with the simulated pilot "
        "under the fast clock, then identifies it (ARX/mBIC, the paper's Figs. 6-8) and prints the critical c "
        "and the selected orders per condition.",
    )
    p.add_argument(
        "--plan",
        default="smoke",
        metavar="PLAN",
        help="plan file (YAML) or the name of a shipped plan (default: %(default)s)",
    )
    p.add_argument("--subject", default=None, metavar="ID", help="subject id (default: the plan's first)")
    p.add_argument(
        "--recordings", default="recordings", metavar="DIR", help="recordings root folder (default: %(default)s)"
    )
    p.add_argument("--report", default=None, metavar="DIR", help="analysis report folder (default: reports/<plan>)")
    p.add_argument("--no-analysis", action="store_true", help="record only; skip the identification")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "plan",
        help="list the shipped plans, or validate a plan and show its orders, loop margins and remnant gains",
        description="Without PLAN, lists the shipped plans. With PLAN, validates it and prints its conditions, "
        "each subject's condition order, and for its simulated pilot the crossover frequency, phase margin and "
        "remnant gain K_n per condition.",
    )
    p.add_argument(
        "plan",
        nargs="?",
        default=None,
        metavar="PLAN",
        help="plan file (YAML) or the name of a shipped plan; without it, list the shipped plans",
    )
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser(
        "recover",
        help="rebuild a readable, indexed MCAP file from one left by a killed process",
        description="Reads every complete record of a damaged MCAP file (no footer or index: the writer was "
        "killed, the disk filled) and writes them to a new, indexed file; the original is kept. Refuses while "
        "the file's session is still recording.",
    )
    p.add_argument("file", metavar="FILE", help="the damaged .mcap file")
    p.add_argument("-o", "--output", default=None, metavar="FILE", help="output file (default: <FILE>.recovered.mcap)")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser(
        "plot-mcap",
        help="copy recordings with one plot channel per signal, which rerun and Foxglove plot without a blueprint",
        description="Writes OUT/<name>.plot.mcap per recording (files, or folders searched for *.mcap): every record "
        "of the original plus /signals/<name> channels (ROS 2 std_msgs/msg/Float64MultiArray), which rerun's MCAP "
        "loader turns into plottable scalars. About 4x the file size; see docs/recording.md.",
    )
    p.add_argument("paths", nargs="+", metavar="PATH", help="recordings (.mcap files or folders)")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="folder for the copies (never overwritten)")
    p.set_defaults(func=cmd_plot_mcap)


def cmd_session(args) -> int:
    from hoexp.station.sessions import announcer, station_session

    announce = None
    if not args.no_announce:
        if importlib.util.find_spec("zenoh") is None:
            print(
                "note: closed recordings are not announced (zenoh is not installed: pip install "
                "'hoexp[station]'); run `hoexp analyze` on the folder afterwards",
                file=sys.stderr,
            )
        else:
            announce = announcer(args.station, args.endpoint, args.zenoh_config)
    zsession = getattr(announce, "session", None)
    if args.platform == "zenoh" and zsession is None:
        from hoexp.station.transport import open_session

        zsession = open_session(args.endpoint, args.zenoh_config)
    try:
        session, wall = station_session(
            args.plan,
            args.subject,
            args.recordings,
            clock=args.clock,
            f_n=args.f_n,
            speed=args.speed,
            on_run_closed=announce,
            platform=args.platform,
            zenoh_session=zsession,
            station=args.station,
            make_live=live_view(args.rerun),
        )
    finally:
        if zsession is not None:  # zenoh's threads would keep the process alive after its work is done
            zsession.close()
    print()
    print(session.summary())
    print(f"\nrecordings: {session.session_dir}")
    return 0


def cmd_demo(args) -> int:
    from hoexp.experiment.headless import headless_session, load_plan_arg

    _, plan, _, _ = load_plan_arg(args.plan)
    subject = args.subject or plan.design.subjects[0]
    session, wall = headless_session(args.plan, subject, args.recordings)
    print()
    print(session.summary())
    print(f"\nrecordings: {session.session_dir}  ({wall:.1f} s wall)")
    if args.no_analysis:
        return 0
    from hoexp.reports.pipeline import analyze_paths

    report = Path(args.report or Path("reports") / plan.name)
    report_c = plan.analysis.report_c
    result = analyze_paths([session.session_dir], report, c_values=sorted({*plan.analysis.c_values, report_c}))
    print("\nidentification of the run-averaged data (paper Figs. 6-8):")
    for g in result["groups"]:
        at = {s["c"]: s for s in g["selected"]}
        sel = at[report_c]
        cc = g["critical_c"]
        cc = f"{cc:.3g}" if isinstance(cc, (int, float)) else str(cc)
        print(
            f"  subject {g['subject']} {g['condition']}: critical c = {cc}, at c = {sel['c']:g} "
            f"orders (n_a,n_be,n_bx,n_ke,n_kx) = ({sel['n_a']},{sel['n_be']},{sel['n_bx']},{sel['n_ke']},"
            f"{sel['n_kx']}), VAF {sel['VAF']:.1f} %, output response: {'yes' if sel['has_output_response'] else 'no'}"
        )
    print(f"report: {report.resolve()}")
    return 0


def cmd_plan(args) -> int:
    if args.plan is None:
        return _list_plans()
    from hoexp.experiment.headless import load_plan_arg
    from hoexp.sim.closed_loop import margins, remnant_gain

    path, plan, _, sha = load_plan_arg(args.plan)
    print(f"{path}: valid plan {plan.name!r} (sha256 {sha[:12]})")
    print(
        f"conditions: {', '.join(plan.conditions)}; run {plan.timing.n_ticks} ticks "
        f"({plan.timing.run_in_s} s run-in + {plan.timing.measurement_window_s} s window); Kc = "
        f"{plan.controlled_element.gain_kc}"
    )
    for s in plan.design.subjects:
        print(f"  subject {s}: {' '.join(plan.condition_order(s))}")
    if plan.simulated_pilot is not None:
        f_ns = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
        print("simulated pilot: crossover, phase margin, remnant gain K_n for F_n = " + ", ".join(map(str, f_ns)))
        for c in plan.conditions:
            m = margins(plan, c)
            kn = "  ".join(f"{remnant_gain(plan, c, f):.4f}" for f in f_ns)
            print(f"  {c}: omega_c = {m.crossover_rad_s:.3f} rad/s, PM = {m.phase_margin_deg:.1f} deg, K_n: {kn}")
        sp = plan.simulated_pilot
        rule = (
            "tau_x includes the platform delay (counted once)"
            if sp.tau_x_includes_motion_delay
            else "tau_x added after the platform path (tau_x_includes_motion_delay: false)"
        )
        print(f"output response, total delay from x to u ({rule}):")
        for c, cond in plan.conditions.items():
            p = sp.parameters[c]
            if p.k_px == 0:
                print(f"  {c}: no output response (K_px = 0)")
                continue
            path_s, added_s = sp.motion_path_delay_s(cond, plan.platform), sp.added_tau_x_s(c, cond, plan.platform)
            if cond.has_motion and not sp.tau_x_includes_motion_delay:
                path_s = plan.platform.delay_s
            via = "platform motion" if cond.has_motion else "the displayed output"
            print(
                f"  {c}: {(path_s + added_s) * 1e3:.1f} ms = {path_s * 1e3:.1f} ms path ({via}) "
                f"+ {added_s * 1e3:.1f} ms added by the pilot (Table 4 tau_x = {p.tau_x_s * 1e3:.1f} ms)"
            )
    return 0


def _list_plans() -> int:
    from hoexp.plan import PLANS_DIR, load_plan, shipped_plans

    print(f"shipped plans (in {PLANS_DIR}); give a name or a path to your own YAML plan:")
    for name, path in shipped_plans().items():
        plan = load_plan(path)
        first = " ".join((plan.description or "").split()).partition(". ")[0].rstrip(".")
        print(f"  {name:24s} {len(plan.conditions)} conditions, {len(plan.design.subjects)} subjects: {first}")
    return 0


def cmd_recover(args) -> int:
    from hoexp.errors import HoexpError
    from hoexp.recording import recover
    from hoexp.recording.lock import holder_of

    src = Path(args.file)
    if not src.is_file():
        raise HoexpError(f"{src}: no such file")
    for folder in (src.resolve().parent, src.resolve().parent.parent):  # a run's file is <subject>/<condition>/
        holder = holder_of(folder)
        if holder:
            raise HoexpError(
                f"not recovering {src}: its session is still recording ({holder}); recover it after that ends"
            )
    report = recover(src, args.output)
    print(report)
    return 0


def cmd_plot_mcap(args) -> int:
    from hoexp.errors import HoexpError
    from hoexp.recording import expand_paths
    from hoexp.recording.plot_channels import write_plot_copy

    out = Path(args.out)
    jobs = []
    for given in map(Path, args.paths):
        if not given.exists():
            raise HoexpError(f"{given}: no such file or folder")
        for path in expand_paths([given]):
            if path.name.endswith(".plot.mcap"):
                print(f"  skipped {path}: already a plot copy")
                continue
            rel = path.relative_to(given) if given.is_dir() else Path(path.name)
            jobs.append((path, out / rel.with_name(rel.name.removesuffix(".mcap") + ".plot.mcap")))
    if not jobs:
        raise HoexpError(f"no .mcap files in {', '.join(args.paths)}")
    for src, dst in jobs:
        ticks = write_plot_copy(src, dst)
        print(f"{dst}: {ticks} ticks on {dst.stat().st_size / 1e6:.1f} MB (from {src})")
    return 0
