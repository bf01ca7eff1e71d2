"""A subject's session: Latin-square order, training until consistent, measurement runs.

The session is resumable by construction: every run is a file, named by its slot
(``training-03``, ``measurement-02``) and attempt (``-a2`` for the second attempt), and a
slot is done when one of its files is a completed run. Starting the same session again
skips what is done, recovers the file of a run that was killed (into
``<run-id>.recovered.mcap``, the original kept), and goes on with the next attempt at that
slot. Nothing recorded is ever overwritten.

One process records a subject at a time: the session holds the subject folder's
:class:`~hoexp.recording.lock.SessionLock` while it records, and files are recovered only under
that lock (a file another process is writing is never touched).
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

from hoexp.errors import HoexpError, RecordingError, RecordingFault
from hoexp.experiment.quality import BELOW, verdict_of
from hoexp.experiment.run import RunResult, parse_run_id, run_id
from hoexp.plan import Plan, Training
from hoexp.recording import read_status, recover
from hoexp.recording.paths import run_folder


def journal(session_dir: Path, event: str, **details) -> None:
    """Append one entry to the subject's ``session.log.jsonl`` (with time, process id and host)."""
    session_dir.mkdir(parents=True, exist_ok=True)
    entry = {
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "event": event,
        "pid": os.getpid(),
        "host": socket.gethostname(),
        **details,
    }
    path = session_dir / "session.log.jsonl"
    try:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(entry, sort_keys=True) + "\n")
    except OSError as err:
        raise RecordingFault(f"cannot write the session journal {path}: {err.strerror or err}") from None


NO_RUN_YET = "no completed run yet"
"""The training decision before the condition's first completed training run (no verdict yet)."""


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
        return True, (
            f"consistent: last {k} RMS errors within {rule.max_relative_spread:.0%} "
            f"({', '.join(f'{r:.3f}' for r in rms[-k:])} deg)"
        )
    if not rms:
        return False, NO_RUN_YET
    return False, "not yet consistent"


@dataclass
class SlotState:
    kind: str
    index: int
    attempts: list[Path] = field(default_factory=list)
    result: RunResult | None = None
    """The completed run of this slot (its latest completed attempt), if any."""


_STATUS_CACHE: dict[tuple, tuple] = {}


