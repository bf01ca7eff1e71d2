"""Real-time loop benchmark (issue 4): a full-length run through the platform process over zenoh
with the PFD drawn (offscreen, 60 Hz, on its own thread).

    .venv/bin/python benchmarks/bench_realtime.py [--condition C3] [--seconds 90]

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
    ap.add_argument("--no-display", action="store_true")
    args = ap.parse_args()

    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.plan import load_plan, parse_plan, plan_sha256
    from hoexp.recording import read_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.station.platform_link import PlatformLink
    from hoexp.station.realtime import RealTimeClock
    from hoexp.station.transport import open_session

    plan = load_plan(args.plan)
    text = Path(args.plan).read_text()
    if abs(plan.timing.run_in_s + plan.timing.measurement_window_s - args.seconds) > 0.5:
        data = yaml.safe_load(text)
        data["timing"]["run_in_s"] = round(max(args.seconds - plan.timing.measurement_window_s, 1.0), 2)
        data["timing"]["fade_in_s"] = min(data["timing"].get("fade_in_s", 0.0), data["timing"]["run_in_s"])
        text = yaml.safe_dump(data)
        plan = parse_plan(text)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    zs = open_session(endpoint)  # this process is the station's router
    proc = subprocess.Popen(
        [sys.executable, "-m", "hoexp", "platform", args.plan, "--endpoint", endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )
    proc.stdout.readline()
    link = PlatformLink(zs, "lab", plan.timing.dt_s)
    link.require_alive(10)
    link.round_trips = []
    on_tick = None
    render = None
    if not args.no_display:
        from hoexp.station.pfd import PrimaryFlightDisplay
        from hoexp.station.pfd_render import RenderLoop

        render = RenderLoop(PrimaryFlightDisplay.for_condition(plan, args.condition)).start()
        on_tick = lambda s: render.update(s.e, s.f_t, s.x)  # noqa: E731
    source = ModelPilotSource(plan, args.condition, k_n=remnant_gain(plan, args.condition, 0.15))
    spec = RunSpec(plan, text, plan_sha256(args.plan), "bench", args.condition, "measurement", 1, clock="realtime")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        result = execute_run(spec, path, source, link, clock=RealTimeClock(plan.timing.tick_rate_hz), on_tick=on_tick)
        r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        run = read_run(path)
    if render is not None:
        render.stop()
    proc.terminate()
    s = run.signals
    late = s["tick_lateness"] * 1e3
    cpu = (r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime) / (t1 - t0)
    rtt = np.array(link.round_trips) * 1e3
    end = [e for e in run.events if e["kind"] == "run_end"][0]
    print(f"run: {result.status}, {len(late)} ticks, {t1 - t0:.1f} s wall, scheduling: {end['scheduling']}")
    print(
        f"tick start lateness: p50 {np.percentile(late, 50):.3f} ms, p99 {np.percentile(late, 99):.3f} ms, "
        f"max {late.max():.3f} ms; overruns {end['overruns']}"
    )
    print(
        f"tick compute: p50 {np.percentile(s['tick_compute'] * 1e3, 50):.3f} ms, "
        f"p99 {np.percentile(s['tick_compute'] * 1e3, 99):.3f} ms"
    )
    print(f"loop process CPU: {cpu * 100:.1f} % of one core (tick + writer + {'PFD' if render else 'no PFD'} + zenoh)")
    if rtt.size:
        d = plan.platform.delay_s * 1e3
        print(
            f"setpoint -> state round trip ({rtt.size} samples): p50 {np.percentile(rtt, 50):.2f} ms, "
            f"p99 {np.percentile(rtt, 99):.2f} ms; minus the {d:.0f} ms platform delay: "
            f"p50 {np.percentile(rtt, 50) - d:.2f} ms, p99 {np.percentile(rtt, 99) - d:.2f} ms"
        )
    if render is not None and getattr(render, "frames", None) is not None:
        print(f"PFD frames drawn: {render.frames}")


if __name__ == "__main__":
    main()
