"""One run: build the world for a condition, drive it with a clock, record it to MCAP.

:func:`execute_run` is shared by the headless session (fast clock), the real-time station
and tests. It writes the ``run_start`` and ``run_end`` events; the run's RMS tracking error
over the measurement window (the participant's feedback) is in the ``run_end`` event.

A run stopped early (a :class:`~hoexp.sim.clock.StopRequest`: the operator, a signal) ramps the
platform to neutral while the ticks go on (:func:`~hoexp.sim.clock.run_ticks`), and is recorded
with three events: ``stop_requested`` at the tick that saw the request (its setpoint is the first
step of the ramp), ``stopped`` once neutral was sent (the platform is then released and the
file flushed), and ``run_end`` with status ``aborted`` and the reason (the operator's, which
may come seconds later, or what stopped it: "SIGTERM", "SIGINT (Ctrl-C)", ...).
"""

from __future__ import annotations

import gc
import hashlib
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from hoexp import __version__
from hoexp.errors import RecordingError
from hoexp.experiment.quality import QualityWatch
from hoexp.plan import Plan
from hoexp.recording import RunWriter
from hoexp.recording.threaded import ThreadedWriter
from hoexp.recording.writer import FLUSH_INTERVAL_S
from hoexp.sim.clock import FastClock, StopRequest, StopRun, run_ticks, warm_up
from hoexp.sim.signals import TickSample
from hoexp.sim.tick import TrackingLoop

RUN_KINDS = ("training", "measurement")
RUN_ID = re.compile(r"^(training|measurement)-(\d{2,})(?:-a(\d+))?$")
"""A run id: its slot (kind and 1-based index) and, from the second attempt on, ``-a<attempt>``."""


def run_id(kind: str, index: int, attempt: int = 1) -> str:
    """``training-03``, ``measurement-02-a2``: the file stem of one attempt at one slot."""
    base = f"{kind}-{index:02d}"
    return base if attempt == 1 else f"{base}-a{attempt}"


def parse_run_id(text: str) -> tuple[str, int, int] | None:
    """(kind, index, attempt) of a run id, or None if `text` is not one."""
    m = RUN_ID.match(text)
    return (m.group(1), int(m.group(2)), int(m.group(3) or 1)) if m else None


FROZEN_STICK_S = 10.0
"""A stick value repeated exactly for longer than this (s) flags the run: a frozen device."""


@dataclass(frozen=True)
class RunSpec:
    """Everything that identifies one run of a session."""

    plan: Plan
    plan_yaml: str
    plan_sha256: str
    subject: str
    condition: str
    kind: str
    """'training' or 'measurement'."""
    index: int
    """1-based index among the condition's runs of this kind."""
    attempt: int = 1
    """1 for the first attempt at this slot; later attempts follow an interrupted or invalid one."""
    clock: str = "fast"
    extra: dict = field(default_factory=dict)

    @property
    def run_id(self) -> str:
        return run_id(self.kind, self.index, self.attempt)

    @property
    def seed(self) -> int:
        """Seed derived from plan seed, subject, condition, kind, index and attempt: a repeat of
        the simulated pilot draws a new remnant; attempt 1 keeps the seed it always had (no
        attempt in the key), so first attempts record the numbers they always did."""
        key = f"{self.plan.name}/{self.subject}/{self.condition}/{self.kind}/{self.index}"
        key += f"/a{self.attempt}" if self.attempt > 1 else ""
        digest = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little")
        return (digest ^ self.plan.seed) % (2**63)

    def info(self) -> dict:
        return dict(
            plan_name=self.plan.name,
            plan_sha256=self.plan_sha256,
            plan_yaml=self.plan_yaml,
            subject=self.subject,
            condition=self.condition,
            run_id=self.run_id,
            run_kind=self.kind,
            run_index=self.index,
            seed=self.seed,
            software_version=__version__,
            clock=self.clock,
            extra_json={
                "attempt": self.attempt,
                "condition": self.plan.conditions[self.condition].model_dump(),
                **self.extra,
            },
        )


