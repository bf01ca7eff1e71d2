"""The console's ownership of station processes (hoexp.console.processes.OwnedProcess), with real
child processes; the liveliness token is a flag the test sets (the zenoh side is tested in
tests/integration/test_console.py)."""

from __future__ import annotations

import json
import sys
import threading
import time

import pytest

from hoexp.console.keeper import MAX_RESTARTS, Keeper
from hoexp.console.processes import OwnedProcess
from hoexp.errors import FaultError

SLEEPER = [sys.executable, "-c", "import time; print('started', flush=True); time.sleep(60)"]


def owned(tmp_path, token: dict, argv=SLEEPER) -> OwnedProcess:
    return OwnedProcess("display", argv, lambda: token["alive"], "hoexp/lab/display/alive", tmp_path)


def test_a_process_holding_the_token_is_used_not_started_again(tmp_path):
    token = {"alive": True}
    p = owned(tmp_path, token)
    p.ensure(timeout_s=2)
    assert p.proc is None and not (tmp_path / "session.log.jsonl").exists()


def test_started_once_and_kept_while_its_token_is_there(tmp_path):
    token = {"alive": False}
    p = owned(tmp_path, token)
    threading.Timer(0.8, lambda: token.update(alive=True)).start()
    try:
        p.ensure(timeout_s=10)
        pid = p.pid
        assert pid is not None and "operator_start_display" in (tmp_path / "session.log.jsonl").read_text()
        p.ensure(timeout_s=10)
        assert p.pid == pid  # never a second window
        token["alive"] = False  # ours hangs (no token): replaced, the old one stopped
        threading.Timer(0.8, lambda: token.update(alive=True)).start()
        old = p.proc
        p.ensure(timeout_s=10)
        assert old.poll() is not None and p.pid not in (None, pid)
    finally:
        p.stop()
    assert p.proc.poll() is not None


def test_a_process_that_never_holds_its_token_is_a_fault_and_is_stopped(tmp_path):
    p = owned(tmp_path, {"alive": False})
    with pytest.raises(
        FaultError, match=r"the display process held no hoexp/lab/display/alive after 1 s; its output: "
    ):
        p.ensure(timeout_s=1)
    assert p.proc.poll() is not None and "started" in p.log_path.read_text()


def test_a_process_that_exits_is_a_fault_naming_its_last_line(tmp_path):
    argv = [sys.executable, "-c", "import sys; print('hoexp: error: no such plan'); sys.exit(4)"]
    p = owned(tmp_path, {"alive": False}, argv)
    with pytest.raises(FaultError, match=r"the display process exited; .*\(hoexp: error: no such plan\)"):
        p.ensure(timeout_s=10)


def _dead(p, deadline_s: float = 30.0) -> None:
    deadline = time.monotonic() + deadline_s
    while p.proc.poll() is None:
        assert time.monotonic() < deadline, "the process did not exit"
        time.sleep(0.02)


def test_the_keeper_restarts_a_dying_process_three_times_then_gives_up_until_started_again(tmp_path):
    argv = [sys.executable, "-c", "import sys; print('hoexp: error: the base is unplugged'); sys.exit(3)"]
    p = owned(tmp_path, {"alive": False}, argv)
    log: list[str] = []
    keeper = Keeper([p], log.append, closed=lambda: True)
    p.spawn()
    for n in range(1, MAX_RESTARTS + 1):
        _dead(p)
        assert keeper.check() == ["display"] and f"restart {n} of {MAX_RESTARTS}" in log[-1]
    _dead(p)
    assert keeper.check() == [] and "display" in keeper.given_up
    assert "died 4 times within 60 s" in log[-1] and "(hoexp: error: the base is unplugged)" in log[-1]
    assert "Press p" in log[-1]
    assert keeper.check() == [] and len(log) == MAX_RESTARTS + 1  # said once
    events = [json.loads(line)["event"] for line in (tmp_path / "session.log.jsonl").read_text().splitlines()]
    assert events.count("process_restart") == MAX_RESTARTS and events[-1] == "process_given_up"
    p.spawn()  # the operator starts it again (p): watched again, with a fresh count
    _dead(p)
    assert keeper.check() == ["display"] and "display" not in keeper.given_up and "restart 1 of" in log[-1]
    p.stop()


def test_the_keeper_leaves_a_process_stopped_on_purpose_and_one_it_did_not_start(tmp_path):
    p, q = owned(tmp_path, {"alive": False}), owned(tmp_path, {"alive": True})
    keeper = Keeper([p, q], lambda text: None, closed=lambda: True)
    p.spawn()
    p.stop()
    assert p.proc.poll() is not None and p.died() is None and q.died() is None
    assert keeper.check() == []
