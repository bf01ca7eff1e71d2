"""The motion platform over zenoh: the stand-in server and the loop's link to it.

:class:`PlatformServer` runs in the ``hoexp platform`` process (the stand-in for the SIMONA
hexapod). Every setpoint it receives is applied `delay_s` of wall-clock time after its
arrival, through the plan's optional actuator dynamics and travel limits, and the resulting
state is published; without new setpoints the last state is re-published every tick, so the
loop can tell a quiet platform from a dead one. It holds a liveliness token while it runs.
It applies only what :class:`~hoexp.station.platform_guard.SetpointGuard` accepts (one run at
a time, in sequence, finite, inside the limits), moves no faster than the limits allow
(:func:`~hoexp.station.platform_guard.slew`), reports every rejection on
``hoexp/<station>/platform/rejected`` and ramps to neutral when its run falls silent.

:class:`PlatformLink` is the loop's side, with the same ``step(setpoint) -> state`` as the
in-process :class:`~hoexp.platform.PlatformModel`: it publishes the setpoint and returns the
newest state received, never waiting on the network. If the platform's token disappears, no
state arrives for `silence_timeout_s`, or the reported states stop following this run's own
setpoints (another run's token, or a yaw that is not the one sent for the tick it echoes), the
link ramps the setpoint to neutral over `ramp_s` and then ends the run
(:class:`~hoexp.sim.clock.StopRun`), which is recorded as invalid. A stop (the operator, a
signal: :meth:`PlatformLink.stop`) takes the same ramp (:class:`~hoexp.sim.platform.NeutralRamp`,
from the last setpoint sent) and ends the run as aborted once neutral was sent; :meth:`PlatformLink.release`
then hands the platform back at once.
"""

from __future__ import annotations

import collections
import math
import os
import threading
import time

import numpy as np

from hoexp.errors import HoexpError
from hoexp.plan import Platform
from hoexp.sim.clock import StopRun
from hoexp.sim.platform import RAMP_S, NeutralRamp, PlatformDynamics
from hoexp.station.platform_guard import Limits, SetpointGuard, neutral_ramp, slew
from hoexp.station.transport import MOTION, declare_publisher, encoding_problem, key, publish_json


def _fast_publisher(session, key_expr: str):
    """Express (unbatched) and, as the interface table says for MOTION keys, dropping under
    congestion: a put never blocks the tick. The publisher carries the key's encoding
    (``application/octet-stream;hoexp.Motion/1``)."""

    return declare_publisher(session, key_expr, express=True)


class PlatformServer:
    """Wall-clock platform stand-in publishing its state over zenoh.

    Parameters
    ----------
    session : zenoh.Session
    station : str
    config : hoexp.plan.Platform
        Delay, actuator and limits (the plan's ``platform`` section).
    tick_rate_hz : float
        Heartbeat rate when no setpoints arrive (and the actuator's step rate).
    """

    NO_RUN = bytes(16)
    """The token in states published before any run's setpoint was applied."""

    def __init__(self, session, station: str, config: Platform, tick_rate_hz: float = 100.0, *, ramp_s: float = 1.0):
        self.config = config
        self.session, self.station = session, station
        self.period_s = 1.0 / tick_rate_hz
        self.dynamics = PlatformDynamics(config, self.period_s)
        self.limits = Limits.of(config)
        self.guard = SetpointGuard(self.limits)
        self.ramp_n = max(1, round(ramp_s / self.period_s))
        self._ramp: tuple[float, int] | None = None  # (yaw at the start, step) while returning to neutral
        self.token = self.NO_RUN
        self._pending: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.state = np.zeros(3)
        self.k_applied = -1.0
        self.published = 0
        self._pub = _fast_publisher(session, key(station, "platform", "state"))
        self._setpoint_key = key(station, "motion", "setpoint")
        self._sub = session.declare_subscriber(self._setpoint_key, self._on_setpoint)
        self._token = session.liveliness().declare_token(key(station, "platform", "alive"))
        self._thread = threading.Thread(target=self._run, name="platform", daemon=True)
        self._thread.start()

    def _on_setpoint(self, sample) -> None:
        raw = sample.payload.to_bytes()
        now = time.perf_counter()
        wrong = encoding_problem(sample, self._setpoint_key)
        if wrong is not None or len(raw) != MOTION.size:
            reason = f"setpoint with {wrong}" if wrong else f"setpoint of {len(raw)} bytes (expected {MOTION.size})"
            self.guard.rejected[reason] = self.guard.rejected.get(reason, 0) + 1
            self._reject(reason, None)
            return
        token, k, t, yaw, rate, acc = MOTION.unpack(raw)
        if k == SetpointGuard.RELEASE:
            self.guard.release(token)
            return
        reason = self.guard.check(token, k, yaw, rate, acc, now)
        if reason is not None:
            self._reject(reason, k)
            return
        self._pending.append((now + self.config.delay_s, token, k, t, yaw, rate, acc))
        self._wake.set()

    def _reject(self, reason: str, k) -> None:
        """Report a rejected setpoint (the first ten of each reason, then every hundredth)."""
        n = self.guard.rejected.get(reason, 0)
        if n <= 10 or n % 100 == 0:
            publish_json(
                self.session, key(self.station, "platform", "rejected"), {"reason": reason, "k": k, "count": n}
            )

    def _run(self) -> None:
        perf = time.perf_counter
        last_pub = perf()
        while not self._stop.is_set():
            due = self._pending[0][0] if self._pending else last_pub + self.period_s
            remaining = due - perf()
            if remaining > 0.001:
                self._wake.wait(remaining - 0.001)
                self._wake.clear()
                continue
            while perf() < due:  # spin the last millisecond: sleep overshoots
                pass
            if self._pending and self._pending[0][0] <= perf():
                _, token, k, t, yaw, rate, acc = self._pending.popleft()
                self._ramp = None
                target = self.dynamics.apply([[yaw, rate, acc]])[0]
                self.state = slew(self.state, target, self.period_s, self.limits)
                self.token, self.k_applied, t_applied = token, k, t
            else:
                t_applied = math.nan
                self._return_when_silent()
            self._pub.put(MOTION.pack(self.token, int(self.k_applied), t_applied, *self.state))
            self.published += 1
            last_pub = perf()

    def _return_when_silent(self) -> None:
        """A run that fell silent away from neutral: ramp to neutral (then hold it)."""
        if self.guard.owned(time.perf_counter()) or not (self._ramp or np.any(self.state != 0.0)):
            return
        y0, i = self._ramp or (float(self.state[0]), 0)
        self.state = neutral_ramp(y0, i + 1, self.ramp_n, self.period_s)
        self._ramp = (y0, i + 1) if i + 1 < self.ramp_n else None
        if self._ramp is None:
            self.state = np.zeros(3)

    def healthy(self) -> bool:
        """True while the stepping thread runs."""
        return self._thread.is_alive()

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2)
        self._token.undeclare()
        self._sub.undeclare()
        self._pub.undeclare()


