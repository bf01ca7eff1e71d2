"""The loop process of the real-time station: one run per invocation (``hoexp run``).

The operator console starts this process for every run it decides on; it can also be run
by hand. It wires the parts together: a stick source (simulated pilot, joystick or
keyboard/mouse), the platform (the ``hoexp platform`` process over zenoh, or the in-process
model), the clock, the PFD (``--display window``: a window of this process, drawn on its own
thread at the display's rate; ``--display session``: the ``hoexp display`` process that lives
for the session, fed over zenoh, :mod:`hoexp.station.display_link`) and the zenoh status and
announcement keys. Live status goes to ``hoexp/<station>/loop/status`` five times
a second; the closed recording is announced on ``hoexp/<station>/recording/closed``.
Exit status: 0 completed, 3 invalid, 130 aborted. SIGTERM, SIGINT and SIGHUP stop a run motion
first (:mod:`hoexp.station.stopping`): the platform ramps to neutral from the next tick, the
ramp is recorded, the platform released, then the run is closed as aborted with the reason
(the console's, read from stdin with ``--reason-from-stdin``, or the signal's name).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoexp.errors import HoexpError
from hoexp.experiment.run import RunSpec, execute_run
from hoexp.experiment.session import NextRun
from hoexp.plan import Plan
from hoexp.recording.paths import run_folder
from hoexp.station import stopping

EXIT_STATUS = {"completed": 0, "invalid": 3, "aborted": 130}
DISPLAY_MODES = ("none", "window", "session")


@dataclass
class StationOptions:
    clock: str = "realtime"
    speed: float = 1.0
    platform: str = "zenoh"
    pilot: str = "model"
    display: str = "none"
    """``none``, ``window`` (a window per run, in this process) or ``session`` (the ``hoexp display`` process)."""
    station: str = "lab"
    f_n: float | None = None
    joystick_index: int = 0
    joystick_axis: int = 0
    invert: bool = False
    countdown_s: float = 3.0
    """With a display: 'get ready' countdown before the run and RMS feedback after it, s."""
    reason_from_stdin: bool = False
    """The console's side channel: the reason of a stop comes as a JSON line on stdin; end of file stops the run."""


def make_source(plan: Plan, condition: str, opts: StationOptions, seed_f_n: float):
    if opts.pilot == "model":
        from hoexp.sim.closed_loop import remnant_gain
        from hoexp.sim.sources import ModelPilotSource

        try:
            k_n = remnant_gain(plan, condition, seed_f_n)
        except ValueError as exc:  # an F_n the loop cannot reach
            raise HoexpError(f"--f-n {seed_f_n}: {exc}") from None
        return ModelPilotSource(plan, condition, k_n=k_n)
    from hoexp.station import stick

    if opts.pilot == "joystick":
        return stick.JoystickStick(
            device_index=opts.joystick_index,
            axis=opts.joystick_axis,
            invert=opts.invert,
            limit_deg=plan.stick.limit_deg,
        )  # the tick applies the plan's dead zone
    return stick.KeyboardMouseStick(
        mode="keys" if opts.pilot == "keyboard" else "mouse", limit_deg=plan.stick.limit_deg
    )


TRACE_EVERY = 10
"""Ticks between the values of the status's e trace (10 Hz at 100 Hz)."""
TRACE_LEN = 50
"""Values in the status's e trace (5 s at 10 Hz; the message allows at most 64)."""


class StatusPublisher:
    """on_tick hook: every `every` ticks publish a small JSON status (off the critical path
    as far as possible: a put of ~600 bytes, five times a second). The status carries the
    last :data:`TRACE_LEN` values of e (deg, every :data:`TRACE_EVERY` ticks) for the console's
    live trace, and the overruns so far (ticks that started more than a tick period late)."""

    def __init__(
        self,
        zsession,
        station: str,
        run_id: str,
        condition: str,
        link=None,
        every: int = 20,
        dt_s: float = 0.01,
        period_s: float | None = None,
    ):
        from collections import deque

        from hoexp.station.transport import declare_publisher, json_bytes, key

        self.pub = declare_publisher(zsession, key(station, "loop", "status")) if zsession else None
        self._json = json_bytes
        self.run_id, self.condition, self.link, self.every, self.dt_s = run_id, condition, link, every, dt_s
        self.period_s = dt_s if period_s is None else period_s
        """Wall-clock tick period (dt / speed): a tick later than this is an overrun, as in the recording."""
        self.max_late = 0.0
        self.overruns = 0
        self.trace: deque = deque(maxlen=TRACE_LEN)
        self.display = None
        self.session_display = None
        self.live = None

    def __call__(self, s) -> None:
        self.max_late = max(self.max_late, s.tick_lateness)
        if s.tick_lateness > self.period_s:
            self.overruns += 1
        if s.k % TRACE_EVERY == 0:
            self.trace.append(round(float(s.e), 4))
        if self.session_display is not None:  # the participant sees it soonest
            self.session_display.put_values(s)
            if self.session_display.lost:
                from hoexp.sim.clock import StopRun

                raise StopRun("the participant's display process (hoexp display) vanished mid-run")
        if self.live is not None:
            self.live(s)
        if self.display is not None:
            self.display.update(s.e, s.f_t, s.x)
        if self.pub is None or s.k % self.every:
            return
        alive = None if self.link is None else self.link.alive
        self.pub.put(
            self._json(
                dict(
                    state="running",
                    run_id=self.run_id,
                    condition=self.condition,
                    k=s.k,
                    t=s.t,
                    in_window=s.in_window,
                    max_lateness_ms=self.max_late * 1e3,
                    overruns=self.overruns,
                    platform_alive=alive,
                    e_trace_deg=[v if math.isfinite(v) else None for v in self.trace],
                    e_trace_dt_s=TRACE_EVERY * self.dt_s,
                )
            )
        )
        self.max_late = 0.0