@dataclass(frozen=True)
class RunResult:
    path: Path
    run_id: str
    rms_e_deg: float
    """RMS tracking error over the measurement window, deg (nan if the window was not reached)."""
    ticks: int
    status: str
    """'completed', 'aborted' or 'invalid'."""
    reason: str = ""
    recording_error: str = ""
    """Why the recording failed (disk full, I/O error) and what was kept; "" if it did not."""
    quality: dict | None = None
    """The run's quality verdict (:func:`hoexp.experiment.quality.judge`), as in its ``run_end`` event."""


FAST_CLOCK_FLUSH_S = 5.0
"""Run time between two flushes of a fast-clock run's recording, s: ~15 ms of wall time at the
fast clock's speed (~300x), where a flush every run second closed a chunk every ~3 ms and cost a
fifth of the tick. A file cut short keeps all but its last 5 s (a simulated run a killed process
left unfinished is recovered and run again whole)."""


class _RecordingSink:
    """Writes a scalar loop's samples, counts overruns, accumulates e^2 in the window."""

    def __init__(self, writer: RunWriter, on_tick=None, period_s: float = float("inf"), watch=None, stop=None):
        self.writer = writer
        self.stop = stop
        self.stop_noted = False
        self.on_tick = on_tick
        self.period_s = period_s
        self.watch = watch
        """The run's :class:`~hoexp.experiment.quality.QualityWatch` (None: no verdict)."""
        self._watch_tick = watch.tick if watch is not None and watch.per_tick else None
        self.quality: dict | None = None
        self.overruns = 0
        self.sum_e2 = 0.0
        self.n_window = 0
        self.ticks = 0

    def __call__(self, s: TickSample) -> None:
        self.writer.write_tick(s)
        self.ticks += 1
        if s.tick_lateness > self.period_s:  # the tick started after its successor's deadline
            self.overruns += 1
            self.writer.write_event(s.t, "overrun", level="WARNING", k=s.k, lateness_ms=s.tick_lateness * 1e3)
        if self._watch_tick is not None:
            self._watch_tick(s)
        if s.in_window:
            self.sum_e2 += s.e * s.e
            self.n_window += 1
        if self.stop is not None and self.stop.k == s.k and not self.stop_noted:
            self.note_stop(s.t)
        if self.on_tick is not None:
            self.on_tick(s)

    def note_stop(self, t: float) -> None:
        """The ``stop_requested`` event: the tick that saw the request, what asked, how long ago."""
        stop = self.stop
        self.stop_noted = True
        age_ms = (time.perf_counter() - stop.at_s) * 1e3 if stop.at_s is not None else None
        self.writer.write_event(
            t,
            "stop_requested",
            level="WARNING",
            k=stop.k,
            what=stop.what,
            requested_in_tick=stop.requested_in_tick,
            request_age_ms=age_ms,
        )

    @property
    def rms_e(self) -> float:
        return math.sqrt(self.sum_e2 / self.n_window) if self.n_window else float("nan")


