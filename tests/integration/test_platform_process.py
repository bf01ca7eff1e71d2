"""The real-time loop with the platform stand-in as a real process over zenoh on loopback."""

import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port
from support import listening, record_timing, token_seen, wait_until

from hoexp.errors import ExitStatus, HoexpError
from hoexp.experiment.run import RunSpec, execute_run
from hoexp.plan import load_plan, plan_sha256
from hoexp.recording import read_run
from hoexp.sim.closed_loop import remnant_gain
from hoexp.sim.sources import ModelPilotSource
from hoexp.station.platform_link import PlatformLink
from hoexp.station.realtime import RealTimeClock
from hoexp.station.transport import open_session


def _run(plan_path, link, out: Path, condition="C3"):
    plan = load_plan(plan_path)
    link.require_alive(5.0)
    spec = RunSpec(
        plan, plan_path.read_text(), plan_sha256(plan_path), "1", condition, "measurement", 1, clock="realtime"
    )
    source = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, 0.1))
    return plan, execute_run(spec, out, source, link, clock=RealTimeClock(plan.timing.tick_rate_hz))


def _lags(setpoint, platform, skip=50, max_lag=10):
    """Per tick k >= skip: the lag L (ticks) with platform[k] == setpoint[k - L] exactly (-1: none)."""
    out = []
    for k in range(skip, len(platform)):
        match = [lag for lag in range(max_lag + 1) if platform[k] == setpoint[k - lag]]
        out.append(match[0] if match else -1)
    return np.array(out)


def test_realtime_run_through_the_platform_process(station, short_plan, tmp_path):
    proc, link, _ = station
    plan, result = _run(short_plan, link, tmp_path / "run.mcap")
    assert result.status == "completed"
    run = read_run(tmp_path / "run.mcap")
    s = run.signals
    assert run.complete and len(s["t"]) == plan.timing.n_ticks
    np.testing.assert_allclose(np.diff(s["t"]), 0.01, rtol=1e-9)  # one sample every 10 ms
    # a bounded count, not a speed goal: at most 5 % of ticks started after their successor's deadline
    # (one stall of a loaded machine's other core lasts up to ~0.15 s); the figure is benchmarks' to judge
    assert np.mean(s["tick_lateness"] >= 0.010) <= 0.05, np.sort(s["tick_lateness"])[-20:]
    record_timing("tick_lateness_max_s", float(np.max(s["tick_lateness"])), 0.010)
    lags = _lags(s["setpoint_yaw"], s["platform_yaw"])
    assert np.all(lags >= 0)  # the platform returns exactly what was sent, delayed
    # 30 ms +- one tick (the transport adds ~1 ms; a loaded machine may add a tick now and then)
    assert np.median(lags) in (2, 3, 4) and np.mean((lags >= 2) & (lags <= 4)) > 0.9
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
    session = open_session(f"tcp/127.0.0.1:{free_port()}")
    link = PlatformLink(session, "lab", 0.01)
    with pytest.raises(HoexpError, match="no motion platform is alive"):
        link.require_alive(0.5)
    session.close()


