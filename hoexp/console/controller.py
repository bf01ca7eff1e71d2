"""The operator console: runs a subject's session run by run, with the loop and the
platform as processes.

:class:`ConsoleController` holds the logic (tested without a terminal): it starts the
platform stand-in, asks :func:`~hoexp.experiment.session.session_progress` for the next run,
starts a loop process (``hoexp run``, :mod:`hoexp.console.runs`) for it, follows its live
status (with the e trace) and the analysis service over zenoh, keeps the session's time
estimate and break schedule, and journals every operator action, with its reason, in the
subject's ``session.log.jsonl``.
A run is stopped motion first and asked about afterwards (:mod:`hoexp.console.stopping`).
``--auto`` runs the whole session non-interactively; otherwise :mod:`hoexp.console.tui` shows
it in a Textual terminal UI.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from hoexp.console import estimate as est
from hoexp.console import journal as jr
from hoexp.console import keeper as kp
from hoexp.console import runs, stopping, views
from hoexp.console.auto import run_auto
from hoexp.console.live import Health, check_analysis, check_status
from hoexp.errors import HoexpError
from hoexp.experiment.run import parse_run_id, run_id
from hoexp.experiment.session import NextRun, check_reason, journal, scan_condition, session_progress, skip_slot
from hoexp.plan import Plan
from hoexp.plan.names import check_name
from hoexp.recording.lock import SessionLock
from hoexp.recording.paths import run_folder
from hoexp.station.transport import decode_json, key, publish_json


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
    log : callable(str)
        Where messages go (Rich markup allowed: the TUI renders it, ``--auto`` prints it).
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
        self.speed = est.loop_speed(self.loop_args)
        self.duration_s = est.run_duration_s(plan)
        self.session_dir = run_folder(self.recordings, plan.name, subject, self.order[0]).parent
        # The console holds the subject's folder for its whole life and hands the lock to each loop process.
        self.lock = SessionLock(self.session_dir, "hoexp console").acquire()
        try:
            self._open(endpoint, station)
        except BaseException:
            self.lock.release()  # a console that could not open (zenoh, the journal) holds nothing
            raise

    def _open(self, endpoint: str, station: str) -> None:
        self.opened_s = time.monotonic()
        self.status: dict = {"state": "idle"}
        self.trace: list = []
        self.health = Health()
        self.last: dict | None = None
        self.current: NextRun | None = None
        self.loop_proc: subprocess.Popen | None = None
        self.overheads_s: list[float] = []
        self.ended: str | None = None
        """The operator's reason if the session was ended early."""
        self.break_until: float | None = None
        self.session_complete = False
        """Set once no run is left (the panels stop announcing breaks)."""
        self.stopping: stopping.PendingStop | None = None
        """The stop asked for the running run (its loop process is ending); None: none."""
        self.last_stop: stopping.PendingStop | None = None
        self.reason_pipe = None
        """The running loop process's stdin: the reason of a stop goes there (``--reason-from-stdin``)."""
        self._run_started = 0.0
        events = jr.read_journal(self.session_dir)
        self.runs_since_break = jr.runs_since_break(events)
        self.notes = jr.notes_of(events)
        self.details = jr.load_details(self.session_dir)
        self.router, self.platform, self.display = kp.owned_processes(self)
        self.zsession = None
        self.zsession = kp.connect(endpoint, self.router)
        try:
            self._subscribe(station)
        except BaseException:
            self.zsession.close()
            self.router.stop()
            raise

    def _subscribe(self, station: str) -> None:
        self.is_client = kp.connected_routers(self.zsession) > 0
        """A client of the station's router (the health panel then watches that connection)."""
        live = self.zsession.liveliness()
        self._subs = [
            self.zsession.declare_subscriber(key(station, "loop", "status"), self._on_status),
            self.zsession.declare_subscriber(key(station, "analysis", "summary"), self._on_summary),
            self.zsession.declare_subscriber(key(station, "analysis", "error"), self._on_error),
            *(
                live.declare_subscriber(key(station, part, "alive"), self._token(part), history=True)
                for part in ("platform", "analysis", "display", "router")
            ),
        ]
        self.display_session = _option(self.loop_args, "--display") == "session"
        """The loop draws on the participant's display process (``--display session``), which the
        console keeps up for the whole session."""
        self.keeper = kp.Keeper((self.router, self.platform, self.display), self.log, lambda: self.zsession is None)
        """Restarts the router, platform or display started here when one dies (bounded)."""
        self.keeper.start()

    # -- zenoh callbacks (zenoh's threads; each only replaces a reference) ---------------------
    def _on_status(self, sample) -> None:
        try:
            msg = check_status(decode_json(sample))
        except ValueError:
            msg = None
        if msg is None:
            self.health.dropped += 1
            return
        if not self.running or self.current is None or msg["run_id"] != self.current.run_id:
            return  # a late message of a run that is over, or another station's loop
        if msg["state"] == "running":
            self.trace = msg["trace"]
            self.status = {**msg, "duration_s": self.duration_s}

    def _on_summary(self, sample) -> None:
        self._analysis("summary", sample)

    def _on_error(self, sample) -> None:
        self._analysis("error", sample)

    def _analysis(self, kind: str, sample) -> None:
        try:
            self.health.add_analysis(check_analysis(kind, decode_json(sample)))
        except ValueError:
            self.health.dropped += 1

    @staticmethod
    def _put(sample) -> bool:
        import zenoh

        return sample.kind == zenoh.SampleKind.PUT

    def _token(self, part: str):
        """The callback of a liveliness token: ``health.<part>_alive`` follows it."""

        def on_token(sample) -> None:
            setattr(self.health, f"{part}_alive", self._put(sample))

        return on_token

    @property
    def platform_alive(self) -> bool:
        return self.health.platform_alive

    # -- processes ---------------------------------------------------------------------------
    def _hoexp(self, *args) -> list[str]:
        return [sys.executable, "-m", "hoexp", *args, "--endpoint", self.endpoint, "--station", self.station]

    def start_platform(self, timeout_s: float = 20.0) -> None:
        """The station's processes for this session: the platform stand-in and, with ``--display
        session``, the participant's display (each used if it runs already, else started here; on a
        lab network waited for). The display then shows 'waiting' until the first run. With the
        connection to the station lost, the router (if it is this console's to run) comes first."""
        if kp.link_state(self) == "lost" and not os.environ.get("HOEXP_ZENOH_CONFIG"):
            kp.start_router(self.router, lambda: kp.link_state(self) != "lost", timeout_s)
        self.platform.ensure(timeout_s)
        if self.display_session:
            self.display.ensure(timeout_s)
            self.show("waiting", title="Please wait", subtitle="the next run starts soon")

    def show(self, screen: str, **fields) -> None:
        """Put a screen on the participant's display (``display/screen``; only with ``--display session``)."""
        if self.display_session and self.zsession is not None:
            publish_json(self.zsession, key(self.station, "display", "screen"), dict(screen=screen, **fields))

    def progress(self):
        # Recovery and reserve clean-up only between runs: the running loop process holds the lock we lent it.
        return session_progress(self.plan, self.subject, self.recordings, self.log, recover_killed=not self.running)

    def start_run(self, nxt: NextRun, action: str = "start", reason: str = "") -> None:
        """Start the loop process of `nxt` (:func:`hoexp.console.runs.start_run`)."""
        runs.start_run(self, nxt, action, reason)

    @property
    def running(self) -> bool:
        return self.loop_proc is not None and self.loop_proc.poll() is None

    def abort(self, reason: str | None = None, what: str = "a") -> bool:
        """Stop the running run now, motion first (:func:`~hoexp.console.stopping.stop_run`); False if
        none runs. The reason may come with it or later (:meth:`give_reason`)."""
        return stopping.stop_run(self, what, reason)

    def give_reason(self, reason: str) -> None:
        """The operator's reason for the last stop ("" for none), for the journal and the recording."""
        stopping.give_reason(self, reason)

    def repeat_next(self) -> NextRun | None:
        """The slot of the last run again, as its next attempt."""
        if self.last is None:
            return None
        kind, index, _ = parse_run_id(self.last["run_id"])
        folder = run_folder(self.recordings, self.plan.name, self.subject, self.last["condition"])
        slot = scan_condition(folder, self.log).get((kind, index))
        attempts = len(slot.attempts) if slot else 0
        return NextRun(self.last["condition"], kind, index, attempts + 1, "repeated by the operator")

    def skip(self, nxt: NextRun, reason: str) -> Path:
        """Skip the session's next run (see :func:`~hoexp.experiment.session.skip_slot`), journaled."""
        if self.running:
            raise HoexpError(f"run {self.current.run_id} is still going; abort it first")
        path = skip_slot(self.plan, self.subject, self.recordings, nxt, reason)
        journal(
            self.session_dir,
            "operator_skip",
            condition=nxt.condition,
            run_id=run_id(nxt.kind, nxt.index, 1),
            kind=nxt.kind,
            reason=check_reason(reason),
            path=str(path),
        )
        self.runs_since_break += 1
        return path

    def end_session(self, reason: str) -> None:
        """End the session early (the files stay; opening the console again resumes it)."""
        self.abort(reason)
        self.ended = check_reason(reason)
        progress, nxt = self.progress()
        journal(
            self.session_dir,
            "operator_end_session",
            reason=self.ended,
            next_run=None if nxt is None else f"{nxt.condition} {nxt.run_id}",
            runs_done=est.runs_done(progress),
        )

    def wait_run(self) -> dict:
        """Wait for the loop process; its result (an abort during its start-up is an abort too;
        :func:`hoexp.console.runs.wait_run`)."""
        return runs.wait_run(self)

    # -- breaks, notes, details --------------------------------------------------------------
    @property
    def break_due(self) -> bool:
        return self.break_until is None and jr.break_due(self.runs_since_break, self.plan.session.break_every_runs)

    def break_left_s(self) -> float | None:
        """Wall time left of the running break, s (None: no break)."""
        return None if self.break_until is None else max(0.0, self.break_until - time.monotonic())

    def start_break(self, break_s: float | None = None) -> None:
        if self.running:
            raise HoexpError(f"run {self.current.run_id} is still going; a break starts between runs")
        break_s = self.plan.session.break_s if break_s is None else break_s
        if not 0 < break_s <= 3600:
            raise HoexpError(f"break of {break_s} s is not allowed (0-3600 s)")
        journal(self.session_dir, "break_start", break_s=break_s, runs_since_break=self.runs_since_break)
        self.break_until, self.runs_since_break = time.monotonic() + break_s, 0
        self.show("break", title="Break", subtitle="relax; the next run starts after the break", seconds=break_s)

    def end_break(self) -> None:
        """End the break (early if its time is not over), journaled."""
        if self.break_until is None:
            return
        left = self.break_left_s()
        journal(self.session_dir, "break_end", early=left > 0, left_s=round(left, 1))
        self.break_until = None
        self.show("waiting", title="Please wait", subtitle="the next run starts soon")

    def add_note(self, text: str) -> None:
        text = jr.check_note(text)
        journal(self.session_dir, "operator_note", text=text)
        self.notes.append((time.strftime("%Y-%m-%dT%H:%M:%S%z"), text))

    def save_details(self, fields: dict, notes: str = "") -> Path:
        details = jr.check_details(fields, notes)
        path = jr.save_details(self.session_dir, self.subject, details)
        journal(self.session_dir, "subject_details", path=str(path), fields=sorted(details["fields"]))
        self.details = details
        return path

    # -- what the panels show -----------------------------------------------------------------
    def estimate(self, progress) -> est.SessionEstimate:
        return est.estimate(
            progress,
            self.plan,
            speed=self.speed,
            elapsed_s=time.monotonic() - self.opened_s,
            overheads_s=self.overheads_s,
            runs_since_break=self.runs_since_break,
        )

    def run_text(self) -> str:
        return views.run_text(self)

    def health_text(self) -> str:
        return views.health_text(self)

    def break_text(self) -> str:
        return views.break_text(self)

    # -- unattended --------------------------------------------------------------------------
    def run_auto(self) -> list:
        """Run every remaining run of the session, as an operator pressing 'start next' would
        (breaks are journaled as due but not waited for: the simulated pilot needs none)."""
        return run_auto(self)

    def close(self) -> None:
        """Abort a running run, stop the processes started here, leave zenoh, give up the lock (once).

        Best effort: a step that fails (a full disk for the journal) does not keep the later ones
        from running, so no child process is left behind and the lock is always released."""
        if self.zsession is None:
            return
        steps = [
            lambda: self.abort(what=stopping.CONSOLE_CLOSED),
            lambda: stopping.wait_loop(self),
            lambda: stopping.close_pipe(self),
            self.end_break,
            self.display.stop,
            self.platform.stop,
            *(s.undeclare for s in self._subs),
            self.zsession.close,
            self.router.stop,
        ]
        try:
            for step in steps:
                try:
                    step()
                except Exception:  # noqa: BLE001 - go on closing; the journal says what happened before
                    pass
        finally:
            self.zsession = None
            self.lock.release()


def _option(args: list[str], name: str) -> str | None:
    """The value after `name` in an argument list (None if absent)."""
    return args[args.index(name) + 1] if name in args[:-1] else None
