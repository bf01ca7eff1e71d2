"""The operator console: runs a subject's session run by run, with the loop and the
platform as processes.

:class:`ConsoleController` holds the logic (tested without a terminal): it starts the
platform stand-in, asks :func:`~hoexp.session.session_progress` for the next run, starts a
loop process (``hoexp run``) for it, follows its live status over zenoh, and journals every
operator action in the subject's ``session.log.jsonl``. ``--auto`` runs the whole session
non-interactively; otherwise :mod:`hoexp.console_tui` shows it in a Textual terminal UI.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from hoexp.errors import HoexpError
from hoexp.experiment.run import parse_run_id
from hoexp.experiment.session import NextRun, journal, scan_condition, session_progress
from hoexp.plan import Plan
from hoexp.plan.names import check_name
from hoexp.recording.lock import SessionLock
from hoexp.recording.paths import run_folder
from hoexp.station.transport import decode_json, key, open_session


class ConsoleController:
    """Drive one subject's session.

    Parameters
    ----------
    plan_path : Path
    plan : Plan
    subject : str
    recordings : Path
    endpoint : str
        Loopback zenoh endpoint shared with the loop and platform processes.
    station : str
    loop_args : list of str
        Extra arguments for every ``hoexp run`` (pilot, clock, speed, display...).
    """

    def __init__(
        self,
        plan_path: Path,
        plan: Plan,
        subject: str,
        recordings: Path,
        *,
        endpoint: str,
        station: str = "lab",
        loop_args=(),
        log=print,
    ):
        check_name("subject id", subject)
        self.plan_path, self.plan, self.subject = Path(plan_path), plan, subject
        self.order = plan.condition_order(subject)
        self.recordings = Path(recordings)
        self.endpoint, self.station, self.loop_args, self.log = endpoint, station, list(loop_args), log
        self.session_dir = run_folder(self.recordings, plan.name, subject, self.order[0]).parent
        # The console holds the subject's folder for its whole life and hands the lock to each loop process.
        self.lock = SessionLock(self.session_dir, "hoexp console").acquire()
        self.status: dict = {"state": "idle"}
        self.platform_alive = False
        self.last: dict | None = None
        self.loop_proc: subprocess.Popen | None = None
        self.platform_proc: subprocess.Popen | None = None
        self.zsession = open_session(endpoint)
        self._subs = [
            self.zsession.declare_subscriber(key(station, "loop", "status"), self._on_status),
            self.zsession.liveliness().declare_subscriber(
                key(station, "platform", "alive"), self._on_token, history=True
            ),
        ]

    # -- zenoh callbacks -------------------------------------------------------------------
    def _on_status(self, sample) -> None:
        try:
            self.status = decode_json(sample)
        except ValueError:
            pass

    def _on_token(self, sample) -> None:
        import zenoh

        self.platform_alive = sample.kind == zenoh.SampleKind.PUT

    # -- processes ---------------------------------------------------------------------------
    def _hoexp(self, *args) -> list[str]:
        return [sys.executable, "-m", "hoexp", *args, "--endpoint", self.endpoint, "--station", self.station]

    def start_platform(self, timeout_s: float = 20.0) -> None:
        """Start the platform stand-in on this machine (on a lab network: wait for the lab's platform)."""
        if self.platform_proc is not None and self.platform_proc.poll() is None:
            return
        if os.environ.get("HOEXP_ZENOH_CONFIG"):  # a lab network: the platform runs on its own machine
            deadline = time.monotonic() + timeout_s
            while not self.platform_alive:
                if time.monotonic() > deadline:
                    raise HoexpError(
                        f"no platform on the network holds {key(self.station, 'platform', 'alive')}; start "
                        "`hoexp platform PLAN --zenoh-config platform.json5` on the platform's machine"
                    )
                time.sleep(0.05)
            return
        self.platform_proc = subprocess.Popen(
            self._hoexp("platform", str(self.plan_path)),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        journal(self.session_dir, "operator_start_platform", platform_pid=self.platform_proc.pid)
        deadline = time.monotonic() + timeout_s
        while not self.platform_alive:
            if self.platform_proc.poll() is not None or time.monotonic() > deadline:
                raise HoexpError("the platform process did not come up (try `hoexp platform PLAN` by hand to see why)")
            time.sleep(0.05)

    def progress(self):
        return session_progress(self.plan, self.subject, self.recordings, self.log, recover_killed=True)

    def start_run(self, nxt: NextRun, action: str = "start") -> None:
        if self.running:
            raise HoexpError(f"run {self.status.get('run_id')} is still going; abort it first")
        journal(self.session_dir, f"operator_{action}", condition=nxt.condition, run_id=nxt.run_id, why=nxt.why)
        cmd = self._hoexp(
            "run",
            str(self.plan_path),
            "--subject",
            self.subject,
            "--recordings",
            str(self.recordings),
            "--condition",
            nxt.condition,
            "--kind",
            nxt.kind,
            "--index",
            str(nxt.index),
            "--attempt",
            str(nxt.attempt),
            *self.loop_args,
        )
        self.current = nxt
        self.status = {"state": "starting", "run_id": nxt.run_id, "condition": nxt.condition}
        pass_fds, env = self.lock.pass_to_child()
        self.loop_proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            pass_fds=pass_fds,
            env=env,
        )

    @property
    def running(self) -> bool:
        return self.loop_proc is not None and self.loop_proc.poll() is None

    def abort(self) -> None:
        if self.running:
            journal(self.session_dir, "operator_abort", run_id=self.current.run_id)
            self.loop_proc.send_signal(signal.SIGTERM)

    def repeat_next(self) -> NextRun | None:
        """The slot of the last run again, as its next attempt."""
        if self.last is None:
            return None
        kind, index, _ = parse_run_id(self.last["run_id"])
        folder = run_folder(self.recordings, self.plan.name, self.subject, self.last["condition"])
        slot = scan_condition(folder, self.log).get((kind, index))
        attempts = len(slot.attempts) if slot else 0
        return NextRun(self.last["condition"], kind, index, attempts + 1, "repeated by the operator")

    def wait_run(self) -> dict:
        out, err = self.loop_proc.communicate()
        line = next((ln for ln in reversed(out.splitlines()) if ln.startswith("{")), None)
        if line is None:
            msg = (err.strip().splitlines() or ["no output"])[-1]
            self.last = None
            journal(self.session_dir, "run_failed_to_start", run_id=self.current.run_id, error=msg)
            raise HoexpError(f"the loop process for {self.current.run_id} failed: {msg}")
        self.last = json.loads(line)
        journal(
            self.session_dir, "run_end", **{k: self.last[k] for k in ("run_id", "condition", "status", "rms_e_deg")}
        )
        return self.last

    def run_auto(self) -> list:
        """Run every remaining run of the session, as an operator pressing 'start next' would."""
        journal(self.session_dir, "console_auto_start", order=self.order)
        self.start_platform()
        while True:
            progress, nxt = self.progress()
            if nxt is None:
                break
            self.log(f"  next: {nxt.condition} {nxt.run_id} ({nxt.why})")
            self.start_run(nxt)
            try:
                res = self.wait_run()
            except HoexpError as exc:  # the loop process died (killed, crashed): its file is recovered next
                self.log(f"  ! {exc}")
                if nxt.attempt >= 3:
                    raise
                continue
            self.log(
                f"  {res['condition']} {res['run_id']:<16} RMS e = {res['rms_e_deg']:6.3f} deg  [{res['status']}]"
                + (f" {res['reason']}" if res.get("reason") else "")
            )
            if res["status"] != "completed" and nxt.attempt >= 3:
                raise HoexpError(f"{nxt.run_id}: three attempts failed (last: {res['reason']})")
        journal(self.session_dir, "console_auto_end")
        return progress

    def close(self) -> None:
        self.abort()
        if self.loop_proc is not None:
            try:
                self.loop_proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.loop_proc.kill()
        if self.platform_proc is not None and self.platform_proc.poll() is None:
            self.platform_proc.terminate()
            try:
                self.platform_proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.platform_proc.kill()
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self.zsession.close()
        self.lock.release()
