"""Synthetic closed-loop data for testing and benchmarking the identification.

A linear, discrete-time stand-in of the paper's loop (Fig. 1a) at ``fs_hz``: double-integrator
controlled element ``Hc = Kc / s^2`` (zero-order hold), operator ``u = H_pe e - H_px x + n``,
``e = f_t - x``, disturbance added at the controlled-element input. It is *not* the project's
simulated pilot (that lives with the tick); it exists so that identification results can be
checked against known responses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import signal

__all__ = [
    "TABLE2",
    "sum_of_sines",
    "double_integrator",
    "precision_model",
    "output_response_model",
    "remnant_filter",
    "ClosedLoop",
    "simulate_closed_loop",
]


def _table2() -> dict:
    """The paper's Table 2 (bins of the window, amplitudes deg, phases rad), read from the one
    place it is kept: ``experiment_plans/roggenkamper2016_yaw.yaml``."""
    from hoexp.plan import PLANS_DIR, load_plan

    f = load_plan(PLANS_DIR / "roggenkamper2016_yaw.yaml").forcing
    return {
        "n_d": np.array([s.n for s in f.disturbance]),
        "A_d": np.array([s.amplitude_deg for s in f.disturbance]),
        "phi_d": np.array([s.phase_rad for s in f.disturbance]),
        "n_t": np.array([s.n for s in f.target]),
        "A_t": np.array([s.amplitude_deg for s in f.target]),
        "phi_t": np.array([s.phase_rad for s in f.target]),
    }


TABLE2 = _table2()
"""Forcing functions of the paper (Table 2), from the paper plan."""

WINDOW_S = 81.92


def sum_of_sines(t_s, bins, amplitudes, phases, window_s: float = WINDOW_S):
    """``sum_k A_k sin(2 pi n_k t / window_s + phi_k)`` (paper Eq. 11)."""
    t = np.asarray(t_s, dtype=float)[..., None]
    w = 2 * np.pi * np.asarray(bins) / window_s
    return np.sum(np.asarray(amplitudes) * np.sin(w * t + np.asarray(phases)), axis=-1)


def double_integrator(Kc: float, fs_hz: float):
    """ZOH discretisation of ``Kc / s^2``: ``(b, a)`` in powers of ``z^-1``."""
    dt = 1.0 / fs_hz
    return np.array([0.0, Kc * dt**2 / 2, Kc * dt**2 / 2]), np.array([1.0, -2.0, 1.0])


def _discrete(num_s, den_s, delay_s, fs_hz):
    b, a, _ = signal.cont2discrete((num_s, den_s), 1.0 / fs_hz, method="bilinear")
    b = np.atleast_1d(np.squeeze(b))
    n = int(round(delay_s * fs_hz))
    return np.r_[np.zeros(n), b], np.asarray(a, dtype=float)


def precision_model(K_pe, T_L, tau_e, omega_nm, zeta_nm, fs_hz):
    """``K_pe (T_L s + 1) e^{-s tau_e} H_nm(s)`` (paper Eqs. 12, 14), Tustin, delay rounded."""
    num = K_pe * omega_nm**2 * np.array([T_L, 1.0])
    den = np.array([1.0, 2 * zeta_nm * omega_nm, omega_nm**2])
    return _discrete(num, den, tau_e, fs_hz)


def output_response_model(K_px, tau_x, omega_nm, zeta_nm, fs_hz):
    """``K_px s e^{-s tau_x} H_nm(s)`` (paper Eq. 13), Tustin, delay rounded."""
    num = K_px * omega_nm**2 * np.array([1.0, 0.0])
    den = np.array([1.0, 2 * zeta_nm * omega_nm, omega_nm**2])
    return _discrete(num, den, tau_x, fs_hz)


def remnant_filter(omega_n=12.7, zeta_n=0.26, fs_hz=100.0):
    """Third-order remnant filter (paper Eq. 15) with unit ``K_n``, Tustin."""
    den = np.polymul([1.0, 2 * zeta_n * omega_n, omega_n**2], [1.0, omega_n])
    return _discrete([omega_n**3], den, 0.0, fs_hz)


@njit(cache=True)
def _df2t_step(b, a, z, v):
    y = b[0] * v + z[0]
    n = z.shape[0]
    for i in range(n - 1):
        z[i] = b[i + 1] * v + z[i + 1] - a[i + 1] * y
    z[n - 1] = b[n] * v - a[n] * y
    return y


@njit(cache=True)
def _loop(b_e, a_e, b_x, a_x, b_c, a_c, f_t, d_in, n, u, e, x):
    z_e = np.zeros(len(b_e) - 1)
    z_x = np.zeros(len(b_x) - 1)
    z_c = np.zeros(len(b_c) - 1)
    for k in range(f_t.shape[0]):
        x[k] = z_c[0]  # strictly proper plant: output before this sample's input
        e[k] = f_t[k] - x[k]
        u[k] = _df2t_step(b_e, a_e, z_e, e[k]) - _df2t_step(b_x, a_x, z_x, x[k]) + n[k]
        _df2t_step(b_c, a_c, z_c, u[k] + d_in[k])


def _padded(b, a):
    b, a = np.asarray(b, float), np.asarray(a, float)
    m = max(len(b), len(a), 2)
    return np.r_[b, np.zeros(m - len(b))] / a[0], np.r_[a, np.zeros(m - len(a))] / a[0]


@dataclass(frozen=True)
class ClosedLoop:
    """Signals of one simulated window (``u, e, x, f_t, d_in, n``) at ``fs_hz``."""

    u: np.ndarray
    e: np.ndarray
    x: np.ndarray
    f_t: np.ndarray
    d_in: np.ndarray
    n: np.ndarray
    fs_hz: float


def simulate_closed_loop(H_pe, H_px, H_c, f_t, d_in, n, fs_hz: float, run_in: int = 0) -> ClosedLoop:
    """Simulate ``u = H_pe e - H_px x + n``, ``e = f_t - x``, ``x = H_c (u + d_in)``.

    Parameters
    ----------
    H_pe, H_px, H_c : tuple (b, a)
        Discrete transfer functions in powers of ``z^-1`` at ``fs_hz``; ``H_c`` strictly
        proper. ``H_px = ([0], [1])`` for no output response.
    f_t, d_in, n : (T,) array_like
        Target, disturbance at the controlled-element input, remnant.
    fs_hz : float
    run_in : int, optional
        Leading samples to drop (transient before the measurement window).
    """
    if np.asarray(H_c[0], float)[0] != 0.0:
        raise ValueError("H_c must be strictly proper (b[0] == 0)")
    f_t, d_in, n = (np.ascontiguousarray(s, dtype=float) for s in (f_t, d_in, n))
    u, e, x = (np.empty_like(f_t) for _ in range(3))
    _loop(*_padded(*H_pe), *_padded(*H_px), *_padded(*H_c), f_t, d_in, n, u, e, x)
    s = slice(run_in, None)
    return ClosedLoop(u[s], e[s], x[s], f_t[s], d_in[s], n[s], float(fs_hz))
