"""The per-tick sample: what one tick of the tracking loop produces and what is recorded.

One :class:`TickSample` is written per tick (100 Hz) to the run's MCAP file, streamed live and
replayed. The field order of :data:`TICK_FIELDS` is the single source of truth for the per-tick
channel schema (``hoexp.TickSample`` protobuf message) and for ``read_run(...).signals``.
"""

from __future__ import annotations

from typing import NamedTuple


class TickSample(NamedTuple):
    """Values of one tick k at run time ``t = k / tick_rate_hz``.

    Angles are in degrees, rates in deg/s, accelerations in deg/s^2, times in seconds.
    Signal names follow the paper (Figs. 1a and 2a).
    """

    k: int
    """Tick index from the start of the run (run-in included)."""
    t: float
    """Run time, s (0 at the start of the run-in)."""
    in_window: bool
    """True for the samples of the measurement window (after the run-in)."""
    f_t: float
    """Target forcing function f_t, deg."""
    f_d: float
    """Disturbance forcing function f_d as its effect on the yaw output x, deg."""
    f_d_input: float
    """Disturbance as injected at the controlled-element input (pre-shaped by 1/Hc), deg."""
    e: float
    """Tracking error e = f_t - x as displayed, deg."""
    x: float
    """Controlled-element output (yaw attitude psi), deg."""
    x_dot: float
    """Yaw rate, deg/s."""
    stick: float
    """Stick deflection delta, deg (after dead zone and the +-limit)."""
    u: float
    """Operator control signal u entering Hc (stick gain times stick), deg."""
    setpoint_yaw: float
    """Motion setpoint after the washout filter: yaw angle, deg."""
    setpoint_rate: float
    """Motion setpoint: yaw rate, deg/s."""
    setpoint_acc: float
    """Motion setpoint: yaw acceleration, deg/s^2."""
    platform_yaw: float
    """Platform state as reported (after its delay): yaw angle, deg."""
    platform_rate: float
    """Platform state: yaw rate, deg/s."""
    platform_acc: float
    """Platform state: yaw acceleration, deg/s^2."""
    tick_lateness: float
    """How late the tick started against its deadline, s (0 for the fast clock)."""
    tick_compute: float
    """Wall time the tick took to compute, s."""


TICK_FIELDS: tuple[str, ...] = TickSample._fields