ABORTED = stopping.ABORTED
_interrupt = stopping.interrupt
"""The handler of SIGTERM, SIGINT and SIGHUP (:func:`hoexp.station.stopping.interrupt`)."""


def run_one(
    plan: Plan,
    text: str,
    sha: str,
    subject: str,
    nxt: NextRun,
    recordings: Path,
    opts: StationOptions,
    zsession=None,
    log=print,
    make_live=None,
) -> dict:
    """Record one run with the station's parts; returns the result as a dict.

    `make_live` (``RunSpec -> sink``, e.g. :func:`hoexp.replay.live.live_factory`) adds a live view.
    The run holds the subject folder's :class:`~hoexp.recording.lock.SessionLock` (or the one the
    console handed over) and is refused while another process records this subject."""
    from hoexp.recording.lock import SessionLock

    folder = run_folder(recordings, plan.name, subject, nxt.condition).parent
    with SessionLock(folder, f"hoexp run {nxt.condition} {nxt.run_id}"):
        return _run_one(plan, text, sha, subject, nxt, recordings, opts, zsession, log, make_live)


def _run_one(plan, text, sha, subject, nxt, recordings, opts, zsession, log, make_live) -> dict:
    from hoexp.recording.paths import check_recordings_folder
    from hoexp.sim.clock import FastClock
    from hoexp.sim.platform import PlatformModel
    from hoexp.station.realtime import RealTimeClock

    check_recordings_folder(recordings)
    mode = {True: "window", False: "none"}.get(opts.display, opts.display)
    if mode not in DISPLAY_MODES:
        raise HoexpError(f"--display {mode!r} is not a display mode (allowed: {', '.join(DISPLAY_MODES)})")
    if mode == "session" and (zsession is None or opts.clock != "realtime"):
        raise HoexpError("--display session needs zenoh and --clock realtime (the display runs in real time)")
    screen = None
    if mode == "session":  # refused here, before anything is opened or recorded, if the display is not up
        from hoexp.station.display_link import SessionDisplay

        screen = SessionDisplay(zsession, opts.station)
        try:
            screen.require_alive()
        except HoexpError:
            screen.close()
            raise
    f_n = plan.simulated_pilot.remnant.f_n if opts.f_n is None and plan.simulated_pilot else (opts.f_n or 0.0)
    needs_motion = plan.conditions[nxt.condition].has_motion
    link = None
    if opts.platform == "zenoh":
        from hoexp.station.platform_link import PlatformLink

        link = PlatformLink(
            zsession,
            opts.station,
            plan.timing.dt_s,
            silence_timeout_s=plan.platform.silence_timeout_s,
            follow_tolerance_deg=None if plan.platform.actuator else 0.01,
        )
        if needs_motion:
            link.require_alive()
        platform = link
    else:
        platform = PlatformModel(plan.platform, plan.timing.dt_s)
    source = make_source(plan, nxt.condition, opts, f_n)
    clock = RealTimeClock(plan.timing.tick_rate_hz, speed=opts.speed) if opts.clock == "realtime" else FastClock()
    spec = RunSpec(
        plan,
        text,
        sha,
        subject,
        nxt.condition,
        nxt.kind,
        nxt.index,
        nxt.attempt,
        clock=opts.clock,
        extra={"pilot": opts.pilot, "f_n": f_n, "platform": opts.platform, "station": opts.station},
    )
    path = run_folder(recordings, plan.name, subject, nxt.condition) / f"{spec.run_id}.mcap"
    period_s = plan.timing.dt_s / opts.speed if opts.clock == "realtime" else float("inf")  # as the recording counts
    status = StatusPublisher(
        zsession, opts.station, spec.run_id, nxt.condition, link, dt_s=plan.timing.dt_s, period_s=period_s
    )
    if make_live is not None:
        status.live = make_live(spec)
    render = None
    # SIGTERM (the console's abort), SIGINT and SIGHUP stop the run motion first; before the run has
    # begun (the countdown: nothing moves yet) they end it at once (the display then shows the
    # aborted run's feedback, not "Get ready").
    stop = stopping.new_run()
    previous = stopping.install()
    inbox = stopping.ReasonInbox(sys.stdin, stop) if opts.reason_from_stdin else None
    result = None
    try:
        if ABORTED.is_set() or stop.requested:  # asked to stop while starting (an interrupt may have been swallowed)
            raise KeyboardInterrupt
        look = dict(display=plan.conditions[nxt.condition].display, full_scale_deg=plan.display.full_scale_deg)
        if screen is not None:
            status.session_display = screen
            countdown = dict(title="Get ready", subtitle=f"{nxt.condition}: {nxt.kind} run {nxt.index}")
            screen.show("countdown", seconds=opts.countdown_s, **countdown, **look)
            time.sleep(opts.countdown_s)
            screen.show("tracking", **look)
        if mode == "window":
            from hoexp.station.pfd import PrimaryFlightDisplay, open_window
            from hoexp.station.pfd_render import RenderLoop

            pfd = PrimaryFlightDisplay.for_condition(plan, nxt.condition, surface=open_window())
            render = RenderLoop(pfd).start()
            status.display = render
            render.show_countdown(opts.countdown_s, f"{nxt.condition}: {nxt.kind} run {nxt.index}")
            time.sleep(opts.countdown_s)
            render.show_tracking()
        hooks = {}
        if screen is not None:
            hooks = dict(on_start=screen.attach, end_details=lambda: {"display_frames": screen.detach()})
        if stop.requested:
            raise KeyboardInterrupt
        hooks.update(stop=stop, stop_reason=inbox.wait if inbox is not None else None)
        result = execute_run(spec, path, source, platform, clock=clock, on_tick=status, **hooks)
    except KeyboardInterrupt:
        result = None
    finally:
        # The run is over (recorded, or aborted): a signal from now on is only noted, it must not turn
        # its result into "aborted before the run began"; the handlers before the run are put back at the end.
        stop.armed = True
        figures = screen.detach() if screen is not None else None
        try:
            _feedback(render, screen, result, plan, subject, recordings, nxt, opts)
        except Exception as exc:  # noqa: BLE001 - the recorded result matters more than the feedback screen
            log(f"feedback screen failed: {type(exc).__name__}: {exc}")
        if link is not None:
            link.close()
        if status.live is not None:
            status.live.close()
    out = dict(
        path=str(path), run_id=spec.run_id, condition=nxt.condition, run_kind=nxt.kind, subject=subject, plan=plan.name
    )
    if result is None:
        out.update(
            status="aborted", reason=f"{stop.what or 'interrupted'} before the run began", rms_e_deg=float("nan")
        )
    else:
        out.update(status=result.status, reason=result.reason, rms_e_deg=result.rms_e_deg, quality=result.quality)
        if result.recording_error:
            out.update(recording_error=result.recording_error)
    if screen is not None:
        out.update(display_frames=figures)
    if zsession is not None:
        from hoexp.station.transport import key, publish_json

        publish_json(zsession, key(opts.station, "recording", "closed"), out)
        publish_json(zsession, key(opts.station, "loop", "status"), dict(state="idle", last=out))
    stopping.restore(previous)
    return out


