"""Stick sources for the real-time station: a pygame joystick, or keyboard/mouse without hardware.

Both implement the :class:`hoexp.inputs.StickSource` interface of the simulated pilot
(``reset(seed)``, ``act(obs) -> array of shape (1,)``, deg) and return the deflection
**before** the plan's stick gain, dead zone and limit, which the tick applies
(:meth:`hoexp.tick.TrackingLoop.stick_to_u`). Positive deflection is to the right.

A :class:`JoystickStick` pumps pygame's events on every tick. A removed device, or a
non-finite axis value, ends the run with :class:`hoexp.clock.StopRun` (recorded as invalid).
SDL delivers joystick input only to a focused window unless
``SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS=1``; this module sets it (if unset) before SDL
starts its joystick subsystem, so an operator clicking the console does not freeze the stick.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")

import pygame  # noqa: E402

from hoexp.errors import HoexpError  # noqa: E402
from hoexp.sim.clock import StopRun  # noqa: E402

JOYSTICK_EVENTS = (
    pygame.JOYAXISMOTION,
    pygame.JOYBALLMOTION,
    pygame.JOYHATMOTION,
    pygame.JOYBUTTONDOWN,
    pygame.JOYBUTTONUP,
    pygame.JOYDEVICEADDED,
    pygame.JOYDEVICEREMOVED,
)
"""Drained every tick: nobody else reads them, and a full SDL queue would drop JOYDEVICEREMOVED."""


def _init_pygame() -> None:
    """Events need the video subsystem (no window is opened) and the joystick subsystem."""
    if not pygame.display.get_init():
        pygame.display.init()
    if not pygame.joystick.get_init():
        pygame.joystick.init()


def list_joysticks(joystick_factory: Callable | None = None, count: int | None = None) -> list[dict]:
    """The joysticks SDL sees: ``[{index, name, guid, axes}, ...]``.

    `joystick_factory` (default ``pygame.joystick.Joystick``) and `count` (default
    ``pygame.joystick.get_count()``) exist for tests without hardware.
    """
    _init_pygame()
    factory = joystick_factory or pygame.joystick.Joystick
    n = pygame.joystick.get_count() if count is None else count
    found = []
    for i in range(n):
        joy = factory(i)
        found.append(dict(index=i, name=joy.get_name(), guid=joy.get_guid(), axes=joy.get_numaxes()))
    return found


def normalise(raw: float, calibration=None, dead_zone: float = 0.0, invert: bool = False) -> float:
    """Raw axis value to a deflection in [-1, 1].

    Parameters
    ----------
    raw : float
        Axis value as SDL reports it (nominally [-1, 1]).
    calibration : (min_raw, center_raw, max_raw), optional
        Piecewise linear: min -> -1, center -> 0, max -> +1; clipped outside. None: raw as is.
    dead_zone : float
        Fraction of full deflection around the centre read as 0; the rest is rescaled so the
        mapping stays continuous and still reaches +-1.
    invert : bool
        Flip the sign (axes whose positive direction is to the left).
    """
    if calibration is None:
        n = raw
    else:
        lo, centre, hi = calibration
        n = (raw - centre) / (hi - centre) if raw >= centre else (raw - centre) / (centre - lo)
    n = min(max(n, -1.0), 1.0)
    if dead_zone > 0.0:
        n = math.copysign(max(abs(n) - dead_zone, 0.0) / (1.0 - dead_zone), n)
    return -n if invert else n


class JoystickStick:
    """One axis of a pygame joystick as the stick source.

    Parameters
    ----------
    device_index : int
        SDL device index (see :func:`list_joysticks`).
    axis : int
        Axis number; the paper used the sidestick's roll axis for yaw.
    invert : bool
        Flip the sign so that a right deflection is positive.
    dead_zone : float
        Hardware dead zone as a fraction of full deflection, in [0, 1) (the plan's
        ``stick.dead_zone_deg`` is applied later by the tick, in deg).
    calibration : (min_raw, center_raw, max_raw), optional
        Raw readings at full left, centre and full right (see ``python -m hoexp.stick``).
    limit_deg : float
        Deflection at full travel, deg (the plan's ``stick.limit_deg``).
    frozen_after_s : float
        The axis counts as :attr:`frozen` when its raw value has not changed for this long
        (run time) while the target moved.
    stop_when_frozen : bool
        Raise :class:`~hoexp.clock.StopRun` when frozen (default: only flag it).
    joystick_factory : callable, optional
        ``index -> joystick`` (default ``pygame.joystick.Joystick``); tests pass a fake.
    pump_events : bool
        Drain the joystick events from pygame's queue in :meth:`act`. Set False if the
        application runs its own event loop; it must then hand them to :meth:`handle_event`.
    """

    def __init__(
        self,
        device_index: int = 0,
        axis: int = 0,
        invert: bool = False,
        dead_zone: float = 0.0,
        calibration=None,
        limit_deg: float = 15.0,
        *,
        frozen_after_s: float = 5.0,
        stop_when_frozen: bool = False,
        joystick_factory: Callable | None = None,
        pump_events: bool = True,
    ):
        if not 0.0 <= dead_zone < 1.0:
            raise HoexpError(f"joystick dead_zone must be in [0, 1) (a fraction of full deflection), got {dead_zone}")
        if calibration is not None:
            calibration = tuple(float(v) for v in calibration)
            if len(calibration) != 3 or not calibration[0] < calibration[1] < calibration[2]:
                raise HoexpError(
                    f"joystick calibration must be (min_raw, center_raw, max_raw) with "
                    f"min < center < max, got {calibration}"
                )
        if not limit_deg > 0:
            raise HoexpError(f"joystick limit_deg must be > 0, got {limit_deg}")
        self.device_index, self.axis, self.invert = device_index, axis, invert
        self.dead_zone, self.calibration, self.limit_deg = dead_zone, calibration, float(limit_deg)
        self.frozen_after_s, self.stop_when_frozen = frozen_after_s, stop_when_frozen
        self.pump_events = pump_events
        self._factory = joystick_factory or pygame.joystick.Joystick
        _init_pygame()
        self.joystick, self.connected, self.instance_id, self.name, self.guid = None, False, None, "", ""
        self._open()
        if self.joystick is None:
            found = list_joysticks(joystick_factory) if joystick_factory is None else []
            raise HoexpError(
                f"no joystick at device index {device_index}; found: "
                f"{[(j['index'], j['name']) for j in found] or 'none'}"
            )
        n_axes = self.joystick.get_numaxes()
        if not 0 <= axis < n_axes:
            raise HoexpError(f"joystick {self.name!r} has {n_axes} axes (0..{n_axes - 1}); axis {axis} does not exist")
        self.reset()

    @classmethod
    def from_plan(cls, plan, **kwargs) -> JoystickStick:
        """A joystick whose full travel is the plan's stick limit."""
        return cls(limit_deg=plan.stick.limit_deg, **kwargs)

    def _open(self) -> None:
        """Open the device at `device_index`; on a reconnect only the same device (GUID) counts."""
        try:
            joy = self._factory(self.device_index)
        except (pygame.error, IndexError):
            return
        if self.joystick is not None and joy.get_guid() != self.guid:
            return
        self.joystick, self.instance_id = joy, joy.get_instance_id()
        self.name, self.guid = joy.get_name(), joy.get_guid()
        self.connected = True

    def reset(self, seed: int | None = None) -> None:
        """Start a run: reconnect a device plugged back in since the last run, clear the flags."""
        if not self.connected:
            self._open()
        self.frozen = False
        self.raw = float("nan")
        self._last_raw = None
        self._t_changed = 0.0
        self._f_t_changed = 0.0
        self._target_moved = False

    def handle_event(self, event) -> None:
        """React to a joystick event (called by :meth:`act`, or by the application's loop)."""
        if event.type == pygame.JOYDEVICEREMOVED and event.instance_id == self.instance_id:
            self.connected = False

    def act(self, obs) -> np.ndarray:
        """Deflection of this tick, deg, shape (1,)."""
        if self.pump_events:
            for event in pygame.event.get(JOYSTICK_EVENTS):
                self.handle_event(event)
        if not self.connected:
            raise StopRun(f"joystick disconnected: {self.name!r} (instance {self.instance_id})")
        try:
            raw = float(self.joystick.get_axis(self.axis))
        except pygame.error as err:
            self.connected = False
            raise StopRun(f"joystick disconnected: {self.name!r} ({err})") from err
        if not math.isfinite(raw):
            raise StopRun(f"joystick {self.name!r} axis {self.axis} reads {raw}")
        self.raw = raw
        self._watch_frozen(raw, obs)
        n = normalise(raw, self.calibration, self.dead_zone, self.invert)
        return np.array([n * self.limit_deg])

    def _watch_frozen(self, raw: float, obs) -> None:
        t, f_t = float(obs.t), float(obs.f_t)
        if raw != self._last_raw:
            self._last_raw, self._t_changed, self._f_t_changed = raw, t, f_t
            self._target_moved = False
            self.frozen = False
            return
        self._target_moved = self._target_moved or f_t != self._f_t_changed
        if self._target_moved and t - self._t_changed > self.frozen_after_s:
            self.frozen = True
            if self.stop_when_frozen:
                raise StopRun(
                    f"joystick {self.name!r} axis {self.axis} frozen at {raw} for "
                    f"{t - self._t_changed:.1f} s while the target moved"
                )


class KeyboardMouseStick:
    """Keyboard or mouse as the stick, for trying the station without hardware.

    Parameters
    ----------
    mode : {'mouse', 'keys'}
        mouse: the pointer's x position across the window maps linearly to +-limit_deg
        (centre = 0). keys: holding the right/left arrow ramps the deflection at `rate_deg_s`;
        with neither (or both) held it springs back to 0.
    limit_deg : float
        Full deflection, deg.
    rate_deg_s : float
        Ramp rate of the arrow keys, deg/s (run time, so the fast clock ramps alike).
    width_px : int, optional
        Window width for the mouse mapping (default: the current window's width, else 800).
    pump_events : bool
        Read pygame's queue in :meth:`act`. Key events other than the arrows are put back
        for the application. Set False to forward events via :meth:`handle_event` instead.
    """

    _EVENTS = (pygame.KEYDOWN, pygame.KEYUP, pygame.MOUSEMOTION)

    def __init__(
        self,
        mode: str = "mouse",
        limit_deg: float = 15.0,
        rate_deg_s: float = 40.0,
        width_px: int | None = None,
        *,
        pump_events: bool = True,
    ):
        if mode not in ("mouse", "keys"):
            raise HoexpError(f"keyboard/mouse stick mode must be 'mouse' or 'keys', got {mode!r}")
        self.mode, self.limit_deg, self.rate_deg_s = mode, float(limit_deg), float(rate_deg_s)
        self.width_px, self.pump_events = width_px, pump_events
        _init_pygame()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.deflection_deg = 0.0
        self._left = self._right = False
        self._mouse_x = None
        self._t_last = None

    def _width(self) -> int:
        if self.width_px is not None:
            return self.width_px
        surface = pygame.display.get_surface()
        return surface.get_width() if surface is not None else 800

    def handle_event(self, event) -> bool:
        """Use an input event; True if it was one of the stick's (arrows, mouse motion)."""
        if event.type == pygame.MOUSEMOTION:
            self._mouse_x = event.pos[0]
            return True
        if event.type in (pygame.KEYDOWN, pygame.KEYUP) and event.key in (pygame.K_LEFT, pygame.K_RIGHT):
            held = event.type == pygame.KEYDOWN
            if event.key == pygame.K_LEFT:
                self._left = held
            else:
                self._right = held
            return True
        return False

    def act(self, obs) -> np.ndarray:
        """Deflection of this tick, deg, shape (1,)."""
        if self.pump_events:
            for event in pygame.event.get(self._EVENTS):
                if not self.handle_event(event) and event.type != pygame.MOUSEMOTION:
                    pygame.event.post(event)  # not ours: leave it for the application
        t = float(obs.t)
        dt = 0.0 if self._t_last is None else max(t - self._t_last, 0.0)
        self._t_last = t
        lim = self.limit_deg
        if self.mode == "mouse":
            if self._mouse_x is not None:
                w = max(self._width() - 1, 1)
                self.deflection_deg = min(max((2.0 * self._mouse_x / w - 1.0) * lim, -lim), lim)
        elif self._right != self._left:
            step = self.rate_deg_s * dt * (1.0 if self._right else -1.0)
            self.deflection_deg = min(max(self.deflection_deg + step, -lim), lim)
        else:
            self.deflection_deg = 0.0
        return np.array([self.deflection_deg])


def calibration_from_samples(sweep, rest, min_travel: float = 0.25) -> tuple[float, float, float]:
    """(min_raw, center_raw, max_raw) from raw readings while sweeping the stick to both stops
    (`sweep`) and while it rests released at the centre (`rest`, median taken). Each side
    must span at least `min_travel` raw units (a sweep that missed a stop is refused)."""
    sweep, rest = np.asarray(sweep, float), np.asarray(rest, float)
    sweep, rest = sweep[np.isfinite(sweep)], rest[np.isfinite(rest)]
    if sweep.size == 0 or rest.size == 0:
        raise HoexpError("calibration needs finite readings of both the sweep and the rest position")
    lo, centre, hi = float(sweep.min()), float(np.median(rest)), float(sweep.max())
    if not (centre - lo >= min_travel and hi - centre >= min_travel):
        raise HoexpError(f"calibration readings min {lo}, center {centre}, max {hi}: move the stick to both stops")
    return lo, centre, hi


def _sample_axis(joy, axis: int, seconds: float, rate_hz: float = 100.0) -> list[float]:
    import time

    values, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        pygame.event.pump()
        values.append(joy.get_axis(axis))
        time.sleep(1.0 / rate_hz)
    return values


def main(argv=None) -> int:
    """``python -m hoexp.stick [--calibrate INDEX AXIS]``: list joysticks, or measure a calibration."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m hoexp.stick", description=main.__doc__)
    parser.add_argument("--calibrate", nargs=2, type=int, metavar=("INDEX", "AXIS"))
    parser.add_argument("--seconds", type=float, default=5.0, help="duration of the sweep (default 5 s)")
    args = parser.parse_args(argv)
    found = list_joysticks()
    for j in found:
        print(f"{j['index']}: {j['name']}  guid {j['guid']}  axes {j['axes']}")
    if not found:
        print("no joysticks found")
    if args.calibrate is None:
        return 0 if found else 1
    index, axis = args.calibrate
    joy = pygame.joystick.Joystick(index)
    print(f"move axis {axis} of {joy.get_name()!r} to both stops, repeatedly, for {args.seconds:g} s ...")
    sweep = _sample_axis(joy, axis, args.seconds)
    print("release the stick and leave it at rest for 2 s ...")
    rest = _sample_axis(joy, axis, 2.0)
    print(f"calibration = {calibration_from_samples(sweep, rest)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
