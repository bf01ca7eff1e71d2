"""One owner of the station's connection (``hoexp router``) and a console that keeps what it owns
running, with real processes on a free loopback port: killing any one process leaves every other
one running and the console's health names the right one; a dead process the console started is
started again (journaled); a run with motion is refused at once without a platform."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import PLANS, free_port

from hoexp.console.controller import ConsoleController
from hoexp.errors import FaultError, HoexpError
from hoexp.experiment.session import NextRun
from hoexp.plan import load_plan
from hoexp.station.transport import connected_routers, open_session

SMOKE = PLANS / "smoke.yaml"


def _until(pred, what: str, timeout_s: float = 60.0, ctl=None):
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(
                f"not within {timeout_s} s: {what}" + (f" (health: {ctl.health_text()})" if ctl else "")
            )
        time.sleep(0.02)


def _start(*args, endpoint: str, word: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hoexp", *args, "--endpoint", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines, deadline = [], time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if word in line:
            return proc
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"{args[0]} not ready: {''.join(lines)}")


def _events(ctl) -> list[dict]:
    return [json.loads(line) for line in (ctl.session_dir / "session.log.jsonl").read_text().splitlines()]


def test_a_standalone_command_is_a_client_of_a_running_router_and_a_second_router_is_refused():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(HoexpError, match="no router of the station on .* within 0.3 s"):
        open_session(endpoint, mode="client", wait_s=0.3)
    router = _start("router", endpoint=endpoint, word="router ready")
    try:
        session = open_session(endpoint)  # auto: a client of the running router, not a second router
        try:
            assert connected_routers(session) == 1
        finally:
            session.close()
        second = subprocess.run(
            [sys.executable, "-m", "hoexp", "router", "--endpoint", endpoint],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 4 and "another process holds it" in second.stderr, second.stderr
    finally:
        router.terminate()
        assert router.wait(timeout=20) == 0


def test_a_run_with_motion_is_refused_at_once_while_no_platform_is_alive(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    plan = load_plan(SMOKE)
    router = _start("router", endpoint=endpoint, word="router ready")  # by hand: the console uses it
    try:
        ctl = ConsoleController(SMOKE, plan, "1", tmp_path, endpoint=endpoint)
        try:
            assert ctl.router.proc is None
            _until(lambda: "router alive" in ctl.health_text(), "the console sees the router", ctl=ctl)
            assert "platform NOT alive (p starts it)" in ctl.health_text()
            moving = next(c for c in plan.conditions if plan.conditions[c].has_motion)
            nxt = NextRun(moving, "training", 1, 1, "test")
            with pytest.raises(HoexpError, match=r"moves the platform and no platform is alive .*press p to start it"):
                ctl.start_run(nxt)
            assert ctl.loop_proc is None  # no loop process was started to find out
            assert "operator_start_refused" in [e["event"] for e in _events(ctl)]
        finally:
            ctl.close()
        assert router.poll() is None  # not the console's: it leaves it running
    finally:
        router.terminate()
        router.wait(timeout=20)


@pytest.mark.slow
def test_killing_any_one_process_leaves_the_others_running_and_the_health_names_it(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    plan = load_plan(SMOKE)
    rec = tmp_path / "rec"
    ctl = ConsoleController(SMOKE, plan, "1", rec, endpoint=endpoint, loop_args=["--display", "session"])
    analysis_cmd = ("analysis-service", "--out", str(tmp_path / "live"), "--recordings", str(rec), "--no-catch-up")
    analysis = None
    try:
        assert ctl.router.started_here  # no router ran: the console started its own
        ctl.start_platform(timeout_s=60)
        ctl.keeper.enabled = False  # the test steps the keeper itself (check() below)
        analysis = _start(*analysis_cmd, endpoint=endpoint, word="analysis service ready")
        everyone = ("router alive", "platform alive", "display alive", "analysis alive")
        _until(lambda: all(w in ctl.health_text() for w in everyone), "all alive", ctl=ctl)

        def procs():
            return {"router": ctl.router.proc, "platform": ctl.platform.proc, "display": ctl.display.proc,
                    "analysis": analysis}  # fmt: skip

        def kill(name, shows):
            victim = procs()[name]
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=20)
            _until(lambda: all(w in ctl.health_text() for w in shows), f"{name} killed: {shows}", ctl=ctl)
            others = {n: p.poll() for n, p in procs().items() if n != name}
            assert others == dict.fromkeys(others), others  # every other one keeps running
            return ctl.health_text()

        text = kill("display", ["display NOT alive", "platform alive", "router alive", "analysis alive"])
        assert "LOST" not in text
        assert ctl.keeper.check() == ["display"]
        _until(lambda: all(w in ctl.health_text() for w in everyone), "display restarted", ctl=ctl)

        text = kill("platform", ["platform NOT alive", "display alive", "router alive", "analysis alive"])
        assert ctl.keeper.check() == ["platform"]
        _until(lambda: all(w in ctl.health_text() for w in everyone), "platform restarted", ctl=ctl)

        kill("analysis", ["analysis not running", "platform alive", "display alive", "router alive"])
        assert ctl.keeper.check() == []  # not the console's: started again by hand
        analysis = _start(*analysis_cmd, endpoint=endpoint, word="analysis service ready")
        _until(lambda: all(w in ctl.health_text() for w in everyone), "analysis back", ctl=ctl)

        # the loop process, killed during a run: the run fails, nobody else notices
        _, nxt = ctl.progress()
        ctl.start_run(nxt)
        _until(lambda: ctl.status.get("state") == "running", "the run runs", ctl=ctl)
        ctl.loop_proc.send_signal(signal.SIGKILL)
        with pytest.raises(FaultError, match=r"failed \(exit -9\)"):
            ctl.wait_run()
        assert all(p.poll() is None for p in procs().values())
        assert all(w in ctl.health_text() for w in everyone), ctl.health_text()

        text = kill("router", ["connection to the station LOST", "the console restarts its router"])
        assert "platform NOT alive" not in text and "display NOT alive" not in text  # no process is blamed
        assert ctl.keeper.check() == ["router"]
        _until(lambda: all(w in ctl.health_text() for w in everyone), "all reconnected to the new router", ctl=ctl)

        restarts = [(e["name"], e["exit_status"]) for e in _events(ctl) if e["event"] == "process_restart"]
        assert restarts == [("display", -9), ("platform", -9), ("router", -9)]
    finally:
        ctl.close()
        if analysis is not None:
            analysis.terminate()
            analysis.wait(timeout=20)
    assert all(p.poll() is not None for p in (ctl.router.proc, ctl.platform.proc, ctl.display.proc))


def test_the_keeper_thread_restarts_a_dead_platform_with_a_line_in_the_log(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log: list[str] = []
    ctl = ConsoleController(SMOKE, load_plan(SMOKE), "1", tmp_path, endpoint=endpoint, log=log.append)
    try:
        ctl.start_platform(timeout_s=60)
        old = ctl.platform.proc
        os.kill(old.pid, signal.SIGKILL)
        _until(lambda: ctl.platform.proc is not old and ctl.health.platform_alive, "platform restarted", ctl=ctl)
        assert any(f"the platform process (pid {old.pid}) exited (-9); started it again" in m for m in log), log
    finally:
        ctl.close()
