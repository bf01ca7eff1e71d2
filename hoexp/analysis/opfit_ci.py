"""Covariance and 95 % bounds of an output-error fit with coloured residuals.

The plain Cramér-Rao estimate ``s^2 (J^T J)^-1`` assumes white residuals; the remnant is
low-pass filtered noise (paper Eq. 15), so it is several times too narrow. The coloured-residual
correction (Morelli & Klein, *Aircraft System Identification*, Sec. 5.5; NASA SIDPAC
``m_colores``) keeps the least-squares estimate and replaces the middle of the sandwich by the
residuals' estimated autocorrelation::

    Cov = M^-1 [ sum_i sum_j J_i^T R_vv(i - j) J_j ] M^-1,   M = J^T J,
    R_vv(k) = 1/N sum_i v_i v_(i+k)

with J the sensitivities d u_hat / d theta (one row per sample). Both the autocorrelation and
the double sum are computed with FFTs: the middle matrix is ``J^T (r * J)``, ``r * J`` the
convolution of each sensitivity column with the two-sided autocorrelation sequence. Lags
beyond ``max_lag`` are left out (the autocorrelation estimate at long lags is mostly noise).
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sfft

__all__ = ["autocorrelation", "coloured_covariance", "plain_covariance", "bounds95", "Z95"]

Z95 = 1.959963984540054
"""Two-sided 95 % quantile of the standard normal distribution."""

MAX_LAG_S = 5.0
"""Default largest lag of the residual autocorrelation, s (see docs/fit.md: measured)."""


def autocorrelation(v, max_lag: int) -> np.ndarray:
    """Biased autocorrelation estimate ``R(k) = 1/N sum_i v_i v_(i+k)``, ``k = 0 .. max_lag``.

    Parameters
    ----------
    v : (N,) array_like
        Residuals (any unit; R has that unit squared).
    max_lag : int
        Largest lag, samples (clipped to N - 1).

    Returns
    -------
    (max_lag + 1,) ndarray
    """
    v = np.asarray(v, float)
    n = v.shape[0]
    max_lag = min(int(max_lag), n - 1)
    n_fft = sfft.next_fast_len(n + max_lag + 1, real=True)
    spec = sfft.rfft(v, n_fft)
    return sfft.irfft(spec * spec.conj(), n_fft)[: max_lag + 1] / n


def coloured_covariance(jac, residual, *, max_lag: int | None = None) -> np.ndarray:
    """Parameter covariance corrected for coloured residuals (Morelli's correction).

    Parameters
    ----------
    jac : (N, p) array_like
        Sensitivities d u_hat / d theta at the estimate (units of u per unit of each parameter).
    residual : (N,) array_like
        u - u_hat at the estimate.
    max_lag : int, optional
        Largest lag of R_vv, samples (default: all, N - 1).

    Returns
    -------
    (p, p) ndarray
        Covariance in the parameters' units squared.
    """
    J = np.asarray(jac, float)
    v = np.asarray(residual, float)
    n = J.shape[0]
    L = n - 1 if max_lag is None else min(int(max_lag), n - 1)
    r = autocorrelation(v, L)
    two_sided = np.r_[r[::-1], r[1:]]  # lags -L .. L
    n_fft = sfft.next_fast_len(n + 2 * L, real=True)
    conv = sfft.irfft(sfft.rfft(J, n_fft, axis=0) * sfft.rfft(two_sided, n_fft)[:, None], n_fft, axis=0)
    rj = conv[L : L + n]  # (r * J)_i = sum_j R(i - j) J_j
    middle = J.T @ rj
    middle = 0.5 * (middle + middle.T)
    m_inv = np.linalg.inv(J.T @ J)
    cov = m_inv @ middle @ m_inv
    return 0.5 * (cov + cov.T)


def plain_covariance(jac, residual) -> np.ndarray:
    """The white-residual estimate ``s^2 (J^T J)^-1``, ``s^2 = sum(v^2) / (N - p)`` (for comparison)."""
    J = np.asarray(jac, float)
    v = np.asarray(residual, float)
    s2 = float(v @ v) / (J.shape[0] - J.shape[1])
    return s2 * np.linalg.inv(J.T @ J)


def bounds95(theta, cov) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standard deviations and 95 % bounds ``theta -+ 1.96 sigma``.

    Returns
    -------
    sigma, lo, hi : (p,) ndarray
    """
    theta = np.asarray(theta, float)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return sigma, theta - Z95 * sigma, theta + Z95 * sigma


def fit_summary(fit, fs_hz: float, *, max_lag_s: float = MAX_LAG_S) -> dict:
    """Estimates with coloured-residual 95 % bounds of an :class:`~hoexp.analysis.opfit.OperatorFit`.

    Returns
    -------
    dict
        ``<key>``, ``<key>_lo``, ``<key>_hi``, ``<key>_sd`` per parameter (the keys' units),
        ``vaf`` (%), ``cost`` (deg^2), ``seconds``, ``nfev``.
    """
    cov = coloured_covariance(fit.jac, fit.residual, max_lag=int(round(max_lag_s * fs_hz)))
    sigma, lo, hi = bounds95(fit.theta, cov)
    out: dict = {}
    for j, key in enumerate(fit.keys):
        out.update({key: float(fit.theta[j]), f"{key}_lo": float(lo[j]), f"{key}_hi": float(hi[j])})
        out[f"{key}_sd"] = float(sigma[j])
    out.update(vaf=fit.vaf, cost=fit.cost, seconds=fit.seconds, nfev=fit.nfev)
    return out
