"""Motion-platform model: pure delay (SIMONA: 30 ms), optional actuator dynamics, travel limits.

The same model runs in-process under the fast clock and inside the platform stand-in
process (``hoexp platform``) in wall-clock time. It receives the motion setpoint of tick k
(yaw, rate, acceleration after the washout) and returns the state the platform reports at
tick k+1, i.e. the setpoint delayed by `delay_s` measured from that next tick.

A run that is stopped early (the operator, a signal) returns the platform to neutral before it
ends: :meth:`PlatformModel.stop` makes the next setpoints follow :func:`neutral_ramp` (a raised
cosine from the last setpoint sent, :class:`NeutralRamp`) instead of the tick's, the same return
the loop's zenoh link (:class:`~hoexp.station.platform_link.PlatformLink`) makes, so the fast
clock, the tests and the station share one stop path.
"""

from __future__ import annotations

import math

import numpy as np

from hoexp.plan import Platform
from hoexp.sim.kernels import delay_rows
from hoexp.sim.lti import DiscreteLTI, FractionalDelay, zoh_exact

RAMP_S = 1.0
"""Default duration of the return to neutral after a stop or a fault, s (bounded: nothing waits longer)."""


def neutral_ramp(yaw0_deg, i: int, n: int, dt_s: float) -> np.ndarray:
    """Step `i` of `n` of the raised-cosine ramp of yaw from `yaw0_deg` to 0: (yaw, rate, acc).

    Parameters
    ----------
    yaw0_deg : float or ndarray (batch,)
        Yaw where the ramp starts, deg.
    i, n : int
        Step of the ramp (0: the start, `n`: neutral) and its number of steps.
    dt_s : float
        Step period, s.

    Returns
    -------
    ndarray (3,) for a float `yaw0_deg`, else (batch, 3)
        Yaw deg, rate deg/s, acceleration deg/s^2 (0 at the last step).
    """
    s = min(i, n) / n
    w = math.pi / (n * dt_s)
    y0 = np.asarray(yaw0_deg, float)
    yaw = y0 * 0.5 * (1 + math.cos(math.pi * s))
    rate = -y0 * 0.5 * w * math.sin(math.pi * s)
    acc = -y0 * 0.5 * w * w * math.cos(math.pi * s) if i < n else np.zeros_like(y0)
    return np.stack([yaw, rate, acc], axis=-1)


class NeutralRamp:
    """The return of the setpoint to neutral, one step per tick, from the last setpoint sent.

    Parameters
    ----------
    last_sent : ndarray (batch, 3)
        The setpoint sent last (yaw deg, rate deg/s, acc deg/s^2); the ramp starts at its yaw.
    ramp_s : float
        Duration of the ramp, s.
    dt_s : float
        Tick period, s.

    A platform already at neutral (everything sent was 0: a run without motion) needs no ramp:
    :attr:`done` at once.
    """

    def __init__(self, last_sent, ramp_s: float, dt_s: float):
        last = np.asarray(last_sent, float)
        self.yaw0 = last[:, 0].copy()
        self.n = max(1, round(ramp_s / dt_s))
        self.dt_s = dt_s
        self.i = self.n if not np.any(last) else 0

    @property
    def done(self) -> bool:
        """True once the last step (neutral) was handed out."""
        return self.i >= self.n

    def next(self) -> np.ndarray:
        """The next step's setpoint (batch, 3): step 1 at the first call, neutral from step n on."""
        self.i = min(self.i + 1, self.n)
        return neutral_ramp(self.yaw0, self.i, self.n, self.dt_s)


class PlatformDynamics:
    """What the platform does to a (delayed) command: optional actuator dynamics, travel limits.

    Parameters
    ----------
    config : hoexp.plan.Platform
    dt_s : float
        Period at which :meth:`apply` is called, s.
    batch : int
    """

    def __init__(self, config: Platform, dt_s: float, batch: int = 1):
        self.config = config
        self.batch = batch
        self.actuator = None
        if config.actuator is not None:
            w, z = config.actuator.omega_rad_s, config.actuator.zeta
            a = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
            b = np.array([[0.0], [w * w]])
            ad, bd = zoh_exact(a, b, dt_s)
            c = np.array([[1.0, 0.0], [0.0, 1.0], [-w * w, -2 * z * w]])
            d = np.array([[0.0], [0.0], [w * w]])
            self.actuator = DiscreteLTI(ad, bd, c, d, batch=batch)

    def reset(self) -> None:
        if self.actuator is not None:
            self.actuator.reset()

    def apply(self, command) -> np.ndarray:
        """State (batch, 3) reached from `command` (batch, 3): yaw deg, rate deg/s, acc deg/s^2."""
        state = np.array(command, float).reshape(self.batch, 3)
        if self.actuator is not None:
            # The actuator follows the commanded yaw; rate and acceleration are its own.
            yaw = state[:, :1]
            act = self.actuator
            act.step(yaw)
            state = act.state @ act.cd.T + yaw @ act.dd.T
        c = self.config
        for i, lim in enumerate((c.yaw_limit_deg, c.rate_limit_deg_s, c.acc_limit_deg_s2)):
            if lim is not None:
                state[:, i] = np.clip(state[:, i], -lim, lim)
        return state


