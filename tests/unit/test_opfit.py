"""The operator-model fit and its coloured-residual covariance on synthetic arrays (issue 22)."""

import numpy as np
import pytest

from hoexp.analysis.opfit import E_KEYS, PARAMETER_KEYS, fit_operator, jacobian, prepare, simulate
from hoexp.analysis.opfit_ci import autocorrelation, bounds95, coloured_covariance, plain_covariance

FS = 100.0
TRUTH = dict(k_pe=0.29, t_lead_s=0.37, tau_e_s=0.317, k_px=0.177, tau_x_s=0.122, omega_nm_rad_s=11.9, zeta_nm=0.14)


def _inputs(n=3000, seed=1):
    """Smooth e and x starting from rest (multisines faded in)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    fade = np.clip(t / 2.0, 0, 1)
    w = np.array([0.46, 1.0, 2.07, 3.1, 4.07, 5.6, 7.9, 10.7, 14.9])
    e = fade * sum(a * np.sin(wi * t + p) for a, wi, p in zip(1.5 / (1 + w), w, rng.uniform(0, 6, w.size)))
    x = fade * sum(a * np.sin(wi * t + p) for a, wi, p in zip(2.0 / (1 + w), w * 0.93, rng.uniform(0, 6, w.size)))
    return e, x


def _data(u_noise=0.0, keys=PARAMETER_KEYS, washout=(1.0, 0.0)):
    e, x = _inputs()
    start = 500
    xx = x if "k_px" in keys else None
    theta = np.array([TRUTH[k] for k in keys])
    clean = prepare(np.zeros_like(e), e, xx, FS, start=start, washout=washout)
    u = np.zeros_like(e)
    u[start:] = simulate(clean, theta)
    if u_noise:
        u[start:] += u_noise * np.random.default_rng(5).standard_normal(len(e) - start)
    return prepare(u, e, xx, FS, start=start, washout=washout), theta


@pytest.mark.parametrize("keys,washout", [(PARAMETER_KEYS, (1.0, 0.0)), (PARAMETER_KEYS, (0.5, 0.5)), (E_KEYS, (1, 0))])
def test_fit_recovers_a_noiseless_model_exactly(keys, washout):
    data, theta = _data(keys=keys, washout=washout)
    fit = fit_operator(data, seed=3)
    assert fit.keys == keys
    np.testing.assert_allclose(fit.theta, theta, rtol=1e-6)
    assert fit.vaf > 99.9999 and fit.cost < 1e-10


def test_same_input_same_fit():
    data, _ = _data(u_noise=0.05)
    a, b = fit_operator(data, seed=0), fit_operator(data, seed=0)
    assert np.array_equal(a.theta, b.theta) and a.cost == b.cost


def test_jacobian_matches_finite_differences():
    data, theta = _data()
    jac = jacobian(data, theta)
    for j in range(len(theta)):
        h = 1e-6 * max(abs(theta[j]), 1e-3)
        up, down = theta.copy(), theta.copy()
        up[j] += h
        down[j] -= h
        fd = (simulate(data, up) - simulate(data, down)) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, atol=1e-6 * np.abs(fd).max())


def test_autocorrelation_is_the_biased_estimate():
    v = np.random.default_rng(0).standard_normal(257)
    full = np.correlate(v, v, "full")[256:] / 257
    np.testing.assert_allclose(autocorrelation(v, 40), full[:41], atol=1e-12)
    np.testing.assert_allclose(autocorrelation(v, 10_000), full, atol=1e-12)


def _naive_coloured(J, v, max_lag):
    """The double sum of Morelli's correction, written out."""
    n = len(v)
    r = np.array([v[: n - k] @ v[k:] / n for k in range(n)])
    middle = np.zeros((J.shape[1], J.shape[1]))
    for i in range(n):
        for j in range(n):
            if abs(i - j) <= max_lag:
                middle += r[abs(i - j)] * np.outer(J[i], J[j])
    m_inv = np.linalg.inv(J.T @ J)
    return m_inv @ middle @ m_inv


@pytest.mark.parametrize("max_lag", [None, 0, 7, 60])
def test_coloured_covariance_matches_the_double_loop(max_lag):
    rng = np.random.default_rng(2)
    n = 150
    J = rng.standard_normal((n, 3)) + np.sin(np.arange(n) / 9.0)[:, None]
    v = np.convolve(rng.standard_normal(n + 10), np.ones(5) / 5, "valid")[:n]
    got = coloured_covariance(J, v, max_lag=max_lag)
    want = _naive_coloured(J, v, n - 1 if max_lag is None else max_lag)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-14)
    # lag 0 only: the white-residual sandwich, close to the plain estimate
    if max_lag == 0:
        np.testing.assert_allclose(got, plain_covariance(J, v) * (n - 3) / n, rtol=1e-10)


def test_bounds_are_1_96_sigma():
    sigma, lo, hi = bounds95([1.0, 2.0], np.diag([0.01, 0.04]))
    np.testing.assert_allclose(sigma, [0.1, 0.2])
    np.testing.assert_allclose(hi - lo, 2 * 1.959963984540054 * sigma)
