"""Clocks that drive the per-tick unit: as fast as possible, or in real time.

:func:`run_ticks` is the one driver loop: observe, let the stick source act, step the
world, exchange the motion setpoint with the platform, hand the sample to a sink. The clock
decides only *when* each tick starts, and measures how late it started.

Stopping a run early (the operator's abort, a signal) is one path for every clock: whoever
wants the run stopped calls :meth:`StopRequest.request` (from a signal handler or any thread:
it only assigns). The driver looks at it once per tick: at the first tick that sees it, the
platform is told to :meth:`~PlatformPort.stop` (that tick's setpoint is the first step of the
raised-cosine ramp to neutral from the last setpoint sent), the ticks go on, recorded, through
the ramp, and the run ends once the platform reports :attr:`~PlatformPort.stopped`; a later
request during the ramp is noted, never skips it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from hoexp.sim.compiled import compiled_tick
from hoexp.sim.signals import TickSample
from hoexp.sim.tick import TrackingLoop


class PlatformPort(Protocol):
    """Where the tick meets the motion platform: the in-process :class:`~hoexp.sim.platform.PlatformModel`
    or the zenoh :class:`~hoexp.station.platform_link.PlatformLink` to the platform process.

    States and setpoints are arrays (batch, 3): yaw deg, rate deg/s, acceleration deg/s².
    """

    def reset(self, monitor: bool = True) -> None:
        """Start a run; with `monitor` (a condition with motion) a missing platform is a fault."""

    def step(self, setpoint: np.ndarray) -> np.ndarray:
        """Take the setpoint of tick k; return the newest reported state (for tick k+1)."""

    def latest_state(self) -> np.ndarray:
        """The newest reported state, handed to the tick at the start of each tick.

        A new state is a new array (a reported array is never changed in place): the loop
        copies a state once and skips the array it was handed last.
        """

    @property
    def last_sent(self) -> np.ndarray:
        """What was really sent at the last step (a link may send a ramp to neutral instead)."""

    def stop(self) -> None:
        """Return to neutral: the next steps send the ramp from :attr:`last_sent` to neutral."""

    @property
    def stopped(self) -> bool:
        """True once :meth:`stop` was called and neutral was sent (at once if nothing moved)."""

    def release(self) -> None:
        """Hand the platform back after a run (its own return to neutral takes over)."""

    @property
    def alive(self) -> bool:
        """True while the platform is there (the model always is)."""


class FastClock:
    """No waiting: ticks run back to back (CI, demos, Monte Carlo). Lateness is zero."""

    name = "fast"
    scheduling = "none (fast clock)"
    overruns = 0

    def start(self) -> None:
        pass

    def stop(self) -> None:
        pass

    def wait(self, k: int) -> float:
        return 0.0


class StopRun(Exception):
    """Raised by a sink or source to end a run early; `reason` is recorded."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class StopRequest:
    """A request to end the run early, set from a signal handler or another thread.

    :meth:`request` only assigns (safe in a signal handler while ticks run); :func:`run_ticks`
    looks once per tick and fills :attr:`k` (the tick that saw the request: its setpoint is the
    first step of the ramp to neutral) and :attr:`ramp_end_k`.
    """

    def __init__(self) -> None:
        self.what: str | None = None
        """What asked first ("SIGTERM", "SIGINT (Ctrl-C)", "the console: a", ...); None: no request."""
        self.later: list[str] = []
        """Requests that came after the first (noted; the ramp goes on)."""
        self.at_s: float | None = None
        """``time.perf_counter()`` of the first request."""
        self.k: int | None = None
        """The tick that saw the request (None: not seen, e.g. the run had ended)."""
        self.ramp_end_k: int | None = None
        """The first tick not run because the platform was back at neutral."""
        self.tick = -1
        """The tick running (set by the driver at the start of each tick; -1 before the first)."""
        self.requested_in_tick: int | None = None
        """The tick that was running when the request came: :attr:`k` - this is the key-to-ramp time in ticks."""
        self.armed = False
        """True once the run has begun (set by the run, before its first tick): from then on a
        request is seen by the ticks, and a signal handler must only call :meth:`request`."""

    def request(self, what: str) -> None:
        """Ask the run to stop (`what` stopped it); a second request is only noted."""
        if self.what is None:
            self.at_s = time.perf_counter()
            self.requested_in_tick = self.tick
            self.what = what
        else:
            self.later.append(what)

    @property
    def requested(self) -> bool:
        return self.what is not None


