"""Multisine forcing functions (paper Eq. 11, Table 2) and the disturbance pre-shaping.

The target f_t is shown on the display; the disturbance f_d is tabulated as its effect on
the controlled-element output x. It is injected at the controlled-element input, each
sinusoid pre-shaped by the inverse of Hc at its frequency, so that its effect on x equals
the tabulated f_d. Because the controlled element is simulated as the exact zero-order-hold
discretisation of Kc/s^2, the inverse is taken of that discrete response,

    Hc(e^{j theta}) = -Kc dt^2 cos(theta/2) / (4 sin^2(theta/2)) e^{-j theta/2},  theta = omega dt,

which tends to the continuous -Kc/omega^2 (amplitude A omega^2 / Kc, phase + pi) as dt -> 0
and makes the effect on x exact at every tick instead of lagging it by half a tick.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hoexp.plan import Plan, Sinusoid, Timing


class Multisine:
    """f(t) = envelope(t) * sum_k A_k sin(omega_k t + phi_k), sampled at ticks t = k dt.

    Parameters
    ----------
    amplitude : array_like
        Amplitudes A_k (deg).
    omega_rad_s : array_like
        Frequencies omega_k (rad/s).
    phase_rad : array_like
        Phases phi_k (rad).
    dt_s : float
        Tick period, s.
    fade_in_s, fade_out_start_s, fade_out_s : float
        Raised-cosine fade-in over [0, fade_in_s] and fade-out over
        [fade_out_start_s, fade_out_start_s + fade_out_s]; 0 disables either.

    Notes
    -----
    The state is the tick index `k`; :meth:`step` returns f at tick k and advances it.
    :meth:`sample` evaluates any ticks at once (same values).
    """

    def __init__(
        self,
        amplitude,
        omega_rad_s,
        phase_rad,
        dt_s: float,
        *,
        fade_in_s: float = 0.0,
        fade_out_start_s: float = np.inf,
        fade_out_s: float = 0.0,
    ):
        self.amplitude = np.asarray(amplitude, float)
        self.omega_rad_s = np.asarray(omega_rad_s, float)
        self.phase_rad = np.asarray(phase_rad, float)
        self.dt_s = float(dt_s)
        self.fade_in_s = float(fade_in_s)
        self.fade_out_start_s = float(fade_out_start_s)
        self.fade_out_s = float(fade_out_s)
        self.k = 0

    def envelope(self, t_s) -> np.ndarray:
        t = np.asarray(t_s, float)
        env = np.ones_like(t)
        if self.fade_in_s > 0:
            ramp = np.clip(t / self.fade_in_s, 0.0, 1.0)
            env = env * 0.5 * (1.0 - np.cos(np.pi * ramp))
        if self.fade_out_s > 0:
            ramp = np.clip((t - self.fade_out_start_s) / self.fade_out_s, 0.0, 1.0)
            env = env * 0.5 * (1.0 + np.cos(np.pi * ramp))
        return env

    def sample(self, k) -> np.ndarray:
        """f at ticks `k` (array of ints), deg."""
        t = np.asarray(k, float) * self.dt_s
        phase = np.multiply.outer(t, self.omega_rad_s) + self.phase_rad
        return self.envelope(t) * (np.sin(phase) @ self.amplitude)

    def reset(self) -> None:
        self.k = 0

    def step(self) -> float:
        value = float(self.sample(self.k))
        self.k += 1
        return value


def discrete_double_integrator_response(omega_rad_s, gain_kc: float, dt_s: float) -> np.ndarray:
    """Exact ZOH response of Kc/s^2 from a held input to the sampled output, at z = e^{j omega dt}."""
    theta = np.asarray(omega_rad_s, float) * dt_s
    z = np.exp(1j * theta)
    return gain_kc * dt_s**2 / 2.0 * (z + 1.0) / (z - 1.0) ** 2


def _arrays(sines: Sequence[Sinusoid], timing: Timing):
    n = np.array([s.n for s in sines])
    return (
        np.array([s.amplitude_deg for s in sines]),
        n * timing.omega_m_rad_s,
        np.array([s.phase_rad for s in sines]),
    )


def _fades(timing: Timing) -> dict:
    return dict(
        fade_in_s=timing.fade_in_s,
        fade_out_start_s=timing.run_in_s + timing.measurement_window_s,
        fade_out_s=timing.fade_out_s,
    )


def target(plan: Plan) -> Multisine:
    """The target forcing function f_t of `plan`."""
    a, w, p = _arrays(plan.forcing.target, plan.timing)
    return Multisine(a, w, p, plan.timing.dt_s, **_fades(plan.timing))


def disturbance(plan: Plan) -> Multisine:
    """The disturbance f_d of `plan`, as its effect on the output x (as tabulated)."""
    a, w, p = _arrays(plan.forcing.disturbance, plan.timing)
    return Multisine(a, w, p, plan.timing.dt_s, **_fades(plan.timing))


def disturbance_input(plan: Plan) -> Multisine:
    """The disturbance as injected at the controlled-element input (pre-shaped by 1/Hc)."""
    a, w, p = _arrays(plan.forcing.disturbance, plan.timing)
    hc = discrete_double_integrator_response(w, plan.controlled_element.gain_kc, plan.timing.dt_s)
    return Multisine(a / np.abs(hc), w, p - np.angle(hc), plan.timing.dt_s, **_fades(plan.timing))
