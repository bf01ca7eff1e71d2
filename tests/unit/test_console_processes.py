"""The console's ownership of station processes (hoexp.console.processes.OwnedProcess), with real
child processes; the liveliness token is a flag the test sets (the zenoh side is tested in
tests/integration/test_console.py)."""

from __future__ import annotations

import sys
import threading

import pytest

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
