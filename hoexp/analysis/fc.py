"""Two-input Fourier-coefficient (FC) estimates of the operator responses.

The loop is excited by a target ``f_t`` and a disturbance ``f_d``, sums of sines at disjoint
integer DFT bins of the measurement window (paper Table 2). With ``u = H_pe e - H_px x``
(operator convention, remnant neglected) the Fourier coefficients at any excited bin satisfy

    U = H_pe E - H_px X.

One input's bins give one such equation per frequency; the two unknowns need a second one. As
in the two-input FC method (van Paassen & Mulder 1998), the second equation at a target
frequency comes from the disturbance bins, interpolated to that frequency, and vice versa.
What is interpolated are the ratios ``U/X`` and ``E/X`` at the other input's bins: they are
closed-loop transfer-function ratios and vary smoothly with frequency, while the raw
coefficients carry each sine's arbitrary phase. Dividing the interpolated equation by ``X``
leaves the solution unchanged. At a target frequency, with ``r_u, r_e`` the interpolated
disturbance ratios:

    H_pe = (U - X r_u) / (E - X r_e),      H_px = H_pe r_e - r_u.

Interpolation is of log-magnitude versus log-frequency (exact for power laws such as the
``1/Hc`` of a double integrator) and of unwrapped phase versus frequency (exact for time
delays); ``"cubic"`` (default) uses not-a-knot cubic splines through all bins of the other
input, ``"linear"`` straight lines between neighbouring bins (the classic choice). Beyond the
other input's outermost bins both extrapolate the straight line through the two outermost
bins (a spline's end polynomial extrapolates badly). The interpolation is the method's
only approximation: with the paper's Table 2 bins and the Table 4 C3 operator it is <= 1.5 %
below 8 rad/s but reaches ~27 % near 13-15 rad/s, where bins are sparse and the neuromuscular
resonance lies between them (see docs/identification.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import interpolate

__all__ = ["FcEstimates", "fc_estimates"]


@dataclass(frozen=True, eq=False)
class FcEstimates:
    """FC estimates at the target and the disturbance frequencies.

    Attributes
    ----------
    omega_t, omega_d : ndarray
        Target / disturbance frequencies, rad/s (``2 pi n / window_s``).
    H_pe_t, H_px_t : ndarray of complex
        Estimates at ``omega_t``, convention ``u = H_pe e - H_px x``.
    H_pe_d, H_px_d : ndarray of complex
        Estimates at ``omega_d``.
    """

    omega_t: np.ndarray
    H_pe_t: np.ndarray
    H_px_t: np.ndarray
    omega_d: np.ndarray
    H_pe_d: np.ndarray
    H_px_d: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        """All forcing frequencies, ascending, rad/s."""
        return np.concatenate([self.omega_t, self.omega_d])[self._order]

    @property
    def H_pe(self) -> np.ndarray:
        """``H_pe`` at :attr:`omega`."""
        return np.concatenate([self.H_pe_t, self.H_pe_d])[self._order]

    @property
    def H_px(self) -> np.ndarray:
        """``H_px`` at :attr:`omega`."""
        return np.concatenate([self.H_px_t, self.H_px_d])[self._order]

    @property
    def _order(self):
        return np.argsort(np.concatenate([self.omega_t, self.omega_d]), kind="stable")


def _interp_ratio(omega_src, ratio_src, omega_dst, kind):
    """Interpolate complex ratios: log|r| versus log omega, unwrapped phase versus omega."""
    if len(omega_src) == 1:
        return np.full(len(omega_dst), ratio_src[0], dtype=complex)
    lmag = np.log(np.abs(ratio_src))
    phase = np.unwrap(np.angle(ratio_src))
    lw_src, lw_dst = np.log(omega_src), np.log(omega_dst)
    # straight lines between neighbouring bins, and beyond the outermost ones
    k = np.clip(np.searchsorted(omega_src, omega_dst) - 1, 0, len(omega_src) - 2)
    t_log = (lw_dst - lw_src[k]) / (lw_src[k + 1] - lw_src[k])
    t_lin = (omega_dst - omega_src[k]) / (omega_src[k + 1] - omega_src[k])
    lm = lmag[k] + t_log * (lmag[k + 1] - lmag[k])
    ph = phase[k] + t_lin * (phase[k + 1] - phase[k])
    if kind == "cubic" and len(omega_src) > 2:
        inside = (omega_dst >= omega_src[0]) & (omega_dst <= omega_src[-1])
        lm[inside] = interpolate.CubicSpline(lw_src, lmag)(lw_dst[inside])
        ph[inside] = interpolate.CubicSpline(omega_src, phase)(omega_dst[inside])
    return np.exp(lm + 1j * ph)


def _bins(name, n, n_samples):
    b = np.asarray(n, dtype=float).ravel()
    if b.size == 0 or np.any(b != np.round(b)):
        raise ValueError(f"{name} must be a non-empty list of integer DFT bins, got {n!r}")
    b = b.astype(np.int64)
    if np.any(b < 1) or np.any(b >= (n_samples + 1) // 2):
        raise ValueError(f"{name} bins must lie in 1 .. {(n_samples + 1) // 2 - 1}, got {b.tolist()}")
    if np.any(np.diff(b) <= 0):
        raise ValueError(f"{name} bins must be strictly increasing, got {b.tolist()}")
    return b


def fc_estimates(
    u,
    e,
    x,
    fs_hz: float,
    n_target,
    n_disturbance,
    window_s: float | None = None,
    *,
    interpolation: str = "cubic",
) -> FcEstimates:
    """Fourier-coefficient estimates of ``H_pe`` and ``H_px`` at the forcing frequencies.

    Parameters
    ----------
    u, e, x : (T,) array_like
        Control output, error and controlled-element output over exactly one measurement
        window (an integer number of periods of both forcing functions), at ``fs_hz``.
    fs_hz : float
        Sample rate, Hz (100 Hz recordings or the 25 Hz resampled signals).
    n_target, n_disturbance : array_like of int
        DFT bins (integer multiples of ``2 pi / window_s``) of the target and disturbance
        sines; disjoint, ascending.
    window_s : float, optional
        Window length, s (default ``T / fs_hz``; must equal it, e.g. 81.92 s = 8192 samples at
        100 Hz).
    interpolation : {"cubic", "linear"}, optional
        How the other input's ratios are carried to each frequency (see module docstring).

    Returns
    -------
    FcEstimates
        Frequencies in rad/s and complex ``H_pe``, ``H_px`` (``u = H_pe e - H_px x``) at the
        target and at the disturbance frequencies.

    Raises
    ------
    ValueError
        On unequal lengths, a window that does not match, overlapping or invalid bins.
    """
    if interpolation not in ("cubic", "linear"):
        raise ValueError(f"interpolation must be 'cubic' or 'linear', got {interpolation!r}")
    u, e, x = (np.asarray(s, dtype=float) for s in (u, e, x))
    if not (u.ndim == 1 and u.shape == e.shape == x.shape):
        raise ValueError(f"u, e, x must be 1-D of equal length, got {u.shape}, {e.shape}, {x.shape}")
    T = u.shape[0]
    if window_s is None:
        window_s = T / fs_hz
    if abs(window_s * fs_hz - T) > 1e-6 * T:
        raise ValueError(
            f"signals have {T} samples but window_s * fs_hz = {window_s * fs_hz:g}; pass exactly one measurement window"
        )
    bt, bd = _bins("n_target", n_target, T), _bins("n_disturbance", n_disturbance, T)
    if np.intersect1d(bt, bd).size:
        raise ValueError(f"target and disturbance bins overlap: {np.intersect1d(bt, bd).tolist()}")
    if len(bt) < 1 or len(bd) < 1:
        raise ValueError("need target and disturbance bins")
    U, E, X = (np.fft.rfft(s) for s in (u, e, x))
    w0 = 2.0 * np.pi / window_s
    omega_t, omega_d = w0 * bt, w0 * bd

    def solve(own, other, omega_own, omega_other):
        ru = _interp_ratio(omega_other, U[other] / X[other], omega_own, interpolation)
        re = _interp_ratio(omega_other, E[other] / X[other], omega_own, interpolation)
        Uo, Eo, Xo = U[own], E[own], X[own]
        H_pe = (Uo - Xo * ru) / (Eo - Xo * re)
        return H_pe, H_pe * re - ru

    H_pe_t, H_px_t = solve(bt, bd, omega_t, omega_d)
    H_pe_d, H_px_d = solve(bd, bt, omega_d, omega_t)
    return FcEstimates(omega_t, H_pe_t, H_px_t, omega_d, H_pe_d, H_px_d)
