"""A subject's session: Latin-square order, training until consistent, measurement runs.

The session is resumable by construction: every run is a file, named by its slot
(``training-03``, ``measurement-02``) and attempt (``-a2`` for the second attempt), and a
slot is done when one of its files is a completed run. Starting the same session again
skips what is done, recovers the file of a run that was killed (into
``<run-id>.recovered.mcap``, the original kept), and goes on with the next attempt at that
slot. Nothing recorded is ever overwritten.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from .errors import HoexpError, RecordingError
from .paths import check_name, run_folder
from .plan import Plan, Training
from .recording import read_run, recover
from .run import RunResult, RunSpec, execute_run


def is_consistent(rms: list[float], rule: Training) -> bool:
    """Training rule: the last `consistency_runs` RMS errors within `max_relative_spread`."""
    k = rule.consistency_runs
    if len(rms) < max(rule.min_runs, k):
        return False
    last = rms[-k:]
    mean = sum(last) / k
    return mean > 0 and (max(last) - min(last)) / mean <= rule.max_relative_spread


def training_done(rms: list[float], rule: Training) -> tuple[bool, str]:
    """Whether training of a condition is over, and why (recorded with the decision)."""
    if len(rms) >= rule.max_runs:
        return True, f"maximum of {rule.max_runs} training runs reached"
    if is_consistent(rms, rule):
        k = rule.consistency_runs
        return True, (f"consistent: last {k} RMS errors within {rule.max_relative_spread:.0%} "
                      f"({', '.join(f'{r:.3f}' for r in rms[-k:])} deg)")
    return False, "not yet consistent"


@dataclass
class SlotState:
    kind: str
    index: int
    attempts: list[Path] = field(default_factory=list)
    result: RunResult | None = None
    """The completed run of this slot, if any."""


_ATTEMPT = re.compile(r"^(training|measurement)-(\d{2,})(?:-a(\d+))?\.mcap$")


def scan_condition(folder: Path, log=None) -> dict[tuple[str, int], SlotState]:
    """Existing runs in a condition folder, by slot; recovers killed files on the way."""
    slots: dict[tuple[str, int], SlotState] = {}
    if not folder.is_dir():
        return slots
    for path in sorted(folder.iterdir()):
        m = _ATTEMPT.match(path.name)
        if not m:
            continue
        key = (m.group(1), int(m.group(2)))
        slot = slots.setdefault(key, SlotState(*key))
        slot.attempts.append(path)
        try:
            run = read_run(path)
        except RecordingError as exc:
            if log:
                log(f"  ! {path.name}: unreadable ({exc}); kept, slot will be repeated")
            continue
        end = next((e for e in reversed(run.events) if e.get("kind") == "run_end"), None)
        if run.recovered:
            dst = path.with_name(path.stem + ".recovered.mcap")
            if not dst.exists():
                report = recover(path, dst)
                if log:
                    log(f"  ! {path.name} was interrupted; recovered to {dst.name} ({report})")
            continue
        if end and end.get("status") == "completed" and run.complete:
            slot.result = RunResult(path, run.metadata.get("run_id", path.stem), float(end.get("rms_e_deg", math.nan)),
                                    int(end.get("ticks", 0)), "completed")
    return slots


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
    log : callable(str)
        Where progress lines go (printed by the CLI).
    """

    def __init__(self, plan: Plan, plan_yaml: str, plan_sha256: str, subject: str, recordings: Path, *,
                 make_source, make_platform, make_clock, clock_name: str = "fast", on_run_closed=None,
                 log=print, extra: dict | None = None):
        check_name("subject id", subject)
        self.order = plan.condition_order(subject)
        self.plan, self.plan_yaml, self.plan_sha256 = plan, plan_yaml, plan_sha256
        self.subject = subject
        self.recordings = Path(recordings)
        self.make_source, self.make_platform, self.make_clock = make_source, make_platform, make_clock
        self.clock_name = clock_name
        self.on_run_closed = on_run_closed
        self.log = log
        self.extra = extra or {}
        self.results: dict[str, list[RunResult]] = {c: [] for c in self.order}
        self.session_dir = run_folder(self.recordings, plan.name, subject, self.order[0]).parent

    # -- bookkeeping --------------------------------------------------------------------
    def _journal(self, event: str, **details) -> None:
        self.session_dir.mkdir(parents=True, exist_ok=True)
        entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "event": event, **details}
        with open(self.session_dir / "session.log.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(entry, sort_keys=True) + "\n")

    def _spec(self, condition: str, kind: str, index: int, attempt: int) -> RunSpec:
        return RunSpec(self.plan, self.plan_yaml, self.plan_sha256, self.subject, condition, kind, index,
                       attempt, clock=self.clock_name, extra=self.extra)

    def _do_slot(self, condition: str, slot: SlotState) -> RunResult:
        if slot.result is not None:
            self.log(f"  {condition} {slot.result.run_id:<16} RMS e = {slot.result.rms_e_deg:6.3f} deg  (recorded earlier)")
            return slot.result
        while True:
            attempt = len(slot.attempts) + 1
            spec = self._spec(condition, slot.kind, slot.index, attempt)
            path = run_folder(self.recordings, self.plan.name, self.subject, condition) / f"{spec.run_id}.mcap"
            self._journal("run_start", condition=condition, run_id=spec.run_id, path=str(path))
            result = execute_run(spec, path, self.make_source(condition), self.make_platform(condition),
                                 clock=self.make_clock())
            slot.attempts.append(path)
            self._journal("run_end", condition=condition, run_id=spec.run_id, status=result.status,
                          reason=result.reason, rms_e_deg=result.rms_e_deg)
            if self.on_run_closed is not None:
                self.on_run_closed(result, spec)
            note = "" if result.status == "completed" else f"  [{result.status}: {result.reason}]"
            self.log(f"  {condition} {spec.run_id:<16} RMS e = {result.rms_e_deg:6.3f} deg{note}")
            if result.status == "completed":
                slot.result = result
                return result
            if attempt >= 3:
                raise HoexpError(f"{condition} {slot.kind}-{slot.index:02d}: three attempts failed "
                                 f"(last: {result.reason}); stopping the session")

    def run(self) -> dict[str, list[RunResult]]:
        """Run every condition in the subject's order; return the completed runs per condition."""
        rule = self.plan.training
        self.log(f"session {self.plan.name} subject {self.subject}: order {' '.join(self.order)}")
        self._journal("session_start", order=self.order, clock=self.clock_name)
        for condition in self.order:
            folder = run_folder(self.recordings, self.plan.name, self.subject, condition)
            slots = scan_condition(folder, self.log)
            rms: list[float] = []
            index = 0
            done, why = training_done(rms, rule) if rule.max_runs else (True, "no training in this plan")
            while not done:
                index += 1
                slot = slots.get(("training", index)) or SlotState("training", index)
                result = self._do_slot(condition, slot)
                self.results[condition].append(result)
                rms.append(result.rms_e_deg)
                done, why = training_done(rms, rule)
            self.log(f"  {condition} training done after {len(rms)} run(s): {why}")
            self._journal("training_decision", condition=condition, runs=len(rms), reason=why, rms_e_deg=rms)
            for index in range(1, rule.measurement_runs + 1):
                slot = slots.get(("measurement", index)) or SlotState("measurement", index)
                self.results[condition].append(self._do_slot(condition, slot))
        self._journal("session_end")
        return self.results

    def summary(self) -> str:
        """A table per condition: training runs, last training RMS, mean measurement RMS."""
        lines = [f"{'condition':<10}{'training':>9}{'last train RMS':>16}{'measurement':>13}{'mean RMS e':>12}  folder"]
        for c in self.order:
            runs = self.results[c]
            train = [r for r in runs if r.run_id.startswith("training")]
            meas = [r for r in runs if r.run_id.startswith("measurement")]
            last = f"{train[-1].rms_e_deg:.3f}" if train else "-"
            mean = f"{sum(r.rms_e_deg for r in meas) / len(meas):.3f}" if meas else "-"
            folder = run_folder(self.recordings, self.plan.name, self.subject, c)
            lines.append(f"{c:<10}{len(train):>9}{last:>16}{len(meas):>13}{mean:>12}  {folder}")
        return "\n".join(lines)
