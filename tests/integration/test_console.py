"""The operator console: --auto end to end with real processes, and the Textual UI driven by keys."""

import asyncio
import json
import subprocess
import sys
import time

import pytest
from conftest import PLANS, free_port

from hoexp.console.tui import ConsoleApp
from hoexp.errors import ExitStatus
from hoexp.plan import load_plan
from hoexp.recording import read_run


@pytest.mark.slow
def test_console_auto_runs_the_smoke_plan_in_real_time(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "console",
            str(PLANS / "smoke.yaml"),
            "--auto",
            "--recordings",
            str(tmp_path),
            "--endpoint",
            endpoint,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # completed, or "[completed, below quality (...)]" on a loaded machine (the run still counts)
    assert proc.stdout.count("[completed]") + proc.stdout.count("[completed, below quality (") == 6
    assert "progress: runs 0/6 done, 6 to go | time " in proc.stdout  # progress and ETA lines
    assert "progress: runs 6/6 done, 0 to go" in proc.stdout and "left ~0:00" in proc.stdout
    from hoexp.experiment.session import session_progress

    progress, nxt = session_progress(load_plan(PLANS / "smoke.yaml"), "1", tmp_path)
    assert nxt is None and all(len(p.training_rms) == 1 and len(p.measurement_rms) == 2 for p in progress)
    c3 = read_run(tmp_path / "smoke/1/C3/measurement-02.mcap")
    assert c3.complete and c3.metadata["clock"] == "realtime"
    end = c3.end_event
    # a bounded count of late ticks, as in test_platform_process: a loop that cannot keep 100 Hz
    # overruns nearly every tick; with a CPU-bound job on the other core 7 of 2248 were seen
    assert end["status"] == "completed" and end["overruns"] <= 0.05 * end["ticks"], end
    s = c3.signals
    assert abs(s["platform_yaw"]).max() > 0.5  # motion went through the platform process
    log = [json.loads(line) for line in (tmp_path / "smoke/1/session.log.jsonl").read_text().splitlines()]
    events = [e["event"] for e in log]
    assert events.count("operator_start") == 6 and "operator_start_platform" in events


def test_tui_starts_and_records_a_run_by_key(tmp_path):
    plan_path = PLANS / "smoke.yaml"
    app = ConsoleApp(
        plan_path,
        load_plan(plan_path),
        "2",
        tmp_path,
        f"tcp/127.0.0.1:{free_port()}",
        "lab",
        ["--clock", "fast", "--platform", "model", "--pilot", "model"],
        start_platform=False,
    )

    async def drive():
        async with app.run_test() as pilot:
            await pilot.pause()
            assert app.next_run.run_id == "training-01" and app.next_run.condition == "C3"
            await pilot.press("s")
            deadline = time.monotonic() + 60
            while app.ctl.last is None and time.monotonic() < deadline:
                await pilot.pause(0.2)
            await pilot.pause(0.5)
            assert app.ctl.last["status"] == "completed"
            assert app.next_run.run_id == "measurement-01"
            await pilot.press("r")  # repeat the last run as its second attempt (Enter: no reason)
            await pilot.pause()
            await pilot.press("enter")
            deadline = time.monotonic() + 60
            while (app.ctl.running or app.ctl.last["run_id"] != "training-01-a2") and time.monotonic() < deadline:
                await pilot.pause(0.2)
            await pilot.press("q")

    asyncio.run(drive())
    assert (tmp_path / "smoke/2/C3/training-01.mcap").is_file()
    assert (tmp_path / "smoke/2/C3/training-01-a2.mcap").is_file()
    events = [json.loads(line)["event"] for line in (tmp_path / "smoke/2/session.log.jsonl").read_text().splitlines()]
    assert events[0] == "operator_start_router"  # no router ran on the test's port: the console started one
    assert events[1:3] == ["operator_start", "run_end"] and "operator_repeat" in events


def test_loop_process_with_display_records_a_run(tmp_path):
    env = dict(__import__("os").environ, SDL_VIDEODRIVER="dummy")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "run",
            "smoke",
            "--subject",
            "1",
            "--condition",
            "C3",
            "--kind",
            "training",
            "--index",
            "1",
            "--recordings",
            str(tmp_path),
            "--clock",
            "fast",
            "--platform",
            "model",
            "--display",
            "--endpoint",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "completed" and out["rms_e_deg"] > 0
    assert read_run(out["path"]).complete


def test_loop_process_rejects_unknown_condition(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "run",
            "smoke",
            "--subject",
            "1",
            "--condition",
            "C9",
            "--kind",
            "training",
            "--index",
            "1",
            "--recordings",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == ExitStatus.REFUSED and "allowed: C0, C3" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_console_auto_keeps_one_participant_display_up_for_the_whole_session(tmp_path):
    """--display session: the console starts `hoexp display` once, every run draws on it (its frame
    counter runs on from recording to recording: one process, one window) and it is stopped at the end."""
    import os

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    cmd = [sys.executable, "-m", "hoexp", "console", str(PLANS / "smoke.yaml"), "--auto", "--speed", "4"]
    cmd += ["--display", "session", "--countdown-s", "0.5", "--recordings", str(tmp_path), "--endpoint", endpoint]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count("[completed]") + proc.stdout.count("[completed, below quality (") == 6, proc.stdout
    log = [json.loads(line) for line in (tmp_path / "smoke/1/session.log.jsonl").read_text().splitlines()]
    started = [e for e in log if e["event"] == "operator_start_display"]
    assert len(started) == 1, started
    runs = sorted((tmp_path / "smoke/1").rglob("*.mcap"), key=lambda p: read_run(p).start_time_ns)
    assert len(runs) == 6
    frames = [read_run(p).frames["frame"] for p in runs]
    assert all(len(f) > 30 for f in frames)  # every run was drawn
    firsts, lasts = [int(f[0]) for f in frames], [int(f[-1]) for f in frames]
    assert all(b > a for a, b in zip(lasts, firsts[1:])), (firsts, lasts)  # one display process throughout
    for p in runs:
        figures = read_run(p).end_event["display_frames"]
        assert figures["frames"] > 30 and figures["dropped_frames"] <= 5, figures
    pid = started[0]["pid"]
    deadline = time.monotonic() + 10
    while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not os.path.exists(f"/proc/{pid}")  # stopped with the console