class PlatformModel:
    """Steppable platform stand-in for a batch of runs (fast clock, Monte Carlo, tests).

    Parameters
    ----------
    config : hoexp.plan.Platform
        Delay (>= one tick), optional second-order actuator and travel limits.
    dt_s : float
        Tick period, s.
    batch : int
        Independent platforms stepped together.
    ramp_s : float
        Duration of the return to neutral after :meth:`stop`, s.
    """

    def __init__(self, config: Platform, dt_s: float, batch: int = 1, *, ramp_s: float = RAMP_S):
        if config.delay_s < dt_s - 1e-12:
            raise ValueError(
                f"platform.delay_s = {config.delay_s} s is below one tick ({dt_s} s): "
                "the reported state of tick k+1 can only depend on setpoints up to tick k"
            )
        self.config = config
        self.dt_s = dt_s
        self.batch = batch
        self.ramp_s = ramp_s
        # The state reported at tick k+1 is the setpoint of time t_{k+1} - delay.
        self._delay = FractionalDelay(config.delay_s - dt_s, dt_s, (batch, 3))
        self.dynamics = PlatformDynamics(config, dt_s, batch)
        self._pure_delay = (
            self.dynamics.actuator is None
            and config.yaw_limit_deg is None
            and config.rate_limit_deg_s is None
            and config.acc_limit_deg_s2 is None
        )
        self.reset()

    # -- PlatformPort ---------------------------------------------------------------------
    alive = True
    """The model is always there."""

    def reset(self, monitor: bool = True) -> None:  # noqa: ARG002  (nothing to monitor in-process)
        self._delay.reset()
        self._heads = np.array([0, self._delay.whole], dtype=np.int64)  # the kernel's head of the delay
        self.dynamics.reset()
        self._state = np.zeros((self.batch, 3))
        self.last_sent = self._state
        self._ramp: NeutralRamp | None = None

    def stop(self) -> None:
        """Return to neutral: from the next :meth:`step` on, the setpoints follow the ramp from the
        last setpoint sent (the tick's are ignored); :attr:`stopped` once neutral was sent. A second
        call changes nothing (the ramp goes on)."""
        if self._ramp is None:
            self._ramp = NeutralRamp(self.last_sent, self.ramp_s, self.dt_s)

    @property
    def stopped(self) -> bool:
        """True once :meth:`stop` was called and the ramp has reached neutral."""
        return self._ramp is not None and self._ramp.done

    def release(self) -> None:
        """Hand the platform back after a run (nothing to do in-process)."""

    def latest_state(self) -> np.ndarray:
        """The state returned by the last :meth:`step` (zeros after :meth:`reset`)."""
        return self._state

    def step(self, setpoint) -> np.ndarray:
        """Take setpoint (batch, 3) of tick k; return the reported state (batch, 3) for tick k+1.

        After :meth:`stop`, the ramp's setpoint is taken instead (and is :attr:`last_sent`)."""
        if self._ramp is not None:
            setpoint = self._ramp.next()
        self.last_sent = setpoint
        shape = (self.batch, 3)
        if type(setpoint) is not np.ndarray or setpoint.shape != shape or setpoint.dtype != np.float64:
            setpoint = np.broadcast_to(np.asarray(setpoint, np.float64), shape)
        delayed = np.empty(shape)
        delay_rows(self._delay.buffer, self._heads, self._delay.frac, setpoint, delayed)
        self._state = delayed if self._pure_delay else self.dynamics.apply(delayed)
        return self._state

    @property
    def compiled_delay(self) -> tuple | None:
        """The delay's buffer, heads and fraction for a compiled whole tick
        (:func:`~hoexp.sim.kernels.tick_step`), or None where the tick's setpoint is not simply
        delayed: actuator dynamics or travel limits, or a return to neutral under way."""
        if not self._pure_delay or self._ramp is not None:
            return None
        return self._delay.buffer, self._heads, self._delay.frac

    def stepped_in(self, sent: np.ndarray, state: np.ndarray) -> None:
        """A compiled whole tick sent `sent` and the delay gave `state` (batch, 3), as :meth:`step` would."""
        self.last_sent = sent
        self._state = state

    def observed_rate_response(self, omega_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
        """Frequency response from the rate setpoint of tick k to the rate the next observation shows.

        The model's delay, the actuator's rate response if any, and the one tick between sending
        a setpoint and the next observation.
        """
        w = np.asarray(omega_rad_s, float)
        p = self._delay.frequency_response(w, dt_s) * np.exp(-1j * w * dt_s)
        if self.dynamics.actuator is not None:
            p = p * self.dynamics.actuator.frequency_response(w, dt_s)[:, 1, 0]
        return p
