"""Stick inputs: joystick mapping with a fake device (the one mock: no hardware in CI), real
pygame events for hot-plug and the keyboard/mouse fallback (SDL dummy driver)."""

import numpy as np
import pygame
import pytest

from hoexp.errors import HoexpError
from hoexp.sim.clock import StopRun
from hoexp.sim.tick import TrackingLoop
from hoexp.station.stick import JoystickStick, KeyboardMouseStick, calibration_from_samples, list_joysticks, normalise


class FakeJoystick:
    """The subset of ``pygame.joystick.Joystick`` that hoexp.stick uses."""

    def __init__(self, instance_id=7, name="Fake Sidestick", guid="03000000fake0000", axes=3):
        self.instance_id, self.name, self.guid, self.axes = instance_id, name, guid, axes
        self.values = [0.0] * axes

    def get_axis(self, i):
        return self.values[i]

    def get_instance_id(self):
        return self.instance_id

    def get_name(self):
        return self.name

    def get_guid(self):
        return self.guid

    def get_numaxes(self):
        return self.axes


class Obs:
    """The two observation fields the sticks read (run time and target)."""

    def __init__(self, t=0.0, f_t=0.0):
        self.t, self.f_t = t, f_t


@pytest.fixture(autouse=True)
def empty_queue():
    pygame.display.init()
    pygame.event.clear()
    yield
    pygame.event.clear()


def make(fake=None, **kw):
    fake = fake or FakeJoystick()
    return JoystickStick(joystick_factory=lambda index: fake, **kw), fake


def deflection(stick, fake, raw, axis=0, t=0.0):
    fake.values[axis] = raw
    out = stick.act(Obs(t))
    assert out.shape == (1,) and out.dtype == float
    return out[0]


def test_raw_axis_maps_to_the_limit():
    stick, fake = make(limit_deg=15.0)
    assert [deflection(stick, fake, r) for r in (-1.0, -0.5, 0.0, 0.5, 1.0)] == [-15.0, -7.5, 0.0, 7.5, 15.0]
    assert deflection(stick, fake, 1.3) == 15.0  # beyond the nominal range: clipped


def test_axis_and_invert():
    fake = FakeJoystick()
    fake.values = [0.9, -0.2, 0.4]
    stick, _ = make(fake, axis=1, invert=True, limit_deg=10.0)
    assert stick.act(Obs())[0] == pytest.approx(2.0)
    with pytest.raises(HoexpError, match="axis 5"):
        make(axis=5)


def test_dead_zone_is_continuous_and_reaches_full_deflection():
    stick, fake = make(dead_zone=0.1, limit_deg=15.0)
    assert deflection(stick, fake, 0.05) == 0.0
    assert deflection(stick, fake, -0.1) == 0.0
    assert deflection(stick, fake, 0.55) == pytest.approx(7.5)
    assert deflection(stick, fake, -1.0) == -15.0
    with pytest.raises(HoexpError, match="dead_zone"):
        make(dead_zone=1.0)


def test_calibration_is_piecewise_linear_around_the_centre():
    stick, fake = make(calibration=(-0.8, 0.1, 0.9), limit_deg=15.0)
    assert deflection(stick, fake, 0.1) == pytest.approx(0.0)
    assert deflection(stick, fake, 0.9) == pytest.approx(15.0)
    assert deflection(stick, fake, -0.8) == pytest.approx(-15.0)
    assert deflection(stick, fake, 0.5) == pytest.approx(15.0 * 0.4 / 0.8)
    assert deflection(stick, fake, -0.35) == pytest.approx(-7.5)
    assert deflection(stick, fake, -1.0) == -15.0
    with pytest.raises(HoexpError, match="calibration"):
        make(calibration=(0.5, 0.0, 1.0))


def test_normalise_order_calibration_dead_zone_invert():
    assert normalise(0.55, (-1.0, 0.1, 1.0), dead_zone=0.5, invert=True) == pytest.approx(0.0)
    assert normalise(1.0, (-1.0, 0.1, 1.0), dead_zone=0.5, invert=True) == pytest.approx(-1.0)


def test_plan_limit_and_the_tick_apply_gain(smoke_plan):
    fake = FakeJoystick()
    stick = JoystickStick.from_plan(smoke_plan, joystick_factory=lambda i: fake)
    assert stick.limit_deg == smoke_plan.stick.limit_deg
    loop = TrackingLoop(smoke_plan, next(iter(smoke_plan.conditions)))
    obs = loop.reset()
    fake.values[0] = 0.5
    sample = loop.step(stick.act(obs))
    assert sample.stick[0] == pytest.approx(0.5 * smoke_plan.stick.limit_deg)
    assert sample.u[0] == pytest.approx(smoke_plan.stick.gain * sample.stick[0])


def test_disconnect_event_stops_the_run():
    stick, fake = make()
    pygame.event.post(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=fake.instance_id + 1))
    deflection(stick, fake, 0.2)  # another device went away: carry on
    assert stick.connected
    pygame.event.post(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=fake.instance_id))
    with pytest.raises(StopRun, match="joystick disconnected"):
        stick.act(Obs(0.01))
    with pytest.raises(StopRun):
        stick.act(Obs(0.02))


def test_reconnect_between_runs_needs_the_same_device():
    devices = {0: FakeJoystick(instance_id=3)}
    stick = JoystickStick(joystick_factory=lambda i: devices[i])
    stick.handle_event(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=3))
    devices[0] = FakeJoystick(instance_id=4, guid="another-device")
    stick.reset()
    assert not stick.connected
    devices[0] = FakeJoystick(instance_id=5)  # the same stick plugged back in: new instance id
    stick.reset()
    assert stick.connected and stick.instance_id == 5
    assert stick.act(Obs())[0] == 0.0


