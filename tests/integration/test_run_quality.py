"""A run below the plan's quality limits (issue 21), end to end with real runs: a real-time run
under limits so tight that no real-time run meets them (no tick may start 1 µs late) is recorded
`completed` with the verdict `below quality`, its result line says so, the console's RMS table
marks it, and `hoexp analyze --exclude-below-quality` leaves it out of the average (real CLI,
real MCAP files). Fast-clock runs of the same plan have no lateness to judge: `ok`."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hoexp.console import estimate as est
from hoexp.experiment.quality import status_text
from hoexp.experiment.session import NextRun, session_progress
from hoexp.plan import load_plan, plan_sha256
from hoexp.recording import read_run
from hoexp.station.loop import StationOptions, run_one

GRID = "n_a=1-2,n_be=1-2,n_ke=0-2,n_bx=0-1,n_kx=0-1"


@pytest.fixture()
def tight_plan(short_plan):
    data = yaml.safe_load(short_plan.read_text())
    data["name"] = "rt_tight"
    data["training"]["measurement_runs"] = 2
    data["quality"] = {"late_tick_ms": 0.001, "max_late_tick_fraction": 0.0}
    path = short_plan.with_name("rt_tight.yaml")
    path.write_text(yaml.safe_dump(data))
    return path


def _run(plan_path, root, kind, index, clock):
    plan = load_plan(plan_path)
    text = plan_path.read_text()
    nxt = NextRun("C0", kind, index, 1, "test")
    opts = StationOptions(clock=clock, platform="model", pilot="model", display="none")
    return run_one(plan, text, plan_sha256(plan_path), "1", nxt, root, opts, log=lambda m: None)


def _analyze(root, out, *extra):
    cmd = [sys.executable, "-m", "hoexp", "analyze", str(root), "--out", str(out), "--grid", GRID, "--no-progress"]
    proc = subprocess.run([*cmd, *extra], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    with open(out / "runs.csv", newline="", encoding="utf-8") as fh:
        runs = {Path(r["file"]).stem: r for r in csv.DictReader(fh)}
    with open(out / "conditions.csv", newline="", encoding="utf-8") as fh:
        groups = list(csv.DictReader(fh))
    return proc.stdout, runs, groups


def test_a_run_below_the_plans_limits_is_marked_in_recording_console_and_analysis(tight_plan, tmp_path):
    root = tmp_path / "rec"
    _run(tight_plan, root, "training", 1, "fast")
    below = _run(tight_plan, root, "measurement", 1, "realtime")
    ok = _run(tight_plan, root, "measurement", 2, "fast")

    # the result line (and recording/closed, the same dict) carries the verdict; the status stays completed
    assert below["status"] == "completed" and below["quality"]["verdict"] == "below quality"
    failed = {f["figure"]: f for f in below["quality"]["failed"]}
    assert failed["late_tick_fraction"]["limit"] == 0.0 and failed["late_tick_fraction"]["value"] > 0
    assert status_text(below["status"], below["quality"]).startswith("completed, below quality (")
    assert "of ticks more than 0.001 ms late > 0 %" in status_text(below["status"], below["quality"])
    assert ok["status"] == "completed" and ok["quality"] == dict(
        verdict="ok", failed=[], figures=ok["quality"]["figures"]
    )
    assert ok["quality"]["figures"]["late_tick_fraction"] is None  # the fast clock: lateness does not apply

    # the recording read back
    run = read_run(below["path"])
    end = run.end_event
    assert end["status"] == "completed" and end["quality"] == below["quality"] and run.quality == "below quality"
    figures = end["quality"]["figures"]
    assert figures["late_ticks"] == round(figures["late_tick_fraction"] * end["ticks"])
    assert figures["overruns"] == end["overruns"] and figures["dropped_frame_fraction"] is None  # no display
    assert read_run(ok["path"]).quality == "ok"

    # the console's RMS table: the run counts for the session, marked with "!"
    progress, _ = session_progress(load_plan(tight_plan), "1", root)
    c0 = next(p for p in progress if p.condition == "C0")
    assert c0.measurement_below == [True, False] and c0.training_below == [False]
    assert est.trend_text(c0).count("!") == 1 and est.trend_text(c0).split("M ")[1].split()[0].endswith("!")

    # hoexp analyze: the verdict per run; averaged with every run, or without the one below quality
    stdout, runs, groups = _analyze(root, tmp_path / "all")
    assert {k: r["quality"] for k, r in runs.items()} == {"measurement-01": "below quality", "measurement-02": "ok"}
    assert [g["n_runs"] for g in groups] == ["2"]
    per_run = json.loads(next((tmp_path / "all" / "runs").glob("*measurement-01.json")).read_text())
    assert per_run["quality"] == "below quality" and per_run["quality_details"] == below["quality"]

    stdout, runs, groups = _analyze(root, tmp_path / "good", "--exclude-below-quality")
    assert set(runs) == {"measurement-01", "measurement-02"}  # each still identified on its own
    assert [g["n_runs"] for g in groups] == ["1"]
    averaged = json.loads(next((tmp_path / "good" / "conditions").glob("*.json")).read_text())
    assert [Path(f).stem for f in averaged["files"]] == ["measurement-02"]
    skipped = [line for line in stdout.splitlines() if "measurement-01.mcap" in line]
    assert len(skipped) == 1 and "skipped" in skipped[0] and "below quality" in skipped[0]
    assert "--exclude-below-quality" in skipped[0]


def test_a_real_time_run_through_the_platform_process_is_judged_from_its_own_signals(station, short_plan, tmp_path):
    """Every figure that applies is judged (no display here), and the recorded verdict is the one the
    recording's own signals give: the platform figure recomputed from the recorded setpoints and states."""
    from hoexp.experiment.quality import figures_of, judge, platform_extra_lag_ms
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.station.realtime import RealTimeClock

    _, link, _ = station
    plan = load_plan(short_plan)
    link.require_alive(5.0)
    spec = RunSpec(plan, short_plan.read_text(), plan_sha256(short_plan), "1", "C3", "measurement", 1, clock="realtime")
    source = ModelPilotSource(plan, "C3", k_n=remnant_gain(plan, "C3", 0.1))
    result = execute_run(spec, tmp_path / "run.mcap", source, link, clock=RealTimeClock(plan.timing.tick_rate_hz))
    run = read_run(result.path)  # completed, or invalid on a machine so loaded that the platform fell silent
    quality, s = run.end_event["quality"], run.signals
    assert quality == result.quality
    figures = quality["figures"]
    lag = platform_extra_lag_ms(s["setpoint_yaw"], s["platform_yaw"], plan.platform, plan.timing.dt_s)
    assert lag is not None and figures["platform_extra_lag_ms"] == lag and lag % 10.0 == 0.0  # whole ticks
    late = int((s["tick_lateness"] > plan.quality.late_tick_ms / 1e3).sum())
    assert figures["late_ticks"] == late and figures["overruns"] == run.end_event["overruns"]
    assert figures["dropped_frame_fraction"] is None and figures["display_lag_p95_ms"] is None
    again = judge(
        figures_of(ticks=run.n_ticks, overruns=figures["overruns"], late_ticks=late, platform_extra_lag_ms=lag),
        plan.quality,
    )
    assert again == quality
    print(
        f"platform {lag} ms behind the model, {late} late ticks, {figures['overruns']} overruns: {quality['verdict']}"
    )
