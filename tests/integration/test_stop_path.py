"""Issue 21: every way of stopping a run stops the motion first, within one tick, against real
parts: a ``hoexp platform`` process on a loopback zenoh port, a real loop process (``hoexp run``),
the recording read back. The recorded yaw setpoint starts the raised-cosine ramp to neutral at
the tick of the ``stop_requested`` event (the tick after the request), the run ends ``aborted``
with the reason in ``run_end`` (and in ``hoexp export``'s index and ``hoexp analyze``'s skip list),
the loop exits 130 and no process is left behind."""

import asyncio
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port

from hoexp.console.controller import ConsoleController
from hoexp.console.tui import ConsoleApp
from hoexp.plan import load_plan
from hoexp.recording import read_run
from hoexp.sim.platform import neutral_ramp

KEY_TO_RAMP = {}
"""Measured per path: (tick of the request's ramp start - tick running at the request), for the report."""


def _until(what, cond, timeout_s=60.0, step_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"timed out waiting for {what}")


def _hoexp(*args, endpoint):
    return [sys.executable, "-m", "hoexp", *args, "--endpoint", endpoint]


@pytest.fixture()
def short_plan(short_plan):
    """The short real-time plan made for stopping on a machine that may be loaded: 6 s of run-in (the
    stop comes at 1.5 s, whatever the key presses take), a platform silence of 0.5 s tolerated and
    room in its slew limits (these tests are about stopping, not about platform faults)."""
    import yaml

    data = yaml.safe_load(short_plan.read_text())
    data["timing"]["run_in_s"] = 6.0
    data["platform"].update(silence_timeout_s=0.5, rate_limit_deg_s=2000.0, acc_limit_deg_s2=100000.0)
    short_plan.write_text(yaml.safe_dump(data))
    return short_plan


@pytest.fixture()
def platform(short_plan):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        _hoexp("platform", str(short_plan), endpoint=endpoint), stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    assert b"platform ready" in proc.stdout.readline()
    yield endpoint
    proc.kill()
    proc.wait()


def _status_watch(endpoint):
    """The loop's latest status (zenoh), as a dict the test polls."""
    from hoexp.station.transport import decode_json, key, open_session

    session = open_session(endpoint)
    latest = {"k_max": -1}

    def on_status(sample):
        msg = decode_json(sample)
        latest.update(msg, k_max=max(latest["k_max"], msg.get("k", -1) if msg.get("state") == "running" else -1))

    sub = session.declare_subscriber(key("lab", "loop", "status"), on_status)
    return session, sub, latest


def _moving(status, proc):
    """True once the loop's status shows tick 150 (1.5 s in); AssertionError if the loop ended first."""
    if proc.poll() is not None:
        raise AssertionError(f"the loop process ended ({proc.returncode}): {proc.stdout.read()[-2000:]}")
    return status["k_max"] >= 150


def check_ramp(path: Path, ramp_s: float = 1.0) -> dict:
    """The recorded yaw setpoint ramps to neutral from the stop_requested tick; returns the events."""
    run = read_run(path)
    assert run.complete
    events = {e["kind"]: e for e in run.events}
    req, stopped, end = events["stop_requested"], events["stopped"], events["run_end"]
    k = req["k"]
    sp = run.signals["setpoint_yaw"]
    dt = load_plan_dt(run)
    n = round(ramp_s / dt)
    assert k > 100 and abs(sp[k - 1]) > 1e-3  # stopped while moving
    expected = np.array([neutral_ramp(sp[k - 1], i, n, dt)[0] for i in range(1, n + 1)])
    np.testing.assert_allclose(sp[k : k + n], expected, rtol=0, atol=1e-9)  # the ramp from tick k on
    assert len(sp) == k + n and sp[-1] == 0.0 and stopped["ramp_ticks"] == n
    assert run.signals["k"][k] == k
    assert end["status"] == "aborted"
    # key -> ramp, in ticks: the request came while tick k-1 ran (or between k-1 and k); tick k's
    # setpoint is the ramp's first step
    age_ticks = k - req["requested_in_tick"]
    assert age_ticks in (0, 1), req
    print(f"\n{path.name} stopped by {req['what']}: ramp from tick {k}, {age_ticks} tick(s) after the request")
    return dict(events=events, k=k, age_ticks=age_ticks)