def execute_run(
    spec: RunSpec,
    path: Path,
    source,
    platform,
    *,
    clock=None,
    on_tick=None,
    flush_interval_s: float | None = None,
    on_start=None,
    end_details=None,
    stop: StopRequest | None = None,
    stop_reason=None,
) -> RunResult:
    """Run and record one run to `path` (never overwritten).

    Parameters
    ----------
    spec : RunSpec
        What is run.
    path : Path
        The MCAP file to create.
    source : StickSource
        Who acts (simulated pilot, joystick, ...).
    platform : object with ``step(setpoint) -> state``
        In-process :class:`~hoexp.platform.PlatformModel` or a link to the platform process.
    clock : FastClock or real-time clock
        Defaults to the fast clock.
    flush_interval_s : float, optional
        Run time between two flushes of the recording, s: the most a killed process loses. Default
        the writer's :data:`~hoexp.recording.writer.FLUSH_INTERVAL_S` (1 s) under a real-time clock
        and :data:`FAST_CLOCK_FLUSH_S` under the fast clock.
    on_tick : callable, optional
        Called with each scalar :class:`TickSample` (live views); may raise
        :class:`~hoexp.clock.StopRun` to end the run early (recorded as invalid).
    on_start : callable, optional
        Called with the writer (``write_frame``, ``write_event``; thread-safe under the real-time
        clock) after the ``run_start`` event, e.g. to record the session display's frames.
    end_details : callable, optional
        Called before the ``run_end`` event; the dict it returns is added to that event's details.
    stop : StopRequest, optional
        Set (by a signal handler, another thread, `on_tick`) to stop the run: the platform ramps to
        neutral from the next tick on, the ticks are recorded through the ramp, the platform is
        released, and the run ends as ``aborted``.
    stop_reason : callable, optional
        ``stop_reason(stop) -> str``, called after the ramp and the release (it may wait, e.g. for
        the operator's typed reason; the file is flushed meanwhile): the ``run_end`` reason.
        Default: what stopped it (``stop.what``).
    """
    clock = clock or FastClock()
    if stop is not None:
        stop.armed = True  # a request from now on is seen by the first tick (nothing moves before it)
    loop = TrackingLoop(spec.plan, spec.condition, scalar=True)
    realtime = not isinstance(clock, FastClock)
    if realtime:
        warm_up(loop, source, platform)
    source.reset(spec.seed)
    platform.reset(monitor=spec.plan.conditions[spec.condition].has_motion)  # watch it only when it moves
    status, reason, recording_error = "completed", "", ""
    if flush_interval_s is None:
        flush_interval_s = FAST_CLOCK_FLUSH_S if not realtime else FLUSH_INTERVAL_S
    raw = RunWriter(path, spec.info(), tick_rate_hz=spec.plan.timing.tick_rate_hz, flush_interval_s=flush_interval_s)
    writer = raw
    switch = sys.getswitchinterval()
    gc_paused = False
    try:
        if realtime:  # encoding and writing go to a thread, the GIL is handed over often, no GC pauses
            writer = ThreadedWriter(raw)
            sys.setswitchinterval(0.0005)
            gc_paused = True  # before the call: an interrupt inside it must still resume the collector
            _pause_gc()
        writer.write_event(
            0.0,
            "run_start",
            subject=spec.subject,
            condition=spec.condition,
            run_kind=spec.kind,
            index=spec.index,
            attempt=spec.attempt,
            seed=spec.seed,
            clock=getattr(clock, "name", ""),
        )
        sink = _RecordingSink(
            writer,
            on_tick,
            period_s=getattr(clock, "period_s", float("inf")),
            watch=_watch(spec, realtime, platform),
            stop=stop,
        )
        if on_start is not None:
            on_start(writer)
        try:
            run_ticks(loop, source, platform, clock, sink, stop=stop)
        except StopRun as fault:
            status, reason = "invalid", fault.reason
            writer.write_event(sink.ticks * loop.dt_s, "fault", level="ERROR", reason=fault.reason)
        except RecordingError as failure:  # the disk failed under the writer: stop now, seal the file
            status, reason = "invalid", f"recording failed: {failure}"
            recording_error = str(failure)
            writer.write_event(sink.ticks * loop.dt_s, "fault", level="ERROR", reason=reason)
        except KeyboardInterrupt:  # an interrupt the stop path did not catch (no StopRequest given)
            status = "aborted"
            reason = (stop.what if stop is not None and stop.what else "") or "SIGINT (Ctrl-C)"
            writer.write_event(sink.ticks * loop.dt_s, "fault", level="WARNING", reason=reason)
            _end(writer, sink, loop, status, reason, clock, end_details)
            raise
        if stop is not None and stop.k is not None and status == "completed":  # stopped, back at neutral
            status = "aborted"
            reason = _stopped(writer, sink, loop, stop, platform, stop_reason)
        elif stop is not None and stop.k is not None:  # a fault's ramp was under way: the fault stands
            reason = f"{reason}; stop requested during its ramp ({stop.what})"
        if loop.nonfinite_stick_ticks and status != "aborted":
            status = "invalid"
            reason = f"{loop.nonfinite_stick_ticks} ticks had a non-finite stick value (replaced by 0)"
            writer.write_event(sink.ticks * loop.dt_s, "fault", level="ERROR", reason=reason)
        frozen_s = loop.longest_frozen_stick_ticks * loop.dt_s
        if frozen_s > FROZEN_STICK_S and status == "completed":
            status = "invalid"
            reason = f"the stick value did not change for {frozen_s:.1f} s (a frozen input device?)"
            writer.write_event(sink.ticks * loop.dt_s, "fault", level="ERROR", reason=reason)
        _end(writer, sink, loop, status, reason, clock, end_details)
    finally:
        sys.setswitchinterval(switch)
        if gc_paused:
            _resume_gc()
        writer.close()
    ticks = sink.ticks
    if raw.failure is not None:  # also a failure the run did not see: at its end, in the footer, on the thread
        if not recording_error:
            recording_error = str(raw.failure)
            failed = f"recording failed: {raw.failure}"
            reason = f"{reason}; {failed}" if status != "completed" and reason else failed
            status = "aborted" if status == "aborted" else "invalid"
        recording_error += f"; {raw.salvage}"
        ticks = raw.ticks_kept
    return RunResult(Path(path), spec.run_id, sink.rms_e, ticks, status, reason, recording_error, sink.quality)


