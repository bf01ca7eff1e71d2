"""The real-time loop with the platform stand-in as a real process over zenoh on loopback."""

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hoexp.closed_loop import remnant_gain
from hoexp.errors import HoexpError
from hoexp.inputs import ModelPilotSource
from hoexp.plan import load_plan, plan_sha256
from hoexp.platform_link import PlatformLink
from hoexp.realtime import RealTimeClock
from hoexp.recording import read_run
from hoexp.run import RunSpec, execute_run
from hoexp.transport import open_session

from conftest import PLANS


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def short_plan(tmp_path):
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    data["name"] = "rt_short"
    data["timing"] = {"tick_rate_hz": 100, "measurement_window_s": 2.56, "run_in_s": 1.0, "fade_in_s": 0.5}
    path = tmp_path / "rt_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture()
def station(short_plan):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "hoexp", "platform", str(short_plan), "--endpoint", endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert "platform ready" in proc.stdout.readline()
    session = open_session(endpoint)
    link = PlatformLink(session, "lab", 0.01)
    yield proc, link, endpoint
    proc.kill()
    proc.wait()
    link.close()
    session.close()


def _run(plan_path, link, out: Path, condition="C3"):
    plan = load_plan(plan_path)
    link.require_alive(5.0)
    spec = RunSpec(plan, plan_path.read_text(), plan_sha256(plan_path), "1", condition, "measurement", 1,
                   clock="realtime")
    source = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, 0.1))
    return plan, execute_run(spec, out, source, link, clock=RealTimeClock(plan.timing.tick_rate_hz))


def _lag_ticks(setpoint, platform, skip=50):
    errs = [np.abs(platform[skip + lag:] - setpoint[skip:len(setpoint) - lag]).max() for lag in range(8)]
    return int(np.argmin(errs)), min(errs)


def test_realtime_run_through_the_platform_process(station, short_plan, tmp_path):
    proc, link, _ = station
    plan, result = _run(short_plan, link, tmp_path / "run.mcap")
    assert result.status == "completed"
    run = read_run(tmp_path / "run.mcap")
    s = run.signals
    assert run.complete and len(s["t"]) == plan.timing.n_ticks
    np.testing.assert_allclose(np.diff(s["t"]), 0.01, rtol=1e-9)  # one sample every 10 ms
    assert np.all(s["tick_lateness"] < 0.010)  # every tick started before its successor's deadline
    lag, err = _lag_ticks(s["setpoint_yaw"], s["platform_yaw"])
    assert lag in (2, 3, 4) and err < 1e-9  # 30 ms +- one tick, and the platform returns what was sent
    assert [e["kind"] for e in run.events][-1] == "run_end"


def test_platform_killed_mid_run_ramps_to_neutral_and_marks_invalid(station, short_plan, tmp_path):
    proc, link, _ = station
    threading.Timer(1.5, proc.kill).start()
    _, result = _run(short_plan, link, tmp_path / "run.mcap")
    assert result.status == "invalid" and "platform" in result.reason
    run = read_run(tmp_path / "run.mcap")
    assert run.complete  # readable and closed properly
    sp = run.signals["setpoint_yaw"]
    assert abs(sp[-1]) < 1e-12 and len(sp) < load_plan(short_plan).timing.n_ticks
    assert np.all(np.abs(np.diff(sp[-90:])) < 0.2)  # a ramp, not a jump
    assert any(e["kind"] == "fault" for e in run.events)


def test_run_with_motion_refuses_to_start_without_platform(tmp_path):
    session = open_session(f"tcp/127.0.0.1:{_free_port()}")
    link = PlatformLink(session, "lab", 0.01)
    with pytest.raises(HoexpError, match="no motion platform is alive"):
        link.require_alive(0.5)
    session.close()
