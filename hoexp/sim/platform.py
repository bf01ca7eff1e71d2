"""Motion-platform model: pure delay (SIMONA: 30 ms), optional actuator dynamics, travel limits.

The same model runs in-process under the fast clock and inside the platform stand-in
process (``hoexp platform``) in wall-clock time. It receives the motion setpoint of tick k
(yaw, rate, acceleration after the washout) and returns the state the platform reports at
tick k+1, i.e. the setpoint delayed by `delay_s` measured from that next tick.
"""

from __future__ import annotations

import numpy as np

from hoexp.plan import Platform
from hoexp.sim.lti import DiscreteLTI, FractionalDelay, zoh_exact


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
    """

    def __init__(self, config: Platform, dt_s: float, batch: int = 1):
        if config.delay_s < dt_s - 1e-12:
            raise ValueError(
                f"platform.delay_s = {config.delay_s} s is below one tick ({dt_s} s): "
                "the reported state of tick k+1 can only depend on setpoints up to tick k"
            )
        self.config = config
        self.dt_s = dt_s
        self.batch = batch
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
        self.dynamics.reset()
        self._state = np.zeros((self.batch, 3))
        self.last_sent = self._state

    def latest_state(self) -> np.ndarray:
        """The state returned by the last :meth:`step` (zeros after :meth:`reset`)."""
        return self._state

    def step(self, setpoint) -> np.ndarray:
        """Take setpoint (batch, 3) of tick k; return the reported state (batch, 3) for tick k+1."""
        self.last_sent = setpoint
        delayed = self._delay.step(setpoint)
        self._state = delayed if self._pure_delay else self.dynamics.apply(delayed)
        return self._state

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
