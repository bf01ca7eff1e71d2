"""Signals and dynamics against closed forms: forcing spectra, exact ZOH, washout, platform delay."""

import numpy as np
import pytest

from hoexp.plan import Platform
from hoexp.sim import forcing
from hoexp.sim.lti import FractionalDelay
from hoexp.sim.platform import PlatformModel
from hoexp.sim.vehicle import ControlledElement, Washout


def _window_spectrum(ms: forcing.Multisine, n0: int, n: int):
    x = ms.sample(np.arange(n0, n0 + n))
    return np.fft.rfft(x) * 2 / n


@pytest.mark.parametrize("which", ["target", "disturbance"])
def test_forcing_peaks_at_tabulated_bins_and_amplitudes(paper_plan, which):
    t = paper_plan.timing
    ms = getattr(forcing, which)(paper_plan)
    spec = _window_spectrum(ms, t.n_run_in, t.n_window)
    sines = getattr(paper_plan.forcing, which)
    bins = [s.n for s in sines]
    amps = np.array([s.amplitude_deg for s in sines])
    np.testing.assert_allclose(np.abs(spec[bins]), amps, rtol=1e-9)
    # Phase at the window start t0: A sin(w t0 + phi) -> complex coefficient angle phi + w t0 - pi/2.
    t0 = t.n_run_in * t.dt_s
    expected = np.array([s.phase_rad + s.n * t.omega_m_rad_s * t0 - np.pi / 2 for s in sines])
    np.testing.assert_allclose(np.angle(spec[bins] * np.exp(-1j * expected)), 0, atol=1e-9)
    others = np.delete(np.abs(spec), bins)
    assert others.max() < 1e-9 * amps.max()


def test_fade_in_envelope(paper_plan):
    ms = forcing.target(paper_plan)
    assert ms.sample(0) == 0.0
    env = ms.envelope(np.array([0.0, 1.0, 2.0, 5.0]))
    np.testing.assert_allclose(env, [0.0, 0.5, 1.0, 1.0])


def test_multisine_step_equals_sample(smoke_plan):
    ms = forcing.target(smoke_plan)
    stepped = [ms.step() for _ in range(50)]
    np.testing.assert_allclose(stepped, ms.sample(np.arange(50)), rtol=1e-14, atol=1e-15)


def test_double_integrator_exact_against_analytic():
    kc, dt = 10.0, 0.01
    rng = np.random.default_rng(1)
    v = rng.normal(size=400)
    ce = ControlledElement(kc, dt)
    xs = np.array([ce.step(vk)[0] for vk in v])
    # Analytic: within a tick the acceleration Kc v_k is constant.
    x, xd, ref = 0.0, 0.0, []
    for vk in v:
        ref.append((x, xd))
        a = kc * vk
        x, xd = x + xd * dt + a * dt * dt / 2, xd + a * dt
    np.testing.assert_allclose(xs, np.array(ref), rtol=1e-11, atol=1e-12)


def test_disturbance_effect_on_output_equals_tabulated(paper_plan):
    t = paper_plan.timing
    k = np.arange(t.n_ticks)
    d_in = forcing.disturbance_input(paper_plan).sample(k)
    f_d = forcing.disturbance(paper_plan).sample(k)
    ce = ControlledElement(paper_plan.controlled_element.gain_kc, t.dt_s)
    x = np.array([ce.step(v)[0, 0] for v in d_in])
    # From rest, x = f_d + (a + b k) exactly (the double integrator's homogeneous part);
    # remove that straight line over the window and what remains must be zero.
    w = slice(t.n_run_in, t.n_run_in + t.n_window)
    resid = x[w] - f_d[w]
    coef = np.polyfit(k[w], resid, 1)
    assert np.abs(resid - np.polyval(coef, k[w])).max() < 1e-8


def test_pre_shaping_tends_to_continuous_inverse():
    w = np.array([0.383, 17.334])
    hc = forcing.discrete_double_integrator_response(w, 10.0, 1e-5)
    np.testing.assert_allclose(hc, -10.0 / w**2, rtol=1e-4)


