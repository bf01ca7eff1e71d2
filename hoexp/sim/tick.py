"""The per-tick unit: one tick of the tracking task, pure and steppable (paper Figs. 1a, 2a).

    stick --> u = gain * stick --> (+ f_d at Hc input) --> Hc = Kc/s^2 --> x
                                                           x --> washout H_mf --> motion setpoint
    display: e = f_t - x (compensatory), plus f_t and x (pursuit)

:class:`TrackingLoop` is the simulated world of one condition with a gymnasium-style
boundary: :meth:`~TrackingLoop.reset` returns the first :class:`Observation`,
:meth:`~TrackingLoop.step` takes the stick deflection and returns the tick's values. The
motion platform sits outside (in-process model, or a process over zenoh); the driver hands
its reported state back with :meth:`~TrackingLoop.report_platform`. The loop knows nothing of
wall time, zenoh, pygame or files, so the fast clock, the real-time clock, Monte Carlo and
the tests all run this same code. Every array has a leading batch axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hoexp.plan import Condition, Plan
from hoexp.sim import forcing
from hoexp.sim.signals import TickSample
from hoexp.sim.vehicle import ControlledElement, Washout


class Observation(NamedTuple):
    """What can be perceived at tick k (arrays of shape (batch,); motion (batch, 3))."""

    k: int
    t: float
    e: np.ndarray
    """Displayed error, deg."""
    f_t: float
    """Target, deg (shown on the pursuit display only; common to the batch)."""
    x: np.ndarray
    """Output, deg (shown on the pursuit display only)."""
    x_dot: np.ndarray
    """Output rate, deg/s."""
    motion: np.ndarray
    """Platform state as last reported: yaw deg, rate deg/s, acc deg/s^2."""
    condition: Condition


class TrackingLoop:
    """One condition's tracking task for a batch of independent runs.

    Parameters
    ----------
    plan : Plan
        The experiment plan (timing, forcing functions, Kc, stick).
    condition : str
        Name of the condition in ``plan.conditions``.
    batch : int
        Number of runs stepped together.
    """

    def __init__(self, plan: Plan, condition: str, batch: int = 1):
        self.plan = plan
        self.condition_name = condition
        self.condition = plan.conditions[condition]
        self.batch = batch
        timing = plan.timing
        self.dt_s = timing.dt_s
        self.n_ticks = timing.n_ticks
        self.window = (timing.n_run_in, timing.n_run_in + timing.n_window)
        ticks = np.arange(self.n_ticks + 1)
        # Forcing functions are known in advance: tabulate them once per run.
        self._f_t = forcing.target(plan).sample(ticks)
        self._f_d = forcing.disturbance(plan).sample(ticks)
        self._f_d_input = forcing.disturbance_input(plan).sample(ticks)
        self.element = ControlledElement(plan.controlled_element.gain_kc, self.dt_s, batch)
        motion = self.condition.motion
        self.washout = Washout(motion.k_mf, motion.omega_mf_rad_s, self.dt_s, batch)
        self._stick = plan.stick
        self.reset()

    def reset(self) -> Observation:
        """Put the world at rest at tick 0 and return the first observation."""
        self.k = 0
        self.element.reset()
        self.washout.reset()
        self.platform_state = np.zeros((self.batch, 3))
        self.setpoint = np.zeros((self.batch, 3))
        """Motion setpoint of the last tick (yaw, rate, acc after the washout), shape (batch, 3)."""
        self.nonfinite_stick_ticks = 0
        self._last_stick = np.full(self.batch, np.nan)
        self._same_stick = np.zeros(self.batch, dtype=np.int64)
        self.longest_frozen_stick_ticks = 0
        """Longest run of ticks with an exactly repeated stick value (a frozen input device)."""
        return self.observe()

    @property
    def done(self) -> bool:
        return self.k >= self.n_ticks

    def observe(self) -> Observation:
        state = self.element.state
        x = state[:, 0].copy()
        f_t = self._f_t[self.k]
        return Observation(
            self.k, self.k * self.dt_s, f_t - x, f_t, x, state[:, 1].copy(), self.platform_state, self.condition
        )

    def report_platform(self, state) -> None:
        """Hand in the platform state the next observation will show (yaw, rate, acc)."""
        self.platform_state = np.array(state, float).reshape(self.batch, 3)  # a copy: observations keep theirs

    def stick_to_u(self, stick_deg) -> tuple[np.ndarray, np.ndarray]:
        """Dead zone and deflection limit of the stick, then u = gain * stick."""
        stick = np.asarray(stick_deg, float).reshape(self.batch)
        same = stick == self._last_stick
        self._same_stick = np.where(same, self._same_stick + 1, 0)
        if same.any():
            self.longest_frozen_stick_ticks = max(self.longest_frozen_stick_ticks, int(self._same_stick.max()))
        self._last_stick = stick
        if not np.isfinite(stick.sum()):  # a broken input must never reach the dynamics
            bad = ~np.isfinite(stick)
            self.nonfinite_stick_ticks += int(bad.sum())
            stick = np.where(bad, 0.0, stick)
        s = self._stick
        if s.dead_zone_deg > 0:
            stick = np.sign(stick) * np.maximum(np.abs(stick) - s.dead_zone_deg, 0.0)
        if np.abs(stick).max() > s.limit_deg:
            stick = np.minimum(np.maximum(stick, -s.limit_deg), s.limit_deg)
        return stick, s.gain * stick

    def step(self, stick_deg) -> TickSample:
        """Advance one tick with the stick deflection of tick k (deg, shape (batch,)).

        Returns the tick's values as a :class:`TickSample`: per-run fields are arrays of
        shape (batch,), fields common to the batch (k, t, in_window, f_t, f_d, f_d_input)
        are scalars; the timing fields are zero (the clock fills them).
        """
        k = self.k
        stick, u = self.stick_to_u(stick_deg)
        d_in = self._f_d_input[k]
        v = u + d_in
        state = self.element.state
        x, x_dot = state[:, 0].copy(), state[:, 1].copy()
        setpoint = self.washout.step(self.element.gain_kc * v)
        self.setpoint = setpoint
        self.element.step(v)
        f_t = self._f_t[k]
        p = self.platform_state
        sample = TickSample(
            k,
            k * self.dt_s,
            self.window[0] <= k < self.window[1],
            f_t,
            self._f_d[k],
            d_in,
            f_t - x,
            x,
            x_dot,
            stick,
            u,
            setpoint[:, 0],
            setpoint[:, 1],
            setpoint[:, 2],
            p[:, 0],
            p[:, 1],
            p[:, 2],
            0.0,
            0.0,
        )
        self.k = k + 1
        return sample