def load_plan_dt(run) -> float:
    return float(np.median(np.diff(run.signals["t"])))


def _run_cmd(short_plan, rec, endpoint, *extra):
    return _hoexp(
        "run", str(short_plan), "--subject", "1", "--condition", "C3", "--kind", "measurement", "--index", "1",
        "--recordings", str(rec), "--clock", "realtime", "--platform", "zenoh", *extra, endpoint=endpoint,
    )  # fmt: skip


@pytest.mark.parametrize(
    "signum, reason",
    [(signal.SIGTERM, "SIGTERM"), (signal.SIGINT, "SIGINT (Ctrl-C)"), (signal.SIGHUP, "SIGHUP (terminal closed)")],
)
def test_a_signal_to_hoexp_run_ramps_the_platform_from_the_next_tick(platform, short_plan, tmp_path, signum, reason):
    endpoint = platform
    session, sub, status = _status_watch(endpoint)
    proc = subprocess.Popen(_run_cmd(short_plan, tmp_path, endpoint), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _until("the run to move", lambda: _moving(status, proc))
        proc.send_signal(signum)
        path = tmp_path / "rt_short" / "1" / "C3" / "measurement-01.mcap"
        _until("the stop in the recording", lambda: _has_event(path, "stop_requested"))
        proc.send_signal(signum)  # a second one during the ramp is noted, it does not skip the ramp
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        sub.undeclare()
        session.close()
    assert proc.returncode == 130, err
    res = json.loads(out.decode().strip().splitlines()[-1])
    assert res["status"] == "aborted" and res["reason"] == reason
    seen = check_ramp(Path(res["path"]))
    ev = seen["events"]
    assert ev["stop_requested"]["what"] == reason and ev["run_end"]["reason"] == reason
    assert ev["stopped"]["later_requests"] == [reason]
    _check_export(path, tmp_path / "export", reason)
    KEY_TO_RAMP[reason] = seen["age_ticks"]
    print(f"{reason}: ramp from tick {seen['k']}, {seen['age_ticks']} tick(s) after the request")


def _check_export(path: Path, out: Path, reason: str) -> None:
    """``hoexp export``'s index has the reason (and ``hoexp analyze``'s skip list, for a measurement run)."""
    subprocess.run(
        [sys.executable, "-m", "hoexp", "export", str(path), "--format", "csv", "--out", str(out)], check=True
    )
    rows = list(csv.DictReader((out / "index.csv").open()))
    assert rows[0]["reason"] == reason and rows[0]["status"] == "aborted"
    if "measurement" in path.name:
        from hoexp.reports.report import measurement_runs

        _, skipped = measurement_runs([path])
        assert skipped == [(path, f"not a completed run (status aborted: {reason})")]


def _console(short_plan, tmp_path, endpoint):
    plan = load_plan(short_plan)
    loop_args = ["--clock", "realtime", "--platform", "zenoh", "--pilot", "model"]
    return ConsoleController(short_plan, plan, "2", tmp_path / "rec", endpoint=endpoint, loop_args=loop_args)


def _processes_gone(ctl):
    procs = [ctl.loop_proc] + [getattr(p, "proc", None) for p in (ctl.platform, ctl.display)]
    return all(p is None or p.poll() is not None for p in procs)


def _running(ctl, t_s=1.5):
    def moving():
        if not ctl.running:
            out, err = ctl.loop_proc.communicate()
            raise AssertionError(f"the loop process ended ({ctl.loop_proc.returncode}): {out[-1000:]} {err[-2000:]}")
        return ctl.status.get("state") == "running" and (ctl.status.get("t") or 0.0) >= t_s

    return moving


def _recording(ctl) -> Path:
    return ctl.recordings / "rt_short" / "2" / ctl.current.condition / f"{ctl.current.run_id}.mcap"


def _has_event(path: Path, kind: str) -> bool:
    try:
        return any(e["kind"] == kind for e in read_run(path).events)
    except Exception:  # noqa: BLE001 - not written yet
        return False


def _has_stopped(path: Path) -> bool:
    return _has_event(path, "stopped")


def test_console_abort_stops_first_and_the_reason_typed_later_reaches_the_data(short_plan, tmp_path):
    ctl = _console(short_plan, tmp_path, f"tcp/127.0.0.1:{free_port()}")
    try:
        ctl.start_platform()
        _, nxt = ctl.progress()
        ctl.start_run(nxt)
        _until("the run to move", _running(ctl))
        assert ctl.abort()  # no reason yet: asked afterwards
        path = _recording(ctl)
        _until("the ramp's end in the recording", lambda: _has_stopped(path))
        assert ctl.running  # the loop waits for the reason, the platform released, the file flushed
        ctl.give_reason("the participant sneezed")
        res = ctl.wait_run()
        assert ctl.loop_proc.returncode == 130
    finally:
        ctl.close()
    assert _processes_gone(ctl)
    reason = "aborted by the operator: the participant sneezed"
    assert res["status"] == "aborted" and res["reason"] == reason
    seen = check_ramp(path)
    assert seen["events"]["run_end"]["reason"] == reason and seen["events"]["stop_requested"]["what"] == "SIGTERM"
    KEY_TO_RAMP["console a"] = seen["age_ticks"]
    _check_export(path, tmp_path / "export", reason)


def test_console_closed_during_a_run_stops_it_with_that_reason(short_plan, tmp_path):
    ctl = _console(short_plan, tmp_path, f"tcp/127.0.0.1:{free_port()}")
    try:
        ctl.start_platform()
        _, nxt = ctl.progress()
        ctl.start_run(nxt)
        _until("the run to move", _running(ctl))
        path = _recording(ctl)
        loop = ctl.loop_proc
    finally:
        ctl.close()  # stops the run (motion first), waits for it, stops the platform
    assert loop.returncode == 130 and _processes_gone(ctl)
    seen = check_ramp(path)
    assert seen["events"]["run_end"]["reason"] == "console closed"
    KEY_TO_RAMP["console closed"] = seen["age_ticks"]


def test_the_console_gone_without_a_word_stops_the_run(short_plan, tmp_path, platform):
    """A console that dies (its end of the loop's stdin closes) stops the run: "console closed"."""
    proc = subprocess.Popen(
        _run_cmd(short_plan, tmp_path, platform, "--reason-from-stdin"),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    session, sub, status = _status_watch(platform)
    try:
        _until("the run to move", lambda: _moving(status, proc))
        proc.stdin.close()
        proc.stdin = None  # communicate() must not flush it
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        sub.undeclare()
        session.close()
    assert proc.returncode == 130, err
    seen = check_ramp(Path(json.loads(out.decode().splitlines()[-1])["path"]))
    assert seen["events"]["stop_requested"]["what"] == "console closed"
    assert seen["events"]["run_end"]["reason"] == "console closed"


def _app(short_plan, tmp_path, endpoint):
    plan = load_plan(short_plan)
    args = ["--clock", "realtime", "--platform", "zenoh", "--pilot", "model"]
    return ConsoleApp(short_plan, plan, "2", tmp_path / "rec", endpoint, "lab", args)


async def _wait(pilot, what, cond, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await pilot.pause(0.05)


@pytest.mark.parametrize("keys", [("a",), ("q", "y"), ("ctrl+q", "y"), ("ctrl+c",)])
def test_the_console_keys_stop_the_run_motion_first(short_plan, tmp_path, keys):
    app = _app(short_plan, tmp_path, f"tcp/127.0.0.1:{free_port()}")
    seen = {}

    async def drive():
        async with app.run_test(size=(160, 50)) as pilot:
            await _wait(pilot, "the platform", lambda: app.ctl is not None and app.ctl.platform_alive)
            await pilot.press("s")
            await _wait(pilot, "the run to move", _running(app.ctl))
            seen["path"], seen["ctl"] = _recording(app.ctl), app.ctl
            for key in keys:
                await pilot.press(key)
            if keys == ("a",):
                await _wait(pilot, "the ramp's end", lambda: _has_stopped(seen["path"]))
                app.screen.query_one("#line").value = "cable pulled"  # typed after the ramp ended
                await pilot.press("enter")
                await _wait(pilot, "the run's end", lambda: not app.ctl.running and app.ctl.last is not None)
                await pilot.press("q")  # no run: quits at once
            await _wait(pilot, "the app's exit", lambda: not app.is_running, 30)

    asyncio.run(drive())
    ctl = seen["ctl"]
    assert _processes_gone(ctl) and ctl.zsession is None
    ev = check_ramp(seen["path"])
    reason = "aborted by the operator: cable pulled" if keys == ("a",) else "console closed"
    assert ev["events"]["run_end"]["reason"] == reason
    assert app.stopped_run == (keys != ("a",)) and app.return_value == (0 if keys == ("a",) else 130)
    KEY_TO_RAMP[f"tui {'+'.join(keys)}"] = ev["age_ticks"]


def test_quitting_during_a_run_can_be_refused(short_plan, tmp_path):
    app = _app(short_plan, tmp_path, f"tcp/127.0.0.1:{free_port()}")

    async def drive():
        async with app.run_test(size=(160, 50)) as pilot:
            await _wait(pilot, "the platform", lambda: app.ctl is not None and app.ctl.platform_alive)
            await pilot.press("s")
            await _wait(pilot, "the run to move", _running(app.ctl, 0.2))
            await pilot.press("q", "n")  # not quitting: the run goes on
            await _wait(pilot, "the run's end", lambda: not app.ctl.running and app.ctl.last is not None)
            assert app.ctl.last["status"] == "completed" and app.is_running
            await pilot.press("q")
            await _wait(pilot, "the app's exit", lambda: not app.is_running, 30)

    asyncio.run(drive())
    assert app.return_value == 0 and not app.stopped_run


@pytest.mark.parametrize("how", ["SIGTERM", "terminal closed"])
def test_hoexp_console_exits_130_on_sigterm_during_a_run(short_plan, tmp_path, how):
    """The console process itself (Textual in a pseudo-terminal): SIGTERM, or the terminal closing
    (SIGHUP; Textual's output then blocks on the dead terminal), stops the run first, closes
    everything, exits 130 and leaves no process of its station behind."""
    import pty

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = _hoexp(
        "console", str(short_plan), "--subject", "2", "--recordings", str(tmp_path / "rec"), "--clock", "realtime",
        "--pilot", "model", endpoint=endpoint,
    )  # fmt: skip
    pid, fd = pty.fork()
    if pid == 0:
        os.execvpe(cmd[0], cmd, dict(os.environ, TERM="xterm-256color", COLUMNS="160", LINES="50"))
    buf = bytearray()

    def read_some():
        import select

        while select.select([fd], [], [], 0)[0]:
            try:
                buf.extend(os.read(fd, 65536))
            except OSError:
                return True
        return False

    try:
        folder = tmp_path / "rec" / "rt_short" / "2"
        _until("the platform", lambda: read_some() or b"platform alive" in buf, 60)
        os.write(fd, b"s")
        _until("a recording", lambda: read_some() or list(folder.glob("*/*.mcap")), 60)
        path = next(folder.glob("*/*.mcap"))
        _until("the run to move", lambda: read_some() or _ticks(path) >= 150, 60)
        if how == "SIGTERM":
            os.kill(pid, signal.SIGTERM)
        else:
            os.close(fd)  # the terminal closes: the kernel sends SIGHUP to the console
            fd = None
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            if fd is not None:
                read_some()
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            raise AssertionError("the console did not exit")
    finally:
        if fd is not None:
            os.close(fd)
    assert os.waitstatus_to_exitcode(status) == 130
    ev = check_ramp(path)
    assert ev["events"]["run_end"]["reason"] == "console closed"
    KEY_TO_RAMP[f"console {how}"] = ev["age_ticks"]
    left = subprocess.run(["pgrep", "-f", f"--endpoint {endpoint}"], capture_output=True, text=True).stdout.split()
    assert not left, f"processes of the console's station left: {left}"
    events = [json.loads(line) for line in (folder / "session.log.jsonl").read_text().splitlines()]
    assert "operator_abort" in [e["event"] for e in events]


def _ticks(path: Path) -> int:
    try:
        return len(read_run(path).signals["t"])
    except Exception:  # noqa: BLE001 - nothing flushed yet
        return 0
