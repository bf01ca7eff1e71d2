"""One run of the console's session: its loop process started, waited for, and its result.

:func:`start_run` journals the operator's action and starts ``hoexp run`` for the next run with
the session lock lent to it (its stdin kept for a stop's reason, :mod:`hoexp.console.stopping`);
:func:`wait_run` waits for it, reads its result line (or journals why there is none) and
journals the run's end. :class:`~hoexp.console.controller.ConsoleController` calls them.
"""

from __future__ import annotations

import json
import math
import subprocess
import time

from hoexp.console import keeper as kp
from hoexp.console import stopping
from hoexp.errors import ExitStatus, FaultError, HoexpError
from hoexp.experiment.session import NextRun, check_reason, journal
from hoexp.recording.paths import run_folder

__all__ = ["start_run", "wait_run"]


def start_run(ctl, nxt: NextRun, action: str = "start", reason: str = "") -> None:
    """Start the loop process (``hoexp run``) of `nxt` for `ctl`, journaled as ``operator_<action>``
    (``start``, or ``repeat`` with the operator's reason); refused while a run is going, after the
    session was ended, and for a run with motion while no platform is alive."""
    if ctl.running:
        raise HoexpError(f"run {ctl.current.run_id} is still going; abort it first")
    if ctl.ended is not None:
        raise HoexpError(f"the session was ended ({ctl.ended or 'no reason given'}); open it again to go on")
    if (refused := kp.motion_refusal(ctl, nxt)) is not None:
        journal(ctl.session_dir, f"operator_{action}_refused", condition=nxt.condition, run_id=nxt.run_id)
        raise HoexpError(refused)
    extra = {"reason": check_reason(reason)} if action != "start" or reason else {}
    journal(ctl.session_dir, f"operator_{action}", condition=nxt.condition, run_id=nxt.run_id, why=nxt.why, **extra)
    cmd = ctl._hoexp(
        "run",
        str(ctl.plan_path),
        "--subject",
        ctl.subject,
        "--recordings",
        str(ctl.recordings),
        "--condition",
        nxt.condition,
        "--kind",
        nxt.kind,
        "--index",
        str(nxt.index),
        "--attempt",
        str(nxt.attempt),
        "--reason-from-stdin",
        *ctl.loop_args,
    )
    ctl.current, ctl.trace, ctl.stopping = nxt, [], None
    ctl.status = {"state": "starting", "run_id": nxt.run_id, "condition": nxt.condition, "t": 0.0}
    ctl.break_until = None
    pass_fds, env = ctl.lock.pass_to_child()
    env.update(kp.CHILD_ENV)
    ctl._run_started = time.monotonic()
    ctl.loop_proc = subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        pass_fds=pass_fds,
        env=env,
    )
    # Kept apart, so that communicate() does not close it: its end of file means "console gone".
    ctl.reason_pipe, ctl.loop_proc.stdin = ctl.loop_proc.stdin, None


def wait_run(ctl) -> dict:
    """Wait for `ctl`'s loop process; its result (an abort during its start-up is an abort too)."""
    out, err = ctl.loop_proc.communicate()
    wall_s = time.monotonic() - ctl._run_started
    line = next((ln for ln in reversed(out.splitlines()) if ln.startswith("{")), None)
    nxt, aborted = ctl.current, ctl.stopping is not None
    code = ctl.loop_proc.returncode
    stopping.close_pipe(ctl)
    if line is None and not aborted:  # with an abort pending, any end without a result is that abort
        msg = (err.strip().splitlines() or ["no output"])[-1]
        ctl.last, ctl.status = None, {"state": "idle"}
        refused = code in (ExitStatus.USAGE, ExitStatus.REFUSED)
        journal(
            ctl.session_dir,
            "run_refused" if refused else "run_failed",
            run_id=nxt.run_id,
            exit_status=code,
            error=msg,
            recorded=(
                run_folder(ctl.recordings, ctl.plan.name, ctl.subject, nxt.condition) / f"{nxt.run_id}.mcap"
            ).exists(),
        )
        error = HoexpError if refused else FaultError
        raise error(f"the loop process for {nxt.run_id} {'refused' if refused else 'failed'} (exit {code}): {msg}")
    if line is None:  # SIGTERM before the run began: nothing recorded
        res = dict(run_id=nxt.run_id, condition=nxt.condition, run_kind=nxt.kind, status="aborted")
        res.update(rms_e_deg=math.nan, reason="before the run began")
    else:
        try:
            res = json.loads(line)
            res["status"], res["run_id"], res["condition"]  # noqa: B018  (the fields used below)
        except (ValueError, KeyError, TypeError) as exc:
            ctl.last, ctl.status = None, {"state": "idle"}
            raise FaultError(f"the loop process for {nxt.run_id} printed a bad result line ({exc})") from None
        if res.get("status") == "completed" and math.isfinite(ctl.speed):
            ctl.overheads_s.append(wall_s - ctl.duration_s / ctl.speed)
    stopping.settle(ctl, res, recorded=line is not None)
    ctl.last, ctl.status = res, {"state": "idle", "last": res}
    ctl.runs_since_break += 1
    journal(
        ctl.session_dir,
        "run_end",
        **{k: res.get(k) for k in ("run_id", "condition", "status", "rms_e_deg", "reason")},
        exit_status=ctl.loop_proc.returncode,
    )
    return res