def _feedback(render, screen, result, plan, subject, recordings, nxt, opts) -> None:
    """The participant's feedback after a run (this run's RMS and the condition's trend), then the
    window of a ``--display window`` run closed and the session display let go."""
    if render is not None:
        try:
            if result is not None:
                from hoexp.experiment.session import session_progress

                history = _earlier(rms_history(session_progress(plan, subject, recordings)[0], nxt.condition), result)
                values, labels = [v for _, v in history], [label for label, _ in history]
                render.show_feedback(result.rms_e_deg, f"{nxt.condition} {nxt.kind} {nxt.index}", values, labels)
                time.sleep(opts.countdown_s)
        finally:
            render.stop()
    if screen is not None:
        try:
            history = _earlier(rms_history(_progress(plan, subject, recordings), nxt.condition), result)
            rms = result.rms_e_deg if result is not None else float("nan")
            screen.show(
                "feedback",
                title=f"{nxt.condition} {nxt.kind} {nxt.index}",
                seconds=opts.countdown_s,
                rms_e_deg=rms if np.isfinite(rms) else None,
                history=[v for _, v in history[-100:]],
                history_labels=[label for label, _ in history[-100:]],
            )
        finally:
            screen.close()


def _earlier(history, result):
    """`history` without this run (already counted in the session's progress if it completed)."""
    rms = result.rms_e_deg if result is not None else float("nan")
    if history and np.isfinite(rms) and abs(history[-1][1] - rms) < 1e-9:
        return history[:-1]
    return history


def _progress(plan, subject, recordings):
    from hoexp.experiment.session import session_progress

    return session_progress(plan, subject, recordings)[0]


def rms_history(progress, condition: str) -> list[tuple[str, float]]:
    """(label, RMS error) of the condition's completed runs with a finite RMS, training first:
    T1, T2, ..., then M1, M2, ... (the feedback screen's bars)."""
    for p in progress:
        if p.condition == condition:
            runs = [(f"T{i}", v) for i, v in enumerate(p.training_rms, 1)]
            runs += [(f"M{i}", v) for i, v in enumerate(p.measurement_rms, 1)]
            return [(label, float(v)) for label, v in runs if np.isfinite(v)]
    return []
