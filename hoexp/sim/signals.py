"""The per-tick sample: what one tick of the tracking loop produces and what is recorded.

One :class:`TickSample` is written per tick (100 Hz) to the run's MCAP file, streamed live and
replayed. The field order of :data:`TICK_FIELDS` is the single source of truth for the per-tick
channel schema (``hoexp.TickSample`` protobuf message) and for ``read_run(...).signals``;
:data:`SIGNALS` is the one table of their units, labels and plot colours (recordings, replay,
exports and figures read it).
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


class Signal(NamedTuple):
    """Unit, label and plot colour of one tick field."""

    unit: str
    """SI-style unit string ("deg", "deg/s", "deg/s^2", "s"; "1" for counts, "bool" for flags)."""
    label: str
    """Short description in the paper's terms, without the unit."""
    colour: tuple[int, int, int] | None
    """RGB colour of its series in plots and replay (None: not plotted)."""

    @property
    def name_with_unit(self) -> str:
        """``"label, unit"`` (the label alone for counts and flags)."""
        return self.label if self.unit in ("1", "bool") else f"{self.label}, {self.unit}"


_YELLOW, _ORANGE, _RED, _GREEN = (255, 220, 0), (255, 140, 0), (235, 70, 70), (0, 200, 0)
_SETPOINT, _PLATFORM, _BLUE = (255, 90, 200), (0, 200, 235), (60, 140, 255)

SIGNALS: dict[str, Signal] = {
    "k": Signal("1", "tick index", None),
    "t": Signal("s", "run time", None),
    "in_window": Signal("bool", "in measurement window (0/1)", (160, 160, 160)),
    "f_t": Signal("deg", "target f_t", _YELLOW),
    "f_d": Signal("deg", "disturbance f_d (effect on x)", _ORANGE),
    "f_d_input": Signal("deg", "disturbance at Hc input", (200, 110, 40)),
    "e": Signal("deg", "error e", _RED),
    "x": Signal("deg", "output x (yaw)", _GREEN),
    "x_dot": Signal("deg/s", "yaw rate", (0, 170, 130)),
    "stick": Signal("deg", "stick", (160, 160, 255)),
    "u": Signal("deg", "control u", _BLUE),
    "setpoint_yaw": Signal("deg", "setpoint yaw", _SETPOINT),
    "setpoint_rate": Signal("deg/s", "setpoint rate", _SETPOINT),
    "setpoint_acc": Signal("deg/s^2", "setpoint acc", _SETPOINT),
    "platform_yaw": Signal("deg", "platform yaw", _PLATFORM),
    "platform_rate": Signal("deg/s", "platform rate", _PLATFORM),
    "platform_acc": Signal("deg/s^2", "platform acc", _PLATFORM),
    "tick_lateness": Signal("s", "tick lateness", _RED),
    "tick_compute": Signal("s", "tick compute time", _BLUE),
}
"""Every tick field, in :data:`TICK_FIELDS` order, with its unit, label and colour."""

if tuple(SIGNALS) != TICK_FIELDS:  # pragma: no cover  (a new field needs its row)
    raise RuntimeError("hoexp.sim.signals.SIGNALS must list every TickSample field in order")
