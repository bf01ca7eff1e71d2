"""Real-time loop benchmark (issue 4): a full-length run through the platform process over zenoh
with the PFD drawn (offscreen, 60 Hz, on its own thread).

    .venv/bin/python benchmarks/bench_realtime.py [--condition C3] [--seconds 90] [--display MODE]

``--display inprocess`` (default; the old way, ``hoexp run --display window``): the PFD drawn on a
thread of the loop process. ``--display session`` (issue 15): the ``hoexp display`` process draws
(SDL dummy driver), the loop puts the per-tick values over zenoh; also reports the cost of that
put and the display's frame figures. ``--display none``: no PFD.

Reports tick start lateness p50/p99/max, overruns, the loop process's CPU use (all its
threads: tick, MCAP writer, PFD, zenoh) and the setpoint -> platform state round trip over
zenoh (p50/p99, with and without the platform's 30 ms delay). Goals: p99 lateness <= 1 ms,
zero overruns, the loop under 25 % of one core.
"""

from __future__ import annotations

import argparse
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plan", default=str(ROOT / "experiment_plans" / "roggenkamper2016_yaw.yaml"))
    ap.add_argument("--condition", default="C3")
    ap.add_argument("--seconds", type=float, default=90.0, help="run length (run-in + window), s")
    ap.add_argument(
        "--display", choices=["none", "inprocess", "session"], default="inprocess", help="who draws the PFD"
    )
    ap.add_argument("--no-display", action="store_true", help="same as --display none")
    args = ap.parse_args()
    if args.no_display:
        args.display = "none"
    report(measure(args.plan, args.condition, args.seconds, args.display))


def measure(plan_path: str, condition: str, seconds: float | None = None, display: str = "inprocess") -> dict:
    """One real-time run of `condition` through the platform process (the run-in stretched to make
    it `seconds` long unless None); the figures :func:`report` prints (``late_ms``: each tick's
    start lateness, ms; ``p99_ms``). Also what ``benchmarks/run.py`` measures."""
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.plan import load_plan, parse_plan, plan_sha256
    from hoexp.recording import read_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.station.platform_link import PlatformLink
    from hoexp.station.realtime import RealTimeClock
    from hoexp.station.transport import open_session

    plan = load_plan(plan_path)
    text = Path(plan_path).read_text()
    if seconds is not None and abs(plan.timing.run_in_s + plan.timing.measurement_window_s - seconds) > 0.5:
        data = yaml.safe_load(text)
        data["timing"]["run_in_s"] = round(max(seconds - plan.timing.measurement_window_s, 1.0), 2)
        data["timing"]["fade_in_s"] = min(data["timing"].get("fade_in_s", 0.0), data["timing"]["run_in_s"])
        text = yaml.safe_dump(data)
        plan = parse_plan(text)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    zs = open_session(endpoint)  # this process is the station's router
    proc = subprocess.Popen(
        [sys.executable, "-m", "hoexp", "platform", plan_path, "--endpoint", endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )
    link = render = screen = display_proc = None
    try:  # the platform (and display) processes end with the benchmark, also when it fails
        proc.stdout.readline()
        link = PlatformLink(zs, "lab", plan.timing.dt_s)
        link.require_alive(10)
        link.round_trips = []
        on_tick = None
        put_s: list[float] = []
        if display == "session":
            from hoexp.station.display_link import SessionDisplay

            display_proc = subprocess.Popen(
                [sys.executable, "-m", "hoexp", "display", plan_path, "--windowed", "--endpoint", endpoint],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            while "display ready" not in (display_proc.stdout.readline() or "display ready"):
                pass
            screen = SessionDisplay(zs, "lab")
            screen.require_alive(20)
            look = dict(display=plan.conditions[condition].display, full_scale_deg=plan.display.full_scale_deg)
            screen.show("tracking", **look)
            perf = time.perf_counter

            def on_tick(s):
                t = perf()
                screen.put_values(s)
                put_s.append(perf() - t)

        if display == "inprocess":
            from hoexp.station.pfd import PrimaryFlightDisplay
            from hoexp.station.pfd_render import RenderLoop

            render = RenderLoop(PrimaryFlightDisplay.for_condition(plan, condition)).start()
            on_tick = lambda s: render.update(s.e, s.f_t, s.x)  # noqa: E731
        source = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, 0.15))
        spec = RunSpec(plan, text, plan_sha256(plan_path), "bench", condition, "measurement", 1, clock="realtime")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "bench.mcap"
            r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
            hooks = {} if screen is None else dict(on_start=screen.attach)
            clock = RealTimeClock(plan.timing.tick_rate_hz)
            result = execute_run(spec, path, source, link, clock=clock, on_tick=on_tick, **hooks)
            figures = screen.detach() if screen is not None else None
            r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
            run = read_run(path)
    finally:
        if render is not None:
            render.stop()
        if display_proc is not None:
            if screen is not None:
                screen.close()
            display_proc.terminate()
            display_proc.wait(20)
        if link is not None:
            link.close()
        zs.close()  # an open zenoh session can keep the interpreter from exiting
        proc.terminate()
        proc.wait(20)
    late = run.signals["tick_lateness"] * 1e3
    return dict(
        plan=plan,
        display=display,
        run=run,
        result=result,
        late_ms=late,
        p99_ms=float(np.percentile(late, 99)),
        wall_s=t1 - t0,
        cpu=(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime) / (t1 - t0),
        rtt_ms=np.array(link.round_trips) * 1e3,
        put_s=put_s,
        figures=figures,
        frames=getattr(render, "frames", None) if render is not None else None,
    )