class PlatformLink:
    """The loop's link to the platform process; a drop-in for PlatformModel.

    Parameters
    ----------
    session : zenoh.Session
    station : str
    dt_s : float
        Tick period, s.
    silence_timeout_s : float
        A platform silent (or without its liveliness token) this long is a fault.
    ramp_s : float
        Duration of the ramp of the setpoint to neutral after a fault or a stop, s.
    follow_tolerance_deg : float or None
        Largest difference between the yaw a state reports and the yaw this run sent for the
        tick it echoes; None skips the check (a platform with actuator dynamics).
    grace_s : float
        From the start of a run, how long states of earlier runs are tolerated.
    """

    def __init__(
        self,
        session,
        station: str,
        dt_s: float,
        *,
        silence_timeout_s: float = 0.1,
        ramp_s: float = RAMP_S,
        follow_tolerance_deg: float | None = 0.01,
        grace_s: float = 0.5,
    ):
        self.session, self.station, self.dt_s = session, station, dt_s
        self.silence_timeout_s, self.ramp_s = silence_timeout_s, ramp_s
        self.follow_tolerance_deg, self.grace_ticks = follow_tolerance_deg, round(grace_s / dt_s)
        self._latest = (0.0, -1, np.zeros((1, 3)), bytes(16))  # (arrival time, k applied, state, token)
        self.round_trips: list[float] | None = None
        """Set to a list to collect setpoint -> state round trips, s (the platform delay included)."""
        self._sent_at: dict[int, float] = {}
        self._token_alive = False
        self.ignored: str | None = None
        """The last sample on the state key that was not a platform state (said when the platform seems silent)."""
        self._pub = _fast_publisher(session, key(station, "motion", "setpoint"))
        self._state_key = key(station, "platform", "state")
        self._sub = session.declare_subscriber(self._state_key, self._on_state)
        self._live = session.liveliness().declare_subscriber(
            key(station, "platform", "alive"), self._on_token, history=True
        )
        self.token: bytes | None = None
        self.reset()

    # -- callbacks (zenoh threads): single assignments only, read by the tick -------------
    def _on_state(self, sample) -> None:
        raw = sample.payload.to_bytes()
        wrong = encoding_problem(sample, self._state_key)
        if wrong is not None or len(raw) != MOTION.size:  # not a platform state: ignored, and said on silence
            self.ignored = f"a state with {wrong}" if wrong else f"a state of {len(raw)} bytes (expected {MOTION.size})"
            return
        token, k, t_applied, yaw, rate, acc = MOTION.unpack(raw)
        now = time.perf_counter()
        self._latest = (now, k, np.array([[yaw, rate, acc]]), token)
        if self.round_trips is not None and not math.isnan(t_applied):
            sent = self._sent_at.pop(int(k), None)
            if sent is not None:
                self.round_trips.append(now - sent)

    def _on_token(self, sample) -> None:
        import zenoh

        self._token_alive = sample.kind == zenoh.SampleKind.PUT

    # -- the loop's side ------------------------------------------------------------------
    def wait_alive(self, timeout_s: float = 2.0) -> bool:
        """True once the platform's token and a first state have been seen (waits, off the tick)."""
        deadline = time.perf_counter() + timeout_s
        while time.perf_counter() < deadline:
            if (
                self._token_alive
                and self._latest[0] > 0
                and time.perf_counter() - self._latest[0] < self.silence_timeout_s
            ):
                return True
            time.sleep(0.01)
        return False

    def require_alive(self, timeout_s: float = 5.0) -> None:
        """Wait (between runs, off the tick) up to `timeout_s` for the platform; refuse the run without it.

        5 s covers a platform process that is being restarted (it takes about 3 s to start here)."""
        if not self.wait_alive(timeout_s):
            ignored = f" (received and ignored {self.ignored})" if self.ignored else ""
            raise HoexpError(
                f"no motion platform is alive on station {self.station!r} (key "
                f"{key(self.station, 'platform', 'alive')}){ignored}; start it with `hoexp platform PLAN` "
                "before a run with motion"
            )

    def reset(self, monitor: bool = True) -> None:
        """Start a run. With `monitor` (runs with motion) a silent or vanished platform is a fault;
        without it (no motion) the setpoints, all neutral, are sent but the platform is not needed."""
        self.monitor = monitor
        self.k = 0
        self.fault: str | None = None
        self._ramp: NeutralRamp | None = None
        self.last_sent = np.zeros((1, 3))
        self._release()  # hand the platform back from the previous run, if any
        self.token = os.urandom(16)
        """This run's token: the platform applies one run's setpoints and echoes the token."""
        self._sent_yaw: dict[int, float] = {}

    def _check(self) -> str | None:
        silent = time.perf_counter() - self._latest[0]
        if not self._token_alive:
            return "the motion platform's liveliness token disappeared"
        if silent > self.silence_timeout_s:
            ignored = f"; received and ignored {self.ignored}" if self.ignored else ""
            return (
                f"the motion platform was silent for {silent * 1000:.0f} ms "
                f"(limit {self.silence_timeout_s * 1000:.0f} ms){ignored}"
            )
        if self.k < self.grace_ticks:
            return None
        _, k_applied, state, token = self._latest
        if token != self.token:
            return (
                "the motion platform reports another run's states (a second loop, or a client that is "
                "not the platform?)"
            )
        sent = self._sent_yaw.get(k_applied)
        tol = self.follow_tolerance_deg
        if tol is not None and sent is not None and abs(state[0, 0] - sent) > tol:
            return (
                f"the motion platform's state does not follow this run's setpoints (yaw {state[0, 0]:.3f} "
                f"deg reported for tick {k_applied}, {sent:.3f} deg sent)"
            )
        return None

    @property
    def alive(self) -> bool:
        """True while the platform's liveliness token is present."""
        return self._token_alive

    def latest_state(self) -> np.ndarray:
        """The newest state received (1, 3); read at the start of each tick."""
        return self._latest[2]

    def step(self, setpoint) -> np.ndarray:
        """Publish the setpoint of this tick; return the newest reported state (1, 3)."""
        setpoint = np.asarray(setpoint, float).reshape(1, 3)
        if self.monitor and self._ramp is None and self.k > 0:
            self.fault = self._check()
            if self.fault is not None:
                self._ramp = NeutralRamp(self.last_sent, self.ramp_s, self.dt_s)
        if self._ramp is not None:
            setpoint = self._next_ramp_step()
        self.last_sent = setpoint
        if self.round_trips is not None:
            self._sent_at[self.k] = time.perf_counter()
        self._sent_yaw[self.k] = float(setpoint[0, 0])
        self._sent_yaw.pop(self.k - 256, None)  # the check needs the last few hundred ms
        self._pub.put(MOTION.pack(self.token, self.k, self.k * self.dt_s, *setpoint[0]))
        self.k += 1
        return self._latest[2]

    def _next_ramp_step(self) -> np.ndarray:
        """Raised-cosine ramp of the yaw setpoint from where it was to neutral; after a fault, then StopRun."""
        if self._ramp.done and self.fault is not None:
            raise StopRun(f"{self.fault}; setpoint ramped to neutral over {self.ramp_s:g} s")
        return self._ramp.next()

    def stop(self) -> None:
        """Return to neutral (the operator or a signal stopped the run): from the next :meth:`step`
        on the setpoints follow the ramp from the last one sent; a second call changes nothing."""
        if self._ramp is None:
            self._ramp = NeutralRamp(self.last_sent, self.ramp_s, self.dt_s)

    @property
    def stopped(self) -> bool:
        """True once :meth:`stop` was called and neutral was sent (not after a fault: that ends in StopRun)."""
        return self._ramp is not None and self._ramp.done and self.fault is None

    def release(self) -> None:
        """Hand the platform back now (it is at neutral, or returns there on its own)."""
        self._release()

    def _release(self) -> None:
        if self.token is not None:
            self._pub.put(MOTION.pack(self.token, SetpointGuard.RELEASE, math.nan, 0.0, 0.0, 0.0))

    def close(self) -> None:
        try:
            self._release()
        except Exception:  # noqa: BLE001  (the session may be gone already)
            pass
        for h in (self._live, self._sub, self._pub):
            try:
                h.undeclare()
            except Exception:  # already gone with the session
                pass