def test_joystick_events_are_drained_but_others_left_alone():
    stick, fake = make()
    for _ in range(50):
        pygame.event.post(pygame.event.Event(pygame.JOYAXISMOTION, instance_id=fake.instance_id, axis=0, value=0.1))
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
    stick.act(Obs())
    left = pygame.event.get()
    assert [e.type for e in left] == [pygame.KEYDOWN]


@pytest.mark.parametrize("raw", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_raw_value_stops_the_run(raw):
    stick, fake = make()
    fake.values[0] = raw
    with pytest.raises(StopRun, match="axis 0 reads"):
        stick.act(Obs())


def run_constant(stick, fake, seconds, target_moves=True, raw=0.3, dt=0.01, t0=0.0):
    fake.values[0] = raw
    for k in range(round(seconds / dt)):
        t = t0 + k * dt
        stick.act(Obs(t, np.sin(t) if target_moves else 0.0))


def test_frozen_axis_is_flagged():
    stick, fake = make(frozen_after_s=1.0)
    run_constant(stick, fake, 0.9)
    assert not stick.frozen
    run_constant(stick, fake, 0.5, t0=0.9)
    assert stick.frozen
    run_constant(stick, fake, 0.05, raw=0.31, t0=1.4)  # moved again
    assert not stick.frozen


def test_frozen_needs_a_moving_target_and_may_stop_the_run():
    stick, fake = make(frozen_after_s=1.0, stop_when_frozen=True)
    run_constant(stick, fake, 3.0, target_moves=False)  # stick at rest while nothing moves: fine
    assert not stick.frozen
    stick.reset()
    with pytest.raises(StopRun, match="frozen"):
        run_constant(stick, fake, 3.0)


def test_list_joysticks():
    fakes = [FakeJoystick(instance_id=i, name=f"stick {i}", axes=2 + i) for i in range(2)]
    found = list_joysticks(joystick_factory=lambda i: fakes[i], count=2)
    assert found == [
        dict(index=0, name="stick 0", guid=fakes[0].guid, axes=2),
        dict(index=1, name="stick 1", guid=fakes[1].guid, axes=3),
    ]
    assert isinstance(list_joysticks(), list)  # the real SDL list (empty in CI)


def test_missing_device_is_a_user_error():
    def none(index):
        raise pygame.error("Invalid joystick device number")

    with pytest.raises(HoexpError, match="no joystick at device index 2"):
        JoystickStick(device_index=2, joystick_factory=none)


def test_calibration_from_samples():
    sweep = np.concatenate([np.linspace(-0.9, 0.95, 100), [np.nan]])
    assert calibration_from_samples(sweep, [0.02, 0.03, 0.04]) == pytest.approx((-0.9, 0.03, 0.95))
    with pytest.raises(HoexpError, match="both stops"):
        calibration_from_samples([0.0, 0.1], [0.05])


def key(kind, k):
    pygame.event.post(pygame.event.Event(kind, key=k, mod=0, unicode="", scancode=0))


def test_keys_ramp_at_rate_and_spring_back():
    stick = KeyboardMouseStick("keys", limit_deg=15.0, rate_deg_s=40.0)
    assert stick.act(Obs(0.0))[0] == 0.0
    key(pygame.KEYDOWN, pygame.K_RIGHT)
    values = [stick.act(Obs(0.01 * k))[0] for k in range(1, 11)]
    assert values == pytest.approx([0.4 * k for k in range(1, 11)])
    for k in range(11, 100):
        v = stick.act(Obs(0.01 * k))[0]
    assert v == 15.0  # limited
    key(pygame.KEYUP, pygame.K_RIGHT)
    assert stick.act(Obs(1.0))[0] == 0.0  # springs back when released
    key(pygame.KEYDOWN, pygame.K_LEFT)
    stick.act(Obs(1.01))
    assert stick.act(Obs(1.02))[0] == pytest.approx(-0.8)
    key(pygame.KEYDOWN, pygame.K_RIGHT)  # both held: centred
    assert stick.act(Obs(1.03))[0] == 0.0


def test_keys_leave_other_keys_for_the_application():
    stick = KeyboardMouseStick("keys")
    key(pygame.KEYDOWN, pygame.K_ESCAPE)
    key(pygame.KEYDOWN, pygame.K_RIGHT)
    stick.act(Obs(0.0))
    stick.act(Obs(0.01))
    left = pygame.event.get()
    assert [(e.type, e.key) for e in left] == [(pygame.KEYDOWN, pygame.K_ESCAPE)]
    assert stick.deflection_deg > 0


@pytest.mark.parametrize("x,expected", [(0, -15.0), (399.5, 0.0), (799, 15.0), (599.25, 7.5)])
def test_mouse_x_across_the_window_maps_to_the_limit(x, expected):
    stick = KeyboardMouseStick("mouse", limit_deg=15.0, width_px=800)
    assert stick.act(Obs())[0] == 0.0  # no motion yet
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(x, 300), rel=(0, 0), buttons=(0, 0, 0)))
    assert stick.act(Obs(0.01))[0] == pytest.approx(expected)
    assert stick.act(Obs(0.02))[0] == pytest.approx(expected)  # held until the mouse moves


def test_mouse_uses_the_window_width():
    surface = pygame.display.set_mode((400, 300))
    assert surface.get_width() == 400
    stick = KeyboardMouseStick("mouse", limit_deg=10.0)
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(399, 10), rel=(0, 0), buttons=(0, 0, 0)))
    assert stick.act(Obs())[0] == pytest.approx(10.0)
    with pytest.raises(HoexpError, match="mode"):
        KeyboardMouseStick("gamepad")
