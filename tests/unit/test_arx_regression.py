"""Full-grid identification on several closed-loop datasets: V against the naive path, selection
against a brute-force mBIC argmin at every c of a sweep, and the table's invariants.

The naive path (:mod:`hoexp.analysis.reference`: per-model ``lstsq`` and ``lfilter``) is the
independent reference; it is slow, so it runs on a random sample of the 37,128 distinct fits.
The V tolerance (1e-8 relative, as in test_arx.py) is set by the naive path's own error on the
worst-conditioned fits (differences up to 1.5e-9 measured at low remnant).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hoexp.analysis import identify, resample
from hoexp.analysis import synthetic as syn
from hoexp.analysis.reference import naive_model

ORDERS = ("n_a", "n_be", "n_bx", "n_ke", "n_kx")
C_SWEEP = np.r_[np.linspace(0.0, 60.0, 3001)[1:], 1e3]  # penalty factors c (dimensionless)


def c3_window(seed: int, remnant: float):
    """C3-like loop (paper Table 4 operator, Kc = 10) at 100 Hz: 8192 samples after 20 s run-in."""
    fs_hz, W, run = 100.0, 8192, 2000
    t = np.arange(W + run) / fs_hz
    T2 = syn.TABLE2
    f_t = syn.sum_of_sines(t, T2["n_t"], T2["A_t"], T2["phi_t"])
    w_d = 2 * np.pi * T2["n_d"] / syn.WINDOW_S
    d_in = syn.sum_of_sines(t, T2["n_d"], T2["A_d"] * w_d**2 / 10.0, T2["phi_d"])
    H_pe = syn.precision_model(0.2899, 0.3662, 0.3168, 11.8858, 0.1406, fs_hz)
    H_px = syn.output_response_model(0.1767, 0.1223, 11.8858, 0.1406, fs_hz)
    n = remnant * signal.lfilter(*syn.remnant_filter(fs_hz=fs_hz), np.random.default_rng(seed).standard_normal(t.size))
    cl = syn.simulate_closed_loop(H_pe, H_px, syn.double_integrator(10.0, fs_hz), f_t, d_in, n, fs_hz, run_in=run)
    return cl.u, cl.e, cl.x


@pytest.fixture(scope="module", params=[(0, 0.2), (1, 0.5), (2, 1.0)], ids=["seed0", "seed1", "seed2"])
def dataset(request):
    u, e, x = c3_window(*request.param)
    return identify(u, e, x, 100.0), resample(np.vstack([u, e, x]), 100.0), request.param[0]


def test_v_equals_naive_path_on_sampled_models(dataset):
    ident, (u, e, x), seed = dataset
    m = ident.models
    rows = np.random.default_rng(100 + seed).choice(np.flatnonzero(m["distinct"]), 80, replace=False)
    n_checked = 0
    for i in rows:
        ref = naive_model(u, e, x, tuple(int(m[k][i]) for k in ORDERS), ident.first_row)
        assert bool(m["stable"][i]) == ref["stable"]
        if ref["stable"] and np.isfinite(ref["V"]):
            assert abs(m["V"][i] - ref["V"]) <= 1e-8 * ref["V"], tuple(int(m[k][i]) for k in ORDERS)
            n_checked += 1
    assert n_checked >= 40


def test_selection_is_the_mbic_argmin_at_every_c(dataset):
    ident, _, _ = dataset
    m = ident.models
    ok = m["selectable"]
    rows = np.flatnonzero(ok)
    # brute force: mbic of every selectable row at every c, lowest wins (exact ties: none here)
    crit = m["ln_V"][rows][None, :] + C_SWEEP[:, None] * m["penalty"][rows][None, :]
    np.testing.assert_array_equal(ident.selected_index(C_SWEEP), rows[np.argmin(crit, axis=1)])
    # critical c: the last sweep point with an output response lies below it, the next above
    has_x = ident.output_response(C_SWEEP)
    if has_x.any() and np.isfinite(ident.critical_c):
        assert C_SWEEP[np.flatnonzero(has_x)[-1]] < ident.critical_c
        assert not has_x[ident.critical_c <= C_SWEEP].any()


def test_table_invariants(dataset):
    ident, (u, _, _), _ = dataset
    m = ident.models
    f = m["fit"]
    assert ident.size == 43_680 and int(m["distinct"].sum()) == 37_128
    # every row repeats its distinct fit; only rows without output response are duplicates
    for k in ("V", "VAF", "stable"):
        np.testing.assert_array_equal(m[k], m[k][np.flatnonzero(m["distinct"])][f])
    assert np.all(m["n_bx"][~m["distinct"]] == 0)
    fin = np.isfinite(m["V"])
    assert np.all(m["V"][fin] >= 0)
    # VAF and V are one quantity: VAF = (1 - N V / sum u^2) * 100 on the second half
    sum_u2 = np.sum(u[u.size // 2 :] ** 2)
    np.testing.assert_allclose(m["VAF"][fin], (1 - ident.N * m["V"][fin] / sum_u2) * 100, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(m["selectable"], m["distinct"] & m["stable"] & np.isfinite(m["ln_V"]))
    # along c the selected d never increases
    d = m["d"][ident.c_row]
    assert np.all(np.diff(d) < 0)
