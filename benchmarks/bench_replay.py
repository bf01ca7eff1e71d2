"""Replay benchmark (issue 6): converting a 90 s run to .rrd, and the live sink's cost to the tick.

    .venv/bin/python benchmarks/bench_replay.py [RUN.mcap ...] [--repeat 5] [--no-live]

Without files it records one 90 s run (8,992 ticks) of the roggenkamper2016_yaw plan per display
(C1 compensatory, P0 pursuit) with the fast clock. For each file it reports the wall time of
``hoexp.replay_cli.convert`` (read the MCAP, send every entity, write the .rrd), split into
reading, sending and flushing, as the median and max of ``--repeat`` conversions in this process
(the first one also pays the imports and pygame's start). Goal: a few seconds.

Then the live sink: the cost of one ``sink(sample)`` call from the tick, and a real-time run of
the smoke plan's C3 (22.5 s, simulated pilot, platform model) without and with a
``RerunLiveSink`` saving to a file, comparing tick start lateness and tick compute time (p50/p99/max).
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "experiment_plans" / "roggenkamper2016_yaw.yaml"


def _spec(plan_path: Path, condition: str, clock: str = "fast"):
    from hoexp.experiment.run import RunSpec
    from hoexp.plan import parse_plan, plan_sha256

    text = plan_path.read_text()
    plan = parse_plan(text)
    return plan, RunSpec(plan, text, plan_sha256(plan_path), "1", condition, "measurement", 1, clock=clock)


def _record(out: Path, condition: str, clock=None, on_tick=None, plan_path: Path = PLAN):
    from hoexp.experiment.run import execute_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource

    plan, spec = _spec(plan_path, condition, "fast" if clock is None else "realtime")
    source = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, 0.1))
    execute_run(spec, out, source, PlatformModel(plan.platform, plan.timing.dt_s), clock=clock, on_tick=on_tick)
    return plan, spec


def bench_convert(path: Path, repeat: int, tmp: Path) -> None:
    from hoexp.recording import read_run
    from hoexp.replay import log as rp
    from hoexp.replay.blueprint import run_blueprint

    rows = []
    for i in range(repeat):
        out = tmp / f"bench_{i}.rrd"
        t0 = time.perf_counter()
        run = read_run(path)
        t1 = time.perf_counter()
        rec = rp.new_recording(rp.recording_id_for(run.metadata, run.start_time_ns, run.path))
        rec.save(out, default_blueprint=run_blueprint())
        rp.log_run(rec, run)
        t2 = time.perf_counter()
        rec.flush()
        rec.disconnect()
        t3 = time.perf_counter()
        rows.append((t1 - t0, t2 - t1, t3 - t2, t3 - t0, out.stat().st_size))
    first, rest = rows[0], rows[1:] or rows
    med = [statistics.median(r[j] for r in rest) for j in range(4)]
    print(
        f"{path.name} ({run.n_ticks} ticks, {run.metadata.get('condition')}, "
        f"{rp.display_of(run)[0]}): {first[4] / 1e6:.1f} MB .rrd"
    )
    print(
        f"  first conversion: total {first[3]:.2f} s (read {first[0]:.3f}, send {first[1]:.3f}, flush {first[2]:.3f})"
    )
    print(
        f"  later ({len(rest)}): median total {med[3]:.2f} s (read {med[0]:.3f}, send {med[1]:.3f}, "
        f"flush {med[2]:.3f}), max {max(r[3] for r in rest):.2f} s"
    )


def _stats(name: str, v: np.ndarray) -> str:
    v = np.asarray(v) * 1e3
    return f"{name} p50 {np.percentile(v, 50):.3f} p99 {np.percentile(v, 99):.3f} max {v.max():.3f} ms"


def bench_live(tmp: Path) -> None:
    from hoexp.recording import read_run
    from hoexp.replay.live import RerunLiveSink
    from hoexp.sim.signals import TICK_FIELDS, TickSample
    from hoexp.station.realtime import RealTimeClock

    _, spec = _spec(PLAN, "C1")
    sink = RerunLiveSink.for_spec(spec, save=tmp / "call.rrd", rate_hz=5.0)
    sample = TickSample(*([0.5] * len(TICK_FIELDS)))
    n = 50_000
    t0 = time.perf_counter()
    for _ in range(n):
        sink(sample)
    per_call = (time.perf_counter() - t0) / n
    sink.close()
    print(f"live sink: sink(sample) costs {per_call * 1e9:.0f} ns per call from the tick")

    from hoexp.plan import resolve_plan_path

    smoke = Path(resolve_plan_path("smoke"))
    for label in ("without sink", "with RerunLiveSink"):
        out = tmp / f"live_{label.split()[0]}.mcap"
        live = None
        if label != "without sink":
            live = RerunLiveSink.for_spec(_spec(smoke, "C3", "realtime")[1], save=tmp / "live.rrd", rate_hz=5.0)
        try:
            _record(out, "C3", clock=RealTimeClock(100.0), on_tick=live, plan_path=smoke)
        finally:
            if live is not None:
                live.close()
        s = read_run(out).signals
        extra = f"; sink sent {live.sent} samples, {live.errors} errors" if live else ""
        print(
            f"  real-time {len(s['t'])} ticks {label}: {_stats('lateness', s['tick_lateness'])}; "
            f"{_stats('compute', s['tick_compute'])}{extra}"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="*", help="recordings to convert (default: record a 90 s C1 and P0 run)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-live", action="store_true", help="skip the live-sink test (two 22.5 s real-time runs)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        files = [Path(f) for f in args.files]
        if not files:
            for cond in ("C1", "P0"):
                t0 = time.perf_counter()
                _record(tmp / f"{cond}.mcap", cond)
                print(f"recorded a 90 s {cond} run (fast clock) in {time.perf_counter() - t0:.1f} s")
                files.append(tmp / f"{cond}.mcap")
        t0 = time.perf_counter()
        importlib.import_module("rerun")
        importlib.import_module("hoexp.replay.blueprint")
        print(f"import rerun + hoexp.replay: {time.perf_counter() - t0:.2f} s")
        for f in files:
            bench_convert(f, args.repeat, tmp)
        if not args.no_live:
            bench_live(tmp)
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