def _pause_gc() -> None:
    """No cyclic garbage collection during a real-time run: a full collection walks every object of
    the process (zenoh, numpy, the recording) and holds the GIL meanwhile. Objects alive now are
    frozen out of later collections; reference counting still frees everything without cycles, and
    the cycles wait for :func:`_resume_gc`."""
    gc.disable()  # first: a collection started now would be the pause this avoids, at a worse time
    gc.collect()
    gc.freeze()


def _resume_gc() -> None:
    gc.enable()
    gc.unfreeze()


def _watch(spec: RunSpec, realtime: bool, platform) -> QualityWatch:
    """The run's quality watch: lateness under a real-time clock, platform lag of a motion
    condition on a platform other than the in-process model (which is the model exactly)."""
    from hoexp.sim.platform import PlatformModel

    plan = spec.plan
    own = plan.conditions[spec.condition].has_motion and not isinstance(platform, PlatformModel)
    return QualityWatch(plan.quality, realtime=realtime, platform=plan.platform if own else None, dt_s=plan.timing.dt_s)


def _quality(sink, extra: dict) -> dict | None:
    """The verdict the ``run_end`` event carries (kept on the sink for the run's result)."""
    if sink.watch is None:
        return None
    frames = extra.get("display_frames")
    sink.quality = sink.watch.verdict(sink.ticks, sink.overruns, frames if isinstance(frames, dict) else None)
    return sink.quality


def _stopped(writer, sink, loop, stop: StopRequest, platform, stop_reason) -> str:
    """After the ramp: the ``stopped`` event (flushed), the platform released, then the reason."""
    t = sink.ticks * loop.dt_s
    if not sink.stop_noted:  # seen at a tick that was not run (nothing moved: no ramp)
        sink.note_stop(stop.k * loop.dt_s)
    writer.write_event(
        t,
        "stopped",
        level="WARNING",
        k=stop.ramp_end_k,
        what=stop.what,
        ramp_ticks=(stop.ramp_end_k or sink.ticks) - stop.k,
        later_requests=list(stop.later),
    )
    platform.release()
    reason = stop_reason(stop) if stop_reason is not None else stop.what
    return reason or stop.what or "stopped"


def _end(writer, sink, loop, status, reason, clock, end_details=None) -> None:
    extra = end_details() if end_details is not None else {}
    quality = _quality(sink, extra)
    writer.write_event(
        sink.ticks * loop.dt_s,
        "run_end",
        status=status,
        reason=reason,
        ticks=sink.ticks,
        window_ticks=sink.n_window,
        rms_e_deg=sink.rms_e,
        overruns=sink.overruns,
        scheduling=getattr(clock, "scheduling", ""),
        **extra,
        **({"quality": quality} if quality is not None else {}),
    )