def warm_up(loop: TrackingLoop, source, platform, ticks: int = 3) -> None:
    """Step the run's objects a few ticks off the clock, then reset the loop (the caller resets
    the source, and the platform if it is the in-process model, which the compiled tick steps).

    The first call of each compiled kernel loads it (tens of ms); doing that before the
    clock starts keeps the first real-time ticks on schedule. A platform link is never stepped.
    """
    obs = loop.reset()
    for _ in range(ticks):
        loop.step(source.act(obs))
        obs = loop.observe()
    loop.reset()
    compiled = compiled_tick(loop, source, platform)  # the in-process platform only: nothing moves
    if compiled is not None:
        for k in range(ticks):
            compiled(k)
        loop.reset()


def run_ticks(
    loop: TrackingLoop,
    source,
    platform: PlatformPort,
    clock,
    sink: Callable[[TickSample], None],
    n_ticks: int | None = None,
    stop: StopRequest | None = None,
) -> int:
    """Drive `loop` for `n_ticks` ticks (default: the whole run); return the ticks done.

    `sink` receives each tick's :class:`TickSample` (arrays of shape (batch,)), with the
    clock's lateness and the tick's compute time filled in. With `stop`, a request makes the
    platform return to neutral from the next tick on and ends the run once it is there (the
    ramp is bounded: the platform's ``ramp_s``; a run that reaches its last tick first ends
    there, and the platform's own return on release takes over).
    """
    loop.reset()
    n = loop.n_ticks if n_ticks is None else n_ticks
    clock.start()
    try:
        return _ticks(loop, source, platform, clock, sink, n, stop)
    finally:
        clock.stop()


def _ticks(loop, source, platform: PlatformPort, clock, sink, n, stop=None) -> int:
    compiled = compiled_tick(loop, source, platform)  # the whole tick in one call, where it can be
    try:
        return _tick_loop(loop, source, platform, clock, sink, n, stop, compiled)
    finally:
        if compiled is not None:
            compiled.sync()


def _tick_loop(loop, source, platform: PlatformPort, clock, sink, n, stop, compiled) -> int:
    perf = time.perf_counter
    make = TickSample._make
    wait, act, step, observe, report = clock.wait, source.act, loop.step, loop.observe, loop.report_platform
    latest, platform_step = platform.latest_state, platform.step
    for k in range(n):
        lateness = wait(k)
        t0 = perf()
        if stop is not None:
            stop.tick = k
            if stop.what is not None:  # one look per tick
                if stop.k is None:
                    stop.k = k
                    if compiled is not None:  # the ramp to neutral is the objects' own
                        compiled.sync()
                        compiled = None
                    platform.stop()
                if platform.stopped:
                    stop.ramp_end_k = k
                    return k
        if compiled is not None:
            sink(make(compiled(k) + (lateness, perf() - t0)))
            continue
        report(latest())  # a link's newest state, arrived between ticks (the same array: nothing to do)
        sample = step(act(observe()))
        setpoint = loop.setpoint
        report(platform_step(setpoint))
        sent = platform.last_sent
        if sent is not setpoint:  # a link may send something else (a ramp to neutral): record what was sent
            sample = loop.with_sent_setpoint(sample, sent)
        sink(make(sample[:-2] + (lateness, perf() - t0)))
    return n