def _file_status(path: Path):
    """(recovered, complete, run id, run_end event) of a recording, cached by path, size and mtime."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _STATUS_CACHE:
        run = read_status(path)  # the ticks are not needed: read_run's fields without them
        end = run.end_event
        _STATUS_CACHE[key] = (run.recovered, run.complete, run.metadata.get("run_id", path.stem), end)
    return _STATUS_CACHE[key]


def scan_condition(folder: Path, log=None, recover_killed: bool = False) -> dict[tuple[str, int], SlotState]:
    """Existing runs in a condition folder, by slot.

    With `recover_killed` (only under the subject's :class:`~hoexp.recording.lock.SessionLock`)
    the file of a killed run is recovered into ``<run-id>.recovered.mcap`` on the way, and the
    disk-full reserve files (``.<run-id>.mcap.reserve``, 256 KiB) that killed runs leave are removed.
    """
    slots: dict[tuple[str, int], SlotState] = {}
    if not folder.is_dir():
        return slots
    attempts = []
    for path in folder.iterdir():
        parsed = parse_run_id(path.name[:-5]) if path.name.endswith(".mcap") else None
        if parsed:
            attempts.append((*parsed, path))
    if recover_killed:  # under the lock no run of this subject is open: a reserve left by a killed one is stale
        for stale in folder.glob(".*.mcap.reserve"):
            stale.unlink(missing_ok=True)
    for kind, index, _attempt, path in sorted(attempts):
        slot = slots.setdefault((kind, index), SlotState(kind, index))
        slot.attempts.append(path)
        try:
            recovered, complete, run_id, end = _file_status(path)
        except RecordingError as exc:
            if log:
                log(f"  ! {path.name}: unreadable ({exc}); kept, slot will be repeated")
            continue
        if recovered:
            dst = path.with_name(path.stem + ".recovered.mcap")
            if recover_killed and not dst.exists():
                report = recover(path, dst)
                if log:
                    log(f"  ! {path.name} was interrupted; recovered to {dst.name} ({report})")
            continue
        if end and end.get("status") == "completed" and complete:
            rms, ticks, quality = float(end.get("rms_e_deg", math.nan)), int(end.get("ticks", 0)), end.get("quality")
            slot.result = RunResult(path, run_id, rms, ticks, "completed", quality=quality)
    return slots


def _below(result: RunResult) -> bool:
    return verdict_of(result.quality) == BELOW


@dataclass(frozen=True)
class NextRun:
    """The next run of a session, as decided from what is recorded."""

    condition: str
    kind: str
    index: int
    attempt: int
    why: str

    @property
    def run_id(self) -> str:
        return run_id(self.kind, self.index, self.attempt)


@dataclass
class ConditionProgress:
    condition: str
    training_rms: list[float]
    measurement_rms: list[float]
    training_done: bool
    decision: str
    skipped: list[str] = field(default_factory=list)
    """Slots the operator skipped (``measurement-02``; ``training-03``: the remaining training)."""
    training_below: list[bool] = field(default_factory=list)
    """Per training RMS error: that run was completed below quality (:mod:`hoexp.experiment.quality`)."""
    measurement_below: list[bool] = field(default_factory=list)
    """The same per measurement RMS error."""


SKIP_SUFFIX = ".skipped.json"
"""A skipped slot is a file ``<condition>/<slot>.skipped.json`` (e.g. ``measurement-02.skipped.json``)."""
MAX_REASON_CHARS = 500
"""Longest operator reason kept (abort, repeat, skip, end of session)."""


def skipped_slots(folder: Path) -> dict[tuple[str, int], str]:
    """The skipped slots of a condition folder and the operator's reasons."""
    out: dict[tuple[str, int], str] = {}
    if not folder.is_dir():
        return out
    for path in folder.glob(f"*{SKIP_SUFFIX}"):
        parsed = parse_run_id(path.name[: -len(SKIP_SUFFIX)])
        if parsed is None or parsed[2] != 1:
            continue
        try:
            if path.is_symlink():
                raise ValueError("a link")
            with open(path, encoding="utf-8") as fh:
                reason = json.loads(fh.read(4096)).get("reason", "")
        except (OSError, ValueError, AttributeError, RecursionError):
            reason = "(unreadable skip note)"
        out[(parsed[0], parsed[1])] = str(reason)[:MAX_REASON_CHARS]
    return out


def skip_slot(plan: Plan, subject: str, recordings: Path, nxt: NextRun, reason: str) -> Path:
    """Record that the operator skipped the slot of `nxt` (the run `session_progress` chose).

    A measurement slot is skipped on its own (the session goes on with the next one and the
    condition's measurement is short by one); skipping a training slot ends the condition's
    training (allowed once ``training.min_runs`` training runs are completed). Writes
    ``<slot>.skipped.json`` atomically beside the runs; returns its path.
    """
    reason = check_reason(reason)
    progress, current = session_progress(plan, subject, recordings)
    if current is None or (current.condition, current.kind, current.index) != (nxt.condition, nxt.kind, nxt.index):
        raise HoexpError(
            f"{nxt.condition} {nxt.run_id} is not the session's next run; only the next run can be skipped"
        )
    if nxt.kind == "training":
        done = next(p for p in progress if p.condition == nxt.condition).training_rms
        if len(done) < plan.training.min_runs:
            raise HoexpError(
                f"skipping the training of {nxt.condition} needs at least training.min_runs = "
                f"{plan.training.min_runs} completed training run(s) (done: {len(done)})"
            )
    folder = run_folder(recordings, plan.name, subject, nxt.condition)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{run_id(nxt.kind, nxt.index, 1)}{SKIP_SUFFIX}"
    tmp = path.with_name(path.name + ".tmp")
    note = json.dumps({"reason": reason, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "kind": nxt.kind})
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(note)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise RecordingFault(f"cannot write the skip note {path}: {err.strerror or err}") from None
    return path


def check_reason(reason) -> str:
    """An operator's reason, stripped; HoexpError if it is not text or longer than :data:`MAX_REASON_CHARS`."""
    if not isinstance(reason, str):
        raise HoexpError(f"a reason is text, got {type(reason).__name__}")
    reason = " ".join(reason.split())
    if len(reason) > MAX_REASON_CHARS:
        raise HoexpError(f"reason of {len(reason)} characters is too long (at most {MAX_REASON_CHARS})")
    return reason


def session_progress(
    plan: Plan, subject: str, recordings: Path, log=None, recover_killed: bool = False
) -> tuple[list[ConditionProgress], NextRun | None]:
    """Progress of every condition in the subject's order and the next run (None: all done).

    Everything is decided from the files: a session can be resumed, driven run by run by the
    operator console, or run straight through, with the same result. `recover_killed`: see
    :func:`scan_condition`. Slots the operator skipped (:func:`skip_slot`) count as done
    without an RMS error: a skipped training slot ends that condition's training.
    """
    rule = plan.training
    progress, nxt = [], None
    for condition in plan.condition_order(subject):
        folder = run_folder(recordings, plan.name, subject, condition)
        slots = scan_condition(folder, log, recover_killed)
        skips = skipped_slots(folder)
        skipped: list[str] = []
        rms: list[float] = []
        below: dict[str, list[bool]] = {"training": [], "measurement": []}
        done, why = (True, "no training in this plan") if rule.max_runs == 0 else training_done(rms, rule)
        while not done:
            slot = slots.get(("training", len(rms) + 1))
            if slot is None or slot.result is None:
                if ("training", len(rms) + 1) in skips:
                    skipped.append(run_id("training", len(rms) + 1, 1))
                    done = True
                    why = (
                        f"training skipped by the operator after {len(rms)} run(s): {skips[('training', len(rms) + 1)]}"
                    )
                break
            rms.append(slot.result.rms_e_deg)
            below["training"].append(_below(slot.result))
            done, why = training_done(rms, rule)
        meas, missing = [], None
        for index in range(1, rule.measurement_runs + 1):
            slot = slots.get(("measurement", index))
            if not done:
                break
            if slot is not None and slot.result is not None:
                meas.append(slot.result.rms_e_deg)
                below["measurement"].append(_below(slot.result))
            elif ("measurement", index) in skips:
                skipped.append(run_id("measurement", index, 1))
            else:
                missing = index
                break
        progress.append(
            ConditionProgress(condition, rms, meas, done, why, skipped, below["training"], below["measurement"])
        )
        if nxt is None:
            if not done:
                slot = slots.get(("training", len(rms) + 1))
                nxt = NextRun(
                    condition,
                    "training",
                    len(rms) + 1,
                    len(slot.attempts) + 1 if slot else 1,
                    f"training run {len(rms) + 1} (at most {rule.max_runs}): {why}",
                )
            elif missing is not None:
                slot = slots.get(("measurement", missing))
                nxt = NextRun(
                    condition,
                    "measurement",
                    missing,
                    len(slot.attempts) + 1 if slot else 1,
                    f"measurement run {missing} of {rule.measurement_runs} (training: {why})",
                )
    return progress, nxt
