"""How the console stops a run: motion first, the reason afterwards.

Every way of stopping a run from the console (``a``; quitting with ``q`` or ctrl+q once
confirmed; Ctrl-C; SIGTERM or SIGHUP to the console; the console closing or crashing) takes
one path: :func:`stop_run` sends SIGTERM to the loop process at once (it ramps the platform to
neutral from its next tick, records the ramp, releases the platform:
:mod:`hoexp.station.stopping`), and only then is the reason asked for. :func:`give_reason`
sends it, a JSON line on the loop's stdin, whenever it comes (typed seconds later, or "console
closed"); the loop writes it into the recording's ``run_end``. The loop waits for it at most
two minutes, and sees the console gone (end of its stdin) if the console dies first.
"""

from __future__ import annotations

import json
import signal
import subprocess
from dataclasses import dataclass

from hoexp.errors import HoexpError
from hoexp.experiment.session import check_reason, journal

CONSOLE_CLOSED = "console closed"
"""The reason of a run stopped because the console was closed (quit, Ctrl-C, a signal, a crash)."""


@dataclass
class PendingStop:
    """A stop the console asked for, while its run's loop process ends."""

    run_id: str
    what: str
    """Who asked: ``a`` (the abort key) or :data:`CONSOLE_CLOSED`."""
    reason: str | None = None
    """The operator's reason, checked (None: not given yet)."""


def reason_text(stop: PendingStop, before_run: bool = False) -> str:
    """The reason as the recording and the journal's ``run_end`` say it."""
    if stop.what == CONSOLE_CLOSED:
        return CONSOLE_CLOSED + (" before the run began" if before_run else "")
    head = "aborted by the operator" + (" before the run began" if before_run else "")
    return f"{head}: {stop.reason}" if stop.reason else f"{head} (no reason given)"


def stop_run(ctl, what: str = "a", reason: str | None = None) -> bool:
    """Stop `ctl`'s running run now (motion first); False if none runs. With `reason`, it is sent
    at once; otherwise :func:`give_reason` sends it later."""
    if not ctl.running:
        return False
    if ctl.stopping is not None:  # already stopping: the ramp goes on; a reason may still come
        if reason is not None:
            give_reason(ctl, reason)
        return True
    ctl.stopping = PendingStop(ctl.current.run_id, what)
    try:
        ctl.loop_proc.send_signal(signal.SIGTERM)  # first: the platform returns to neutral
    except ProcessLookupError:
        pass
    journal(ctl.session_dir, "operator_abort", run_id=ctl.current.run_id, by=what)
    if reason is not None or what == CONSOLE_CLOSED:
        give_reason(ctl, CONSOLE_CLOSED if what == CONSOLE_CLOSED else reason)
    return True


def give_reason(ctl, reason: str) -> None:
    """The operator's reason for the stop (or "" for none): journaled, sent to the loop process
    (for the recording's ``run_end``), and put on the last result if the run ended meanwhile."""
    stop = ctl.stopping or ctl.last_stop
    if stop is None or stop.reason is not None:
        return
    stop.reason = "" if stop.what == CONSOLE_CLOSED else check_reason(reason)
    journal(
        ctl.session_dir, "operator_abort_reason", run_id=stop.run_id, reason=stop.reason, recorded=reason_text(stop)
    )
    pipe = ctl.reason_pipe
    if ctl.stopping is stop and pipe is not None:
        try:
            pipe.write(json.dumps({"reason": reason_text(stop)}) + "\n")
            pipe.flush()
        except (OSError, ValueError):  # the loop process has ended (or never read it)
            pass
    last = ctl.last
    ended = ctl.stopping is not stop and last is not None and last.get("run_id") == stop.run_id
    if ended and last.get("status") == "aborted":  # the run ended before the reason came: its result says it now
        before = "before the run began" in (last.get("reason") or "")
        last["reason"] = reason_text(stop, before)


def settle(ctl, res: dict, recorded: bool) -> None:
    """The result of a run the console stopped: the reason as the console knows it (the loop's
    ``run_end`` already has it when the reason came in time)."""
    stop = ctl.stopping
    ctl.stopping, ctl.last_stop = None, stop
    if stop is None:
        return
    if res["status"] != "aborted":
        ctl.log(f"{stop.run_id} had ended ({res['status']}) before the abort took effect; its result stands")
        return
    before = not recorded or "before the run began" in (res.get("reason") or "")
    if before or stop.reason is not None or not res.get("reason"):
        res["reason"] = reason_text(stop, before)


def close_pipe(ctl) -> None:
    if ctl.reason_pipe is not None:
        try:
            ctl.reason_pipe.close()
        except OSError:
            pass
        ctl.reason_pipe = None


def wait_loop(ctl, timeout_s: float = 10.0) -> None:
    """Wait for the loop process (its ramp, at most 1 s, and the file's close); kill it after `timeout_s`."""
    if ctl.loop_proc is None:
        return
    try:
        ctl.loop_proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        ctl.loop_proc.kill()
        ctl.loop_proc.wait()


def stop_for_close(ctl) -> bool:
    """Stop `ctl`'s running run because the console closes; True if one was stopped."""
    if ctl is None or not ctl.running:
        return False
    try:
        ctl.abort(what=CONSOLE_CLOSED)
    except HoexpError:  # the journal failed; the stop (SIGTERM first) has gone out
        pass
    return True
