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
from hoexp.sim.kernels import C_FROZEN, C_NONFINITE, ROW_NEXT, ROW_SETPOINT, WORLD_ROWS, world_step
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


_TABLES: dict[tuple, tuple] = {}


def _tables(plan: Plan) -> tuple:
    """f_t, f_d, f_d,input at ticks 0..n (read-only arrays), (t_k, in window) and the forcing values
    per tick (tuples of floats): what a run tabulates at its start, kept for the plan's timing,
    forcing and Kc (the few last ones)."""
    key = (
        plan.timing.model_dump_json(),
        plan.forcing.model_dump_json(),
        float(plan.controlled_element.gain_kc).hex(),
    )
    tables = _TABLES.get(key)
    if tables is None:
        timing = plan.timing
        window = (timing.n_run_in, timing.n_run_in + timing.n_window)
        ticks = np.arange(timing.n_ticks + 1)
        f_t = forcing.target(plan).sample(ticks)
        f_d = forcing.disturbance(plan).sample(ticks)
        f_d_input = forcing.disturbance_input(plan).sample(ticks)
        for values in (f_t, f_d, f_d_input):
            values.setflags(write=False)
        scalars = tuple((k * timing.dt_s, window[0] <= k < window[1]) for k in range(timing.n_ticks + 1))
        per_tick = tuple(zip(f_t.tolist(), f_d.tolist(), f_d_input.tolist()))
        tables = (f_t, f_d, f_d_input, scalars, per_tick)
        while len(_TABLES) >= 4:
            _TABLES.pop(next(iter(_TABLES)))
        _TABLES[key] = tables
    return tables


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
    scalar : bool
        Samples carry Python floats instead of arrays of shape (1,) (``batch`` must be 1): what a
        recording takes, made once by the tick instead of unpacked again by the sink.
    """

    def __init__(self, plan: Plan, condition: str, batch: int = 1, *, scalar: bool = False):
        if scalar and batch != 1:
            raise ValueError(f"scalar samples need a batch of 1, not {batch}")
        self.scalar = scalar
        self.plan = plan
        self.condition_name = condition
        self.condition = plan.conditions[condition]
        self.batch = batch
        timing = plan.timing
        self.dt_s = timing.dt_s
        self.n_ticks = timing.n_ticks
        self.window = (timing.n_run_in, timing.n_run_in + timing.n_window)
        # Forcing functions are known in advance: tabulated once per plan (the same in every run).
        tables = _tables(plan)
        self._f_t, self._f_d, self._f_d_input, self._scalars, self._forcing = tables
        # The kernel's copy, with one padding tick (the observation after the last tick reads it).
        self._tables = np.zeros((3, self.n_ticks + 2))
        self._tables[:, :-1] = self._f_t, self._f_d, self._f_d_input
        self.element = ControlledElement(plan.controlled_element.gain_kc, self.dt_s, batch)
        motion = self.condition.motion
        self.washout = Washout(motion.k_mf, motion.omega_mf_rad_s, self.dt_s, batch)
        self._stick = plan.stick
        s = plan.stick
        self._par = np.array([s.dead_zone_deg, s.limit_deg, s.gain, self.element.gain_kc], float)
        self.reset()

    def reset(self) -> Observation:
        """Put the world at rest at tick 0 and return the first observation."""
        self.k = 0
        self.element.reset()
        self.washout.reset()
        b = self.batch
        self.platform_state = np.zeros((b, 3))
        self._reported = None
        self.setpoint = np.zeros((b, 3))
        """Motion setpoint of the last tick (yaw, rate, acc after the washout), shape (batch, 3)."""
        self._count = np.zeros(2, dtype=np.int64)
        self._last_stick = np.full(b, np.nan)
        self._same_stick = np.zeros(b, dtype=np.int64)
        self._next = np.zeros((3, b))  # e, x, x_dot of the next observation
        self._next[0] = self._f_t[0] - self.element.state[:, 0]
        self._kernel_args = self.kernel_args()
        return self.observe()

    @property
    def nonfinite_stick_ticks(self) -> int:
        """Stick values that were not finite (replaced by 0), counted over the batch."""
        return int(self._count[C_NONFINITE])

    @property
    def longest_frozen_stick_ticks(self) -> int:
        """Longest run of ticks with an exactly repeated stick value (a frozen input device)."""
        return int(self._count[C_FROZEN])

    @property
    def done(self) -> bool:
        return self.k >= self.n_ticks

    def observe(self) -> Observation:
        """What can be perceived at tick k (the state after the last :meth:`step` or :meth:`reset`)."""
        k = self.k
        e, x, x_dot = self._next
        return Observation(k, k * self.dt_s, e, self._forcing[k][0], x, x_dot, self.platform_state, self.condition)

    def report_platform(self, state) -> None:
        """Hand in the platform state the next observation will show (yaw, rate, acc).

        The loop keeps a copy (observations keep theirs); handing in the array reported last
        again is a no-op (a port's reported state is a new array whenever it changes).
        """
        if state is not self._reported:
            self._reported = state
            self.platform_state = np.array(state, float).reshape(self.batch, 3)

    def stick_to_u(self, stick_deg) -> tuple[np.ndarray, np.ndarray]:
        """Dead zone and deflection limit of the stick, then u = gain * stick (no state changes).

        :meth:`step` does the same in its kernel (and counts frozen and non-finite values).
        """
        stick = np.asarray(stick_deg, float).reshape(self.batch)
        stick = np.where(np.isfinite(stick), stick, 0.0)
        s = self._stick
        if s.dead_zone_deg > 0:
            stick = np.sign(stick) * np.maximum(np.abs(stick) - s.dead_zone_deg, 0.0)
        if np.abs(stick).max() > s.limit_deg:
            stick = np.minimum(np.maximum(stick, -s.limit_deg), s.limit_deg)
        return stick, s.gain * stick

    def step(self, stick_deg) -> TickSample:
        """Advance one tick with the stick deflection of tick k (deg, shape (batch,)).

        Returns the tick's values as a :class:`TickSample`: per-run fields are arrays of
        shape (batch,) (rows of one array made for this tick, never changed later; floats for a
        :attr:`scalar` loop), fields
        common to the batch (k, t, in_window, f_t, f_d, f_d_input) are scalars; the timing
        fields are zero (the clock fills them).
        """
        k = self.k
        if k > self.n_ticks:
            raise IndexError(f"tick {k} is past the run's last tick {self.n_ticks}")
        stick = np.asarray(stick_deg, float).reshape(self.batch)
        out = np.empty((WORLD_ROWS, self.batch))
        world_step(k, stick, *self._kernel_args, self.platform_state, out)
        self.setpoint = out[ROW_SETPOINT : ROW_SETPOINT + 3].T
        self._next = out[ROW_NEXT:]
        self.k = k + 1
        return _make(self.values(k, out) + (0.0, 0.0))

    def kernel_args(self) -> tuple:
        """The arrays :func:`~hoexp.sim.kernels.world_step` reads and updates in place (after the stick):
        parameters, forcing tables, counters, the stick's history, the washout's and element's blocks."""
        e, w = self.element, self.washout
        return (self._par, self._tables, self._count, self._last_stick, self._same_stick, w._xu, w._m, e._xu, e._m)

    def carried(self) -> np.ndarray:
        """What the next tick starts from, (batch, 6): e, x, x_dot of the next observation and the
        platform state it shows (a compiled whole tick carries these itself)."""
        return np.concatenate([np.asarray(self._next).T, self.platform_state], axis=1)

    def stepped_in(self, k: int, out: np.ndarray, reported: np.ndarray) -> None:
        """A compiled whole tick stepped tick `k` into `out` (the world's rows first); `reported`
        (batch, 3) is the platform's state for the next tick. The loop is then as after :meth:`step`
        and :meth:`report_platform`."""
        self.setpoint = out[ROW_SETPOINT : ROW_SETPOINT + 3].T
        self._next = out[ROW_NEXT : ROW_NEXT + 3]
        self._reported = reported
        self.platform_state = np.array(reported, float)
        self.k = k + 1

    def values(self, k: int, out: np.ndarray) -> tuple:
        """The :class:`TickSample` fields of tick `k` but the two timing ones, from the tick's `out`
        (floats for a :attr:`scalar` loop, else rows of `out`)."""
        t, in_window = self._scalars[k]
        f_t, f_d, d_in = self._forcing[k]
        if self.scalar:
            return (k, t, in_window, f_t, f_d, d_in, *out.ravel().tolist()[:ROW_NEXT])
        return (k, t, in_window, f_t, f_d, d_in, *out[:ROW_NEXT])

    def with_sent_setpoint(self, sample: TickSample, sent: np.ndarray) -> TickSample:
        """`sample` with the setpoint really sent (batch, 3) in place of the tick's (a link's ramp
        to neutral), in the sample's kind (floats for a :attr:`scalar` loop, else arrays)."""
        if self.scalar:
            yaw, rate, acc = sent.reshape(3).tolist()
            return sample._replace(setpoint_yaw=yaw, setpoint_rate=rate, setpoint_acc=acc)
        return sample._replace(setpoint_yaw=sent[:, 0], setpoint_rate=sent[:, 1], setpoint_acc=sent[:, 2])


_make = TickSample._make