def report(m: dict) -> None:
    """Print the figures of :func:`measure`."""
    plan, run, result, display, put_s, figures = (
        m[k] for k in ("plan", "run", "result", "display", "put_s", "figures")
    )
    late, cpu, rtt = m["late_ms"], m["cpu"], m["rtt_ms"]
    s = run.signals
    if late.max() > 10:
        print(
            "late ticks (> 10 ms):",
            [(int(k), round(float(v), 1)) for k, v in zip(np.flatnonzero(late > 10), late[late > 10])][:20],
        )
    end = [e for e in run.events if e["kind"] == "run_end"][0]
    why = f" ({result.reason})" if result.reason else ""
    print(f"run: {result.status}{why}, {len(late)} ticks, {m['wall_s']:.1f} s wall, scheduling: {end['scheduling']}")
    if put_s:
        worst = np.argsort(put_s)[-5:]
        print(
            "slowest puts at ticks",
            sorted(int(i) for i in worst),
            [round(put_s[i] * 1e3, 1) for i in sorted(worst)],
            "ms",
        )
    print(
        f"tick start lateness: p50 {np.percentile(late, 50):.3f} ms, p99 {np.percentile(late, 99):.3f} ms, "
        f"max {late.max():.3f} ms; overruns {end['overruns']}"
    )
    print(
        f"tick compute: p50 {np.percentile(s['tick_compute'] * 1e3, 50):.3f} ms, "
        f"p99 {np.percentile(s['tick_compute'] * 1e3, 99):.3f} ms"
    )
    drawn = {"none": "no PFD", "inprocess": "PFD thread", "session": "values to the display process"}[display]
    print(f"display: {display}; loop process CPU: {cpu * 100:.1f} % of one core (tick + writer + {drawn} + zenoh)")
    if rtt.size:
        d = plan.platform.delay_s * 1e3
        print(
            f"setpoint -> state round trip ({rtt.size} samples): p50 {np.percentile(rtt, 50):.2f} ms, "
            f"p99 {np.percentile(rtt, 99):.2f} ms; minus the {d:.0f} ms platform delay: "
            f"p50 {np.percentile(rtt, 50) - d:.2f} ms, p99 {np.percentile(rtt, 99) - d:.2f} ms"
        )
    if m["frames"] is not None:
        print(f"PFD frames drawn: {m['frames']}")
    if figures is not None:
        put_us = np.array(put_s) * 1e6
        print(
            f"display/values put: p50 {np.percentile(put_us, 50):.1f} us, p99 {np.percentile(put_us, 99):.1f} us, "
            f"max {put_us.max():.1f} us ({put_us.size} puts)"
        )
        print(
            f"session display: {figures['frames']} frames, interval median {figures['interval_median_ms']:.2f} ms, "
            f"max {figures['interval_max_ms']:.2f} ms, dropped {figures['dropped_frames']}; lag tick -> flip "
            f"median {figures['lag_median_ms']:.2f} ms, p95 {figures['lag_p95_ms']:.2f} ms, "
            f"max {figures['lag_max_ms']:.2f} ms; recorded frames {len(run.frames['k'])}"
        )


if __name__ == "__main__":
    main()