@pytest.mark.parametrize("gain,omega", [(1.0, 0.5), (0.5, 0.5), (1.0, 2.0)])
def test_washout_step_response_closed_form(gain, omega):
    dt, kc = 0.01, 10.0
    wo = Washout(gain, omega, dt)
    n = 500
    out = np.array([wo.step(kc)[0] for _ in range(n)])
    t = np.arange(n) * dt
    a = kc
    yaw = a * gain * (t / omega - (1 - np.exp(-omega * t)) / omega**2)
    rate = a * gain * (1 - np.exp(-omega * t)) / omega
    acc = a * gain * np.exp(-omega * t)
    np.testing.assert_allclose(out[:, 0], yaw, atol=1e-10)
    np.testing.assert_allclose(out[:, 1], rate, atol=1e-10)
    np.testing.assert_allclose(out[:, 2], acc, atol=1e-10)


def test_washout_limits():
    rng = np.random.default_rng(2)
    v = rng.normal(size=300)
    ce, one, none = ControlledElement(4.0, 0.01), Washout(1.0, 0.0, 0.01), Washout(0.0, 0.0, 0.01)
    for vk in v:
        x = ce.step(vk)[0]
        m1, m0 = one.step(4.0 * vk)[0], none.step(4.0 * vk)[0]
        np.testing.assert_allclose(m1[:2], x, atol=1e-12)  # one-to-one: yaw = x, rate = x_dot
        assert np.all(m0 == 0)


def test_platform_lags_setpoint_by_its_delay():
    dt = 0.01
    pm = PlatformModel(Platform(delay_s=0.03), dt)
    sp = np.random.default_rng(3).normal(size=(100, 3))
    out = np.array([pm.step(s)[0] for s in sp])  # out[k] is the state reported at tick k+1
    # Reported at tick k+1 = setpoint of tick k+1-3.
    np.testing.assert_array_equal(out[2:], sp[:-2])


def test_platform_limits_and_actuator():
    pm = PlatformModel(Platform(delay_s=0.03, yaw_limit_deg=1.0, actuator={"omega_rad_s": 30.0, "zeta": 0.7}), 0.01)
    out = np.array([pm.step([5.0, 0.0, 0.0])[0] for _ in range(300)])
    assert out[:, 0].max() <= 1.0 + 1e-12
    assert out[-1, 0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="below one tick"):
        PlatformModel(Platform(delay_s=0.004), 0.01)


def test_fractional_delay_exact_for_linear_signals():
    d = FractionalDelay(0.2448, 0.01)
    k = np.arange(200)
    sig = 0.3 * k + 1.0
    out = np.array([d.step(s)[0] for s in sig])
    np.testing.assert_allclose(out[30:], sig[30:] - 0.3 * 24.48, atol=1e-12)


def test_both_platforms_implement_the_platform_port(smoke_plan):
    import inspect

    from hoexp.sim.clock import PlatformPort
    from hoexp.sim.platform import PlatformModel
    from hoexp.station.platform_link import PlatformLink

    members = {n for n, _ in inspect.getmembers(PlatformPort) if not n.startswith("_")}
    assert members == {"reset", "step", "latest_state", "last_sent", "alive", "stop", "stopped", "release"}
    for cls in (PlatformModel, PlatformLink):
        for name in members - {"last_sent"}:  # last_sent is an attribute set by reset()
            assert hasattr(cls, name), (cls, name)
        assert list(inspect.signature(cls.reset).parameters) == ["self", "monitor"]
    model = PlatformModel(smoke_plan.platform, smoke_plan.timing.dt_s)
    model.reset(monitor=True)
    assert model.alive and np.array_equal(model.latest_state(), np.zeros((1, 3)))
    sp = np.array([[1.0, 2.0, 3.0]])
    for _ in range(3):
        state = model.step(sp)
        assert model.last_sent is sp and model.latest_state() is state
    assert np.allclose(state, sp)  # 30 ms = 3 ticks: the first setpoint arrives at the third step
