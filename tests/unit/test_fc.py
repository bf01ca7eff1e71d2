"""Two-input Fourier-coefficient estimates against the known operator of a simulated loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hoexp.analysis import fc_estimates
from hoexp.analysis import synthetic as syn

FS = 100.0
W = 8192  # 81.92 s at 100 Hz
KC = 10.0
# 16 target bins log-spaced over the paper's range, each disturbance bin one below its target
N_T = np.unique(np.geomspace(6, 229, 16).round().astype(int))
N_D = N_T - 1
# paper Table 4: C3 (perfect motion) and C0 (no motion, no output response)
C3 = dict(K_pe=0.2899, T_L=0.3662, K_px=0.1767, tau_e=0.3168, tau_x=0.1223, omega_nm=11.8858)
C0 = dict(K_pe=0.1240, T_L=1.3740, tau_e=0.2448, omega_nm=10.7348)


def operator(zeta_nm, motion=True):
    p = C3 if motion else C0
    H_pe = syn.precision_model(p["K_pe"], p["T_L"], p["tau_e"], p["omega_nm"], zeta_nm, FS)
    if not motion:
        return H_pe, ([0.0], [1.0])
    return H_pe, syn.output_response_model(p["K_px"], p["tau_x"], p["omega_nm"], zeta_nm, FS)


def loop(H_pe, H_px, n_t, n_d, a_t, a_d, remnant=1e-6, seed=0, run_in=W):
    """One window of the closed loop in periodic steady state (one window of run-in)."""
    rng = np.random.default_rng(seed)
    t = np.arange(2 * W) / FS
    f_t = syn.sum_of_sines(t, n_t, a_t, rng.uniform(0, 2 * np.pi, len(n_t)))
    w_d = 2 * np.pi * np.asarray(n_d) / syn.WINDOW_S
    d_in = syn.sum_of_sines(t, n_d, np.asarray(a_d) * w_d**2 / KC, rng.uniform(0, 2 * np.pi, len(n_d)))
    n = remnant * signal.lfilter(*syn.remnant_filter(fs_hz=FS), rng.standard_normal(2 * W))
    return syn.simulate_closed_loop(H_pe, H_px, syn.double_integrator(KC, FS), f_t, d_in, n, FS, run_in=run_in)


def true_response(H, omega):
    return signal.freqz(H[0], H[1], worN=omega, fs=2 * np.pi * FS)[1]


def rel_err(est, true):
    return np.abs(est - true) / np.abs(true)


def test_fc_equals_true_operator_at_the_forcing_frequencies():
    H_pe, H_px = operator(zeta_nm=0.5)
    cl = loop(H_pe, H_px, N_T, N_D, 0.3 * np.ones(len(N_T)), 0.3 * np.ones(len(N_D)))
    est = fc_estimates(cl.u, cl.e, cl.x, FS, N_T, N_D, 81.92)
    np.testing.assert_allclose(est.omega_t, 2 * np.pi * N_T / 81.92)
    np.testing.assert_allclose(est.omega_d, 2 * np.pi * N_D / 81.92)
    for omega, pe, px in [(est.omega_t, est.H_pe_t, est.H_px_t), (est.omega_d, est.H_pe_d, est.H_px_d)]:
        assert rel_err(pe, true_response(H_pe, omega)).max() < 1e-2
        assert rel_err(px, true_response(H_px, omega)).max() < 1e-2
    # sorted views
    assert np.all(np.diff(est.omega) > 0) and len(est.omega) == 2 * len(N_T)
    np.testing.assert_allclose(est.H_pe, true_response(H_pe, est.omega), rtol=1e-2)


def test_sign_convention_operator_output_response_is_positive_feedback_gain():
    # u = H_pe e - H_px x: with K_px > 0 the low-frequency H_px is ~ K_px * j omega
    H_pe, H_px = operator(zeta_nm=0.5)
    cl = loop(H_pe, H_px, N_T, N_D, 0.3 * np.ones(len(N_T)), 0.3 * np.ones(len(N_D)))
    est = fc_estimates(cl.u, cl.e, cl.x, FS, N_T, N_D)
    low = est.omega_t < 1.0
    np.testing.assert_allclose((est.H_px_t[low] / (1j * est.omega_t[low])).real, C3["K_px"], rtol=0.1)
    np.testing.assert_allclose(est.H_pe_t[low].real, C3["K_pe"], rtol=0.1)


def test_fc_without_output_response_gives_zero_H_px():
    H_pe, H_px = operator(zeta_nm=0.5, motion=False)
    cl = loop(H_pe, H_px, N_T, N_D, 0.3 * np.ones(len(N_T)), 0.3 * np.ones(len(N_D)))
    est = fc_estimates(cl.u, cl.e, cl.x, FS, N_T, N_D)
    for omega, pe, px in [(est.omega_t, est.H_pe_t, est.H_px_t), (est.omega_d, est.H_pe_d, est.H_px_d)]:
        true = true_response(H_pe, omega)
        assert rel_err(pe, true).max() < 1e-2
        assert np.max(np.abs(px) / np.abs(true)) < 1e-2


def test_fc_on_the_paper_forcing_functions():
    # Table 2 bins and the C3 operator (sharp neuromuscular peak): accurate below 8 rad/s;
    # above, the interpolation between sparse bins limits the method (documented)
    T2 = syn.TABLE2
    H_pe, H_px = operator(zeta_nm=0.1406)
    cl = loop(H_pe, H_px, T2["n_t"], T2["n_d"], T2["A_t"], T2["A_d"])
    est = fc_estimates(cl.u, cl.e, cl.x, FS, T2["n_t"], T2["n_d"], 81.92)
    for omega, pe, px in [(est.omega_t, est.H_pe_t, est.H_px_t), (est.omega_d, est.H_pe_d, est.H_px_d)]:
        low = omega < 8.0
        assert rel_err(pe[low], true_response(H_pe, omega[low])).max() < 2.5e-2
        assert rel_err(px[low], true_response(H_px, omega[low])).max() < 2.5e-2
    lin = fc_estimates(cl.u, cl.e, cl.x, FS, T2["n_t"], T2["n_d"], 81.92, interpolation="linear")
    low = est.omega_t < 8.0
    err_cubic = rel_err(est.H_pe_t[low], true_response(H_pe, est.omega_t[low])).mean()
    err_lin = rel_err(lin.H_pe_t[low], true_response(H_pe, lin.omega_t[low])).mean()
    assert err_cubic < err_lin


def test_fc_on_resampled_signals():
    from hoexp.analysis import resample

    H_pe, H_px = operator(zeta_nm=0.5)
    # decimate the whole run, then cut the window (no filter edge effects inside it)
    cl = loop(H_pe, H_px, N_T, N_D, 0.3 * np.ones(len(N_T)), 0.3 * np.ones(len(N_D)), run_in=0)
    u, e, x = resample(np.vstack([cl.u, cl.e, cl.x]), FS)[:, W // 4 :]
    assert u.shape == (2048,)
    est = fc_estimates(u, e, x, 25.0, N_T, N_D, 81.92)
    # the anti-alias filter acts on u, e and x alike, so the ratios are unchanged
    for omega, pe, px in [(est.omega_t, est.H_pe_t, est.H_px_t), (est.omega_d, est.H_pe_d, est.H_px_d)]:
        assert rel_err(pe, true_response(H_pe, omega)).max() < 1e-2
        assert rel_err(px, true_response(H_px, omega)).max() < 1e-2


def test_fc_input_checks():
    rng = np.random.default_rng(0)
    u, e, x = rng.standard_normal((3, 8192))
    with pytest.raises(ValueError, match="overlap"):
        fc_estimates(u, e, x, FS, [5, 11], [11, 23])
    with pytest.raises(ValueError, match="window_s"):
        fc_estimates(u, e, x, FS, [5], [6], window_s=80.0)
    with pytest.raises(ValueError, match="integer"):
        fc_estimates(u, e, x, FS, [5.5], [6])
    with pytest.raises(ValueError, match="bins must lie"):
        fc_estimates(u, e, x, FS, [5], [4096])
    with pytest.raises(ValueError, match="equal length"):
        fc_estimates(u, e, x[:-1], FS, [5], [6])
    with pytest.raises(ValueError, match="interpolation"):
        fc_estimates(u, e, x, FS, [5], [6], interpolation="spline")