def test_session_with_the_platform_process_exits_when_done(tmp_path, short_plan):
    """Issue 12: `hoexp session --platform zenoh` used to hang in threading._shutdown after its
    summary (and after the 'no platform alive' error) until killed."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [
        sys.executable,
        "-m",
        "hoexp",
        "session",
        str(short_plan),
        "--subject",
        "1",
        "--recordings",
        str(tmp_path / "rec"),
        "--clock",
        "realtime",
        "--speed",
        "4",
        "--platform",
        "zenoh",
        "--endpoint",
        endpoint,
    ]
    t0 = time.monotonic()
    refused = subprocess.run(cmd, capture_output=True, text=True, timeout=60)  # no platform running: no hang
    assert refused.returncode == ExitStatus.REFUSED and "no motion platform is alive" in refused.stderr
    record_timing("session_refused_without_platform_s", time.monotonic() - t0, 30.0)
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) as session:
        # the session is the router; the platform connects to it
        wait_until(
            lambda: listening(endpoint) or session.poll() is not None, 60, f"the session listening on {endpoint}"
        )
        platform = subprocess.Popen(
            [sys.executable, "-m", "hoexp", "platform", str(short_plan), "--endpoint", endpoint],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            t0 = time.monotonic()
            out, _ = session.communicate(timeout=120)  # it exits when done: no hang
            assert session.returncode == 0, out
            assert "recordings:" in out
            record_timing("session_with_platform_process_s", time.monotonic() - t0, 90.0)
        finally:
            platform.terminate()
            platform.wait(timeout=20)


def _run_while(background, stop, plan_path, link, out):
    """A real-time run with `background` running on a thread until the run ends (then `stop` is set)."""
    thread = threading.Thread(target=background, daemon=True)
    thread.start()
    try:
        return _run(plan_path, link, out)[1]
    finally:
        stop.set()
        thread.join()


def _publisher(endpoint):
    session = open_session(endpoint)
    return session, session.declare_publisher("hoexp/lab/motion/setpoint")


def test_rogue_setpoints_are_rejected_and_reported_during_a_run(station, short_plan, tmp_path):
    """Issue 12: a +10 deg publisher during a real C3 run moved the platform up to 22 deg off the
    loop's setpoint and the run was recorded as completed. Now the platform applies only the
    running run's setpoints and reports the others."""
    import os

    from hoexp.station.transport import MOTION

    proc, link, endpoint = station
    rogue_session, rogue = _publisher(endpoint)
    rejected = []
    rogue_session.declare_subscriber("hoexp/lab/platform/rejected", lambda s: rejected.append(s.payload.to_bytes()))
    stop = threading.Event()

    def flood():
        while link.k < 100 and not stop.wait(0.005):  # 1 s into the run, as in the probe
            pass
        token, k = os.urandom(16), 0
        while not stop.wait(0.01):
            rogue.put(MOTION.pack(token, k, k * 0.01, 10.0, 0.0, 0.0))
            k += 1

    try:
        result = _run_while(flood, stop, short_plan, link, tmp_path / "run.mcap")
    finally:
        rogue_session.close()
    assert result.status == "completed", result.reason
    s = read_run(tmp_path / "run.mcap").signals
    assert np.all(_lags(s["setpoint_yaw"], s["platform_yaw"]) >= 0)  # it followed the loop only
    assert rejected and b"another run" in rejected[0]


def test_platform_rejects_nonsense_and_slews(station):
    import json
    import os

    from hoexp.station.transport import MOTION

    _, link, endpoint = station
    session, pub = _publisher(endpoint)
    states, rejected = [], []
    session.declare_subscriber("hoexp/lab/platform/state", lambda s: states.append(MOTION.unpack(s.payload.to_bytes())))
    session.declare_subscriber(
        "hoexp/lab/platform/rejected", lambda s: rejected.append(json.loads(s.payload.to_bytes()))
    )
    token = os.urandom(16)
    wait_until(lambda: token_seen(session, "hoexp/lab/platform/alive"), 30, "the platform's token at this session")
    try:
        values = [math.nan, math.inf, -math.inf, 1e9, -1e9] + [20.0 if i % 2 else -20.0 for i in range(100)]
        for k, yaw in enumerate(values):
            pub.put(MOTION.pack(token, k, k * 0.01, yaw, 0.0, 0.0))
            time.sleep(0.01)
        pub.put(b"short")
        wait_until(lambda: any("bytes" in r["reason"] for r in rejected), 30, "the short message's rejection")
    finally:
        session.close()
    reasons = {r["reason"] for r in rejected}
    assert (
        "non-finite setpoint" in reasons and any("travel" in r for r in reasons) and any("bytes" in r for r in reasons)
    )
    ours = [st for st in states if st[0] == token]
    yaw = np.array([st[3] for st in ours])
    assert len(ours) > 50 and np.all(np.isfinite(yaw)) and np.all(np.abs(yaw) <= 30.0)  # the default travel
    # slewed at the plan's 200 deg/s (2 deg a tick), not the 40 deg jumps of before
    assert np.max(np.abs(np.diff(yaw))) <= 200.0 * 0.01 + 1e-9
    assert link.alive


def test_a_client_faking_platform_states_never_yields_a_completed_run(station, short_plan, tmp_path):
    """Issue 12: a client holding the platform's liveliness token and publishing states after the
    real platform died let the run complete with platform yaw 0 throughout."""
    import os

    from hoexp.station.transport import MOTION

    proc, link, endpoint = station
    proc.kill()
    proc.wait()
    fake = open_session(endpoint)
    token = fake.liveliness().declare_token("hoexp/lab/platform/alive")
    pub = fake.declare_publisher("hoexp/lab/platform/state")
    stop = threading.Event()

    def beat():
        k, other = 0, os.urandom(16)
        while not stop.wait(0.01):
            pub.put(MOTION.pack(other, k, math.nan, 0.0, 0.0, 0.0))
            k += 1

    try:
        result = _run_while(beat, stop, short_plan, link, tmp_path / "run.mcap")
    finally:
        token.undeclare()
        fake.close()
    assert result.status == "invalid" and "another run's states" in result.reason
