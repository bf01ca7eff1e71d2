"""Running (or resuming) one subject's whole session: :class:`Session`, over the slot logic of
:mod:`hoexp.experiment.session` (what is done, what comes next, the training rule)."""

from __future__ import annotations

from pathlib import Path

from hoexp.errors import FaultError, RecordingFault
from hoexp.experiment.run import RunResult, RunSpec, execute_run, run_id
from hoexp.experiment.session import ConditionProgress, NextRun, journal, session_progress
from hoexp.plan import Plan
from hoexp.plan.names import check_name
from hoexp.recording.lock import SessionLock
from hoexp.recording.paths import check_recordings_folder, run_folder

__all__ = ["Session"]


class Session:
    """Runs (or resumes) one subject's whole session of a plan.

    Parameters
    ----------
    plan, plan_yaml, plan_sha256
        The validated plan and the exact text it was loaded from.
    subject : str
        Subject id from ``plan.design.subjects``.
    recordings : Path
        Root folder; runs go to ``<recordings>/<plan>/<subject>/<condition>/<run-id>.mcap``.
    make_source : callable(condition) -> StickSource
        Who acts in each condition.
    make_platform : callable(condition) -> platform
        In-process model or platform link.
    make_clock : callable() -> clock
    on_run_closed : callable(RunResult, RunSpec), optional
        Called after each file is closed (for example to announce it on zenoh).
    make_live : callable(RunSpec) -> on_tick sink with ``close()``, optional
        A live view per run (e.g. :class:`hoexp.replay_live.RerunLiveSink`).
    log : callable(str)
        Where progress lines go (printed by the CLI).
    """

    def __init__(
        self,
        plan: Plan,
        plan_yaml: str,
        plan_sha256: str,
        subject: str,
        recordings: Path,
        *,
        make_source,
        make_platform,
        make_clock,
        clock_name: str = "fast",
        on_run_closed=None,
        log=print,
        extra: dict | None = None,
        make_live=None,
    ):
        check_name("subject id", subject)
        self.order = plan.condition_order(subject)
        self.plan, self.plan_yaml, self.plan_sha256 = plan, plan_yaml, plan_sha256
        self.subject = subject
        self.recordings = Path(recordings)
        self.make_source, self.make_platform, self.make_clock = make_source, make_platform, make_clock
        self.clock_name = clock_name
        self.on_run_closed = on_run_closed
        self.make_live = make_live
        self.log = log
        self.extra = extra or {}
        self.session_dir = run_folder(self.recordings, plan.name, subject, self.order[0]).parent
        self.lock = SessionLock(self.session_dir, "hoexp session")

    # -- bookkeeping --------------------------------------------------------------------
    def _journal(self, event: str, **details) -> None:
        journal(self.session_dir, event, **details)

    def _spec(self, condition: str, kind: str, index: int, attempt: int) -> RunSpec:
        return RunSpec(
            self.plan,
            self.plan_yaml,
            self.plan_sha256,
            self.subject,
            condition,
            kind,
            index,
            attempt,
            clock=self.clock_name,
            extra=self.extra,
        )

    def execute(self, nxt: NextRun) -> RunResult:
        """Record one run (the one `session_progress` chose, or a repeat the operator asked for).

        Takes the session folder's lock if this session does not hold it yet (and keeps it until
        :meth:`close`); raises :class:`~hoexp.recording.lock.SessionBusy` if another process has it.
        """
        check_recordings_folder(self.recordings)
        self.lock.acquire()
        spec = self._spec(nxt.condition, nxt.kind, nxt.index, nxt.attempt)
        path = run_folder(self.recordings, self.plan.name, self.subject, nxt.condition) / f"{spec.run_id}.mcap"
        self._journal("run_start", condition=nxt.condition, run_id=spec.run_id, path=str(path), why=nxt.why)
        live = self.make_live(spec) if self.make_live else None
        try:
            result = execute_run(
                spec,
                path,
                self.make_source(nxt.condition),
                self.make_platform(nxt.condition),
                clock=self.make_clock(),
                on_tick=live,
            )
        finally:
            if live is not None:
                live.close()
        self._journal(
            "run_end",
            condition=nxt.condition,
            run_id=spec.run_id,
            status=result.status,
            reason=result.reason,
            rms_e_deg=result.rms_e_deg,
        )
        if self.on_run_closed is not None:
            self.on_run_closed(result, spec)
        note = "" if result.status == "completed" else f"  [{result.status}: {result.reason}]"
        self.log(f"  {nxt.condition} {spec.run_id:<16} RMS e = {result.rms_e_deg:6.3f} deg{note}")
        if result.recording_error:
            raise RecordingFault(
                f"{nxt.condition} {spec.run_id}: {result.recording_error}. The session stops here; "
                "free space (or fix the disk) and start it again to resume"
            )
        return result

    def progress(self):
        return session_progress(self.plan, self.subject, self.recordings, self.log, recover_killed=self.lock.held)

    def close(self) -> None:
        """Give up the session folder's lock."""
        self.lock.release()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self) -> list[ConditionProgress]:
        """Run (or resume) every remaining run in the subject's order; return the progress.

        Holds the session folder's lock throughout (released when it returns or fails).
        """
        check_recordings_folder(self.recordings)
        with self.lock:
            return self._run()

    def _run(self) -> list[ConditionProgress]:
        self.log(f"session {self.plan.name} subject {self.subject}: order {' '.join(self.order)}")
        self._journal("session_start", order=self.order, clock=self.clock_name)
        decided: set[str] = set()
        for p in self.progress()[0]:
            done = [f"training-{i:02d}" for i in range(1, len(p.training_rms) + 1)] + [
                f"measurement-{i:02d}" for i in range(1, len(p.measurement_rms) + 1)
            ]
            if done:
                self.log(f"  {p.condition} recorded earlier: {', '.join(done)}")
        while True:
            progress, nxt = self.progress()
            for p in progress:  # journal each condition's training decision once
                if p.training_done and p.condition not in decided:
                    decided.add(p.condition)
                    self._journal(
                        "training_decision",
                        condition=p.condition,
                        runs=len(p.training_rms),
                        reason=p.decision,
                        rms_e_deg=p.training_rms,
                    )
            if nxt is None:
                break
            for p in progress:
                if p.condition == nxt.condition and nxt.kind == "measurement" and nxt.index == 1 and nxt.attempt == 1:
                    self.log(f"  {p.condition} training done after {len(p.training_rms)} run(s): {p.decision}")
            result = self.execute(nxt)
            if result.status != "completed" and nxt.attempt >= 3:
                raise FaultError(
                    f"{nxt.condition} {run_id(nxt.kind, nxt.index, 1)}: three attempts failed "
                    f"(last: {result.reason}); stopping the session"
                )
        self._journal("session_end")
        return progress

    def summary(self) -> str:
        """A table per condition: training runs, last training RMS, mean measurement RMS."""
        progress, _ = self.progress()
        lines = [f"{'condition':<10}{'training':>9}{'last train RMS':>16}{'measurement':>13}{'mean RMS e':>12}  folder"]
        for p in progress:
            last = f"{p.training_rms[-1]:.3f}" if p.training_rms else "-"
            mean = f"{sum(p.measurement_rms) / len(p.measurement_rms):.3f}" if p.measurement_rms else "-"
            folder = run_folder(self.recordings, self.plan.name, self.subject, p.condition)
            lines.append(
                f"{p.condition:<10}{len(p.training_rms):>9}{last:>16}{len(p.measurement_rms):>13}{mean:>12}  {folder}"
                + (f"  (skipped: {', '.join(p.skipped)})" if p.skipped else "")
            )
        return "\n".join(lines)
