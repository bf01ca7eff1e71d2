"""ARX grid identification: fast path vs. the naive oracle, order recovery, selection over c."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hoexp.analysis import ArxGrid, identify, lower_envelope, mbic, n_parameters, resample
from hoexp.analysis import synthetic as syn
from hoexp.analysis._kernels import schur_cohn_stable
from hoexp.analysis.grid import model_table
from hoexp.analysis.reference import naive_model
from hoexp.analysis.selection import critical_c_of

SMALL = ArxGrid(n_a=range(1, 5), n_be=range(1, 5), n_ke=range(0, 4), n_bx=range(0, 4), n_kx=range(0, 4))
ORDERS = ("n_a", "n_be", "n_bx", "n_ke", "n_kx")


def sines(rng, T, fs, freqs):
    t = np.arange(T) / fs
    return sum(np.sin(w * t + rng.uniform(0, 2 * np.pi)) / (1 + 0.3 * w) for w in freqs)


def miso_arx(
    rng,
    T=2048,
    a=(1, -1.2, 0.5),
    b_e=(0.3, 0.2, 0.1),
    n_ke=5,
    b_x=(-0.2, 0.1),
    n_kx=3,
    noise=0.01,
    excitation_noise=0.2,
):
    """u from A u = B_e e(k-n_ke) + B_x x(k-n_kx) + w (equation noise w), e and x sums of sines."""
    e = sines(rng, T, 25.0, [0.38, 0.84, 1.76, 2.84, 3.91, 5.45, 7.75, 10.5, 13.1, 17.3])
    x = sines(rng, T, 25.0, [0.46, 1.0, 2.07, 3.15, 4.07, 5.6, 7.9, 10.7, 14.9, 17.6])
    e = e + excitation_noise * rng.standard_normal(T)
    x = x + excitation_noise * rng.standard_normal(T)
    u = signal.lfilter(np.r_[np.zeros(n_ke), b_e], a, e) + signal.lfilter([1.0], a, noise * rng.standard_normal(T))
    if len(b_x):
        u = u + signal.lfilter(np.r_[np.zeros(n_kx), b_x], a, x)
    return u, e, x


def closed_loop_window(seed=0, motion=True, remnant=0.3):
    """A C3-like (or C0-like) loop at 100 Hz, 81.92 s window after a 20 s run-in."""
    fs, W, run = 100.0, 8192, 2000
    t = np.arange(W + run) / fs
    T2 = syn.TABLE2
    Kc = 10.0
    f_t = syn.sum_of_sines(t, T2["n_t"], T2["A_t"], T2["phi_t"])
    wd = 2 * np.pi * T2["n_d"] / syn.WINDOW_S
    d_in = syn.sum_of_sines(t, T2["n_d"], T2["A_d"] * wd**2 / Kc, T2["phi_d"])
    H_pe = syn.precision_model(0.2899, 0.3662, 0.3168, 11.8858, 0.1406, fs)
    H_px = syn.output_response_model(0.1767, 0.1223, 11.8858, 0.1406, fs) if motion else ([0.0], [1.0])
    rng = np.random.default_rng(seed)
    n = remnant * signal.lfilter(*syn.remnant_filter(fs_hz=fs), rng.standard_normal(W + run))
    cl = syn.simulate_closed_loop(H_pe, H_px, syn.double_integrator(Kc, fs), f_t, d_in, n, fs, run_in=run)
    return cl.u, cl.e, cl.x


def orders(row):
    return tuple(int(row[k]) for k in ORDERS)


def compare_with_naive(ident, u25, e25, x25, n_models, seed):
    """Max relative V difference and coefficient difference over a random sample of fits."""
    m = ident.models
    rows = np.random.default_rng(seed).choice(np.flatnonzero(m["distinct"]), n_models, replace=False)
    worst_v = worst_c = 0.0
    n_checked = 0
    for i in rows:
        ref = naive_model(u25, e25, x25, orders(m[i]), ident.first_row)
        mod = ident.model(i)
        assert mod.stable == ref["stable"], orders(m[i])
        theta_ref = np.r_[ref["a"], ref["b_e"], ref["b_x"]]
        theta = np.r_[mod.a, mod.b_e, mod.b_x]
        worst_c = max(worst_c, np.linalg.norm(theta - theta_ref) / np.linalg.norm(theta_ref))
        if ref["stable"] and np.isfinite(ref["V"]):
            worst_v = max(worst_v, abs(mod.V - ref["V"]) / ref["V"])
            assert abs(mod.VAF - ref["VAF"]) <= 1e-8 * max(1.0, abs(ref["VAF"]))
            n_checked += 1
    assert n_checked > n_models // 2
    return worst_v, worst_c


# ---------------------------------------------------------------------------------------------
# grid and d


def test_default_grid_counts_as_the_paper():
    g = ArxGrid()
    assert g.size == 43_680
    assert g.n_distinct == 37_128
    assert g.max_lag == 19  # n_ke + n_be - 1 = 12 + 8 - 1


def test_model_table_marks_distinct_fits():
    t = model_table(SMALL)
    assert len(t) == SMALL.size == 4 * 4 * 4 * 4 * 4
    assert t["distinct"].sum() == SMALL.n_distinct == 4 * 4 * 4 * (1 + 3 * 4)
    no_x = t[t["n_bx"] == 0]
    # each (n_a, n_be, n_ke) without output response is one fit over all n_kx
    for key in {(r["n_a"], r["n_be"], r["n_ke"]) for r in no_x}:
        sel = no_x[(no_x["n_a"] == key[0]) & (no_x["n_be"] == key[1]) & (no_x["n_ke"] == key[2])]
        assert len(sel) == 4 and len(set(sel["fit"])) == 1 and sel["distinct"].sum() == 1
    assert len(set(t["fit"][t["n_bx"] > 0])) == (t["n_bx"] > 0).sum()


def test_model_table_is_a_new_array_each_call():
    """The table is built once per grid and copied: a caller's writes never reach the next one."""
    t = model_table(SMALL)
    t["V"][:] = 1.0
    t["n_a"][0] = 99
    fresh = model_table(SMALL)
    assert np.all(np.isnan(fresh["V"])) and fresh["n_a"][0] == SMALL.n_a[0]
    assert fresh.flags.writeable


def test_simulation_groups_built_per_grid_equal_those_built_from_the_fit():
    """``simulate_grid`` takes its groups from the grid's plan (built once per grid) or, for a
    fit without its grid, from the fit's orders: the same sums of squares, bit for bit."""
    import dataclasses

    from hoexp.analysis.batch import fit_grid, simulate_grid

    u, e, x = miso_arx(np.random.default_rng(7), noise=0.05)
    fit = fit_grid(u, e, x, SMALL, model_table(SMALL))
    assert fit.grid == SMALL
    with_plan = simulate_grid(u, e, x, fit)
    without = simulate_grid(u, e, x, dataclasses.replace(fit, grid=None))
    np.testing.assert_array_equal(with_plan, without)
    with pytest.raises(ValueError, match="model_table"):
        fit_grid(u, e, x, SMALL, model_table(ArxGrid(n_a=[1], n_be=[1], n_ke=[0], n_bx=[0], n_kx=[0])))


def test_the_simulation_time_block_changes_no_bit():
    """The block is a speed setting only: every multiple of the recursion's four rows per pass
    gives the same sums of squares (a block of 7 does not: its passes of four begin elsewhere),
    and the machine's choice is one of those."""
    from hoexp.analysis.batch import TIME_BLOCKS, fit_grid, simulate_grid, time_block

    u, e, x = miso_arx(np.random.default_rng(8), noise=0.05)
    fit = fit_grid(u, e, x, SMALL, model_table(SMALL))
    sums = [simulate_grid(u, e, x, fit, block=block) for block in (*TIME_BLOCKS, 8, 4096)]
    assert np.all(np.isfinite(sums[0]))
    for other in sums[1:]:
        np.testing.assert_array_equal(sums[0], other)
    assert time_block() in TIME_BLOCKS and all(b % 4 == 0 for b in TIME_BLOCKS)
    np.testing.assert_array_equal(simulate_grid(u, e, x, fit), sums[0])
    for bad in (0, 6, -4):
        with pytest.raises(ValueError, match="multiple of 4"):
            simulate_grid(u, e, x, fit, block=bad)


def test_family_members_solved_together_are_the_bits_of_each_solved_alone():
    """fit_families solves a family's members (models differing in n_a) in lockstep; each member
    must be exactly what a family of that member alone gives (same operations, same order)."""
    from hoexp.analysis import _kernels
    from hoexp.analysis.batch import RegressorLayout, _plan, _qr_factor, fit_grid

    u, e, x = miso_arx(np.random.default_rng(11), noise=0.05)
    fit = fit_grid(u, e, x, SMALL, model_table(SMALL))
    R = _qr_factor(u, e, x, RegressorLayout.of(SMALL), SMALL.max_lag, u.shape[0] // 2)
    plan = _plan(SMALL)
    p0 = plan.fam_be + plan.fam_bx
    for t in range(len(plan.na_values)):  # one n_a at a time: families of one member
        a, b_e, b_x = np.zeros_like(fit.a), np.zeros_like(fit.b_e), np.zeros_like(fit.b_x)
        alone = plan.fam_order[:, t : t + 1].copy()
        na = plan.na_values[t : t + 1].copy()
        _kernels.fit_families(R.T @ R, R, plan.cols, p0, na, alone, 1, a, b_e, b_x, plan.fam_be, plan.fam_bx)
        rows = alone[:, 0]
        for got, want in ((a, fit.a), (b_e, fit.b_e), (b_x, fit.b_x)):
            np.testing.assert_array_equal(got[rows], want[rows])
    assert np.isfinite(fit.a).all()


@pytest.mark.parametrize(
    "o, d",
    [
        ((2, 3, 2, 5, 3), 2 + 3 + 2 + 1 + 1),
        ((2, 3, 2, 0, 3), 2 + 3 + 2 + 0 + 1),
        ((2, 3, 2, 5, 0), 2 + 3 + 2 + 1 + 0),
        ((2, 3, 2, 0, 0), 7),
        ((1, 1, 0, 0, 0), 2),
        ((1, 1, 0, 4, 0), 3),
        ((1, 1, 0, 4, 7), 3),  # n_kx does not count without output response
        ((7, 8, 5, 12, 9), 22),
    ],
)
def test_n_parameters(o, d):
    assert n_parameters(*o) == d


def test_n_parameters_broadcasts():
    d = n_parameters(np.array([1, 2]), 1, np.array([0, 1]), 0, 1)
    np.testing.assert_array_equal(d, [2, 5])


# ---------------------------------------------------------------------------------------------
# fast path vs naive oracle


def test_fast_path_equals_naive_on_small_grid():
    u, e, x = miso_arx(np.random.default_rng(3), noise=0.05)
    ident = identify(u, e, x, 25.0, grid=SMALL)
    assert ident.first_row == SMALL.max_lag == 6
    worst_v, worst_c = compare_with_naive(ident, u, e, x, 300, seed=1)
    assert worst_v < 1e-8
    assert worst_c < 1e-8


@pytest.mark.parametrize(
    "n_a, T",
    [(range(1, 5), 2047), (range(6, 10), 2048)],
    ids=["padded-taps-odd-length", "more-than-seven-taps"],
)
def test_fast_path_equals_naive_for_every_recursion_path(n_a, T):
    """The four-samples-per-pass recursion (n_a <= 7, padded) with its one-sample tail (T not a
    multiple of 4), and the one-sample path alone (n_a > 7), against the naive path."""
    u, e, x = miso_arx(np.random.default_rng(4), T=T, noise=0.05)
    grid = ArxGrid(n_a=n_a, n_be=range(1, 4), n_ke=range(0, 3), n_bx=range(0, 3), n_kx=range(0, 3))
    ident = identify(u, e, x, 25.0, grid=grid)
    worst_v, worst_c = compare_with_naive(ident, u, e, x, 150, seed=5)
    assert worst_v < 1e-8
    assert worst_c < 1e-8


@pytest.fixture(scope="module")
def closed_loop_ident():
    u, e, x = closed_loop_window(seed=11)
    ident = identify(u, e, x, 100.0)
    return ident, resample(np.vstack([u, e, x]), 100.0)


def test_fast_path_equals_naive_on_default_grid(closed_loop_ident):
    ident, (u, e, x) = closed_loop_ident
    assert len(u) == 2048 and ident.N == 1024 and ident.fs_hz == 25.0
    assert ident.size == len(ident.models) == 43_680
    assert ident.first_row == 19 and ident.n_fit_rows == 1024 - 19
    worst_v, worst_c = compare_with_naive(ident, u, e, x, 250, seed=2)
    assert worst_v < 1e-8
    assert worst_c < 1e-8


def test_duplicate_rows_repeat_their_fit(closed_loop_ident):
    ident, _ = closed_loop_ident
    m = ident.models
    dup = np.flatnonzero(~m["distinct"])
    assert np.all(m["n_bx"][dup] == 0)
    src = np.flatnonzero(m["distinct"])[m["fit"][dup]]
    np.testing.assert_array_equal(m["V"][dup], m["V"][src])
    assert not m["selectable"][dup].any()


# ---------------------------------------------------------------------------------------------
# order recovery


@pytest.fixture(scope="module")
def known_ident():
    u, e, x = miso_arx(np.random.default_rng(7), noise=0.01)
    return identify(u, e, x, 25.0)  # default grid


def test_recovers_known_orders_at_bic(known_ident):
    m = known_ident.selected(1.0)
    assert m.orders == (2, 3, 2, 5, 3)
    assert m.stable and m.has_output_response
    np.testing.assert_allclose(m.a, [1, -1.2, 0.5], atol=5e-3)
    np.testing.assert_allclose(m.b_e, [0.3, 0.2, 0.1], atol=5e-3)
    np.testing.assert_allclose(m.b_x, [-0.2, 0.1], atol=5e-3)
    assert m.VAF > 99.0


def test_fast_path_equals_naive_on_known_system(known_ident):
    u, e, x = miso_arx(np.random.default_rng(7), noise=0.01)
    worst_v, worst_c = compare_with_naive(known_ident, u, e, x, 200, seed=3)
    assert worst_v < 1e-8 and worst_c < 1e-8


def test_single_input_system_has_no_output_response_at_modest_c():
    u, e, x = miso_arx(np.random.default_rng(5), b_x=(), noise=0.05)
    ident = identify(u, e, x, 25.0, grid=ArxGrid(range(1, 5), range(1, 5), range(3, 7), range(0, 4), range(0, 4)))
    c = np.linspace(2.0, 100.0, 500)
    assert not ident.output_response(c).any()
    assert ident.critical_c <= 2.0
    assert ident.selected(3.0).orders[:4] == (2, 3, 0, 5)


# ---------------------------------------------------------------------------------------------
# stability


def test_schur_cohn_agrees_with_roots():
    rng = np.random.default_rng(0)
    n_max = 7
    n_a = rng.integers(0, n_max + 1, 5000)
    roots_r = rng.uniform(0.2, 1.15, (5000, n_max))
    a = np.zeros((5000, n_max))
    for i in range(5000):
        n = n_a[i]
        # mix of real and complex-conjugate roots around the unit circle
        r = roots_r[i, :n] * np.exp(1j * rng.uniform(0, np.pi, n))
        r[n // 2 :] = roots_r[i, n // 2 : n]  # some real roots
        r = np.r_[r[: n // 2], np.conj(r[: n // 2]), r[n // 2 :]][:n] if n > 1 else r.real
        p = np.real(np.poly(r[:n])) if n else np.array([1.0])
        a[i, :n] = p[1 : n + 1]
    ours = schur_cohn_stable(a, n_a.astype(np.int64))
    ref = np.array([np.all(np.abs(np.roots(np.r_[1, a[i, : n_a[i]]])) < 1) for i in range(5000)])
    margin = np.array([np.max(np.abs(np.roots(np.r_[1, a[i, : n_a[i]]])), initial=0) for i in range(5000)])
    clear = np.abs(margin - 1) > 1e-9
    assert 0.2 < ref.mean() < 0.8
    np.testing.assert_array_equal(ours[clear], ref[clear])
    assert not schur_cohn_stable(np.array([[np.nan, 0.0]]), np.array([1]))[0]
    assert not schur_cohn_stable(np.array([[-1.0]]), np.array([1]))[0]  # root on the circle


def test_unstable_models_are_never_selected():
    # the true A has a root just outside the unit circle; over the window its simulation still
    # fits best, but it must not be selected
    rng = np.random.default_rng(2)
    T = 600
    e = sines(rng, T, 25.0, [0.5, 1.3, 2.9, 6.1]) + 0.3 * rng.standard_normal(T)
    x = sines(rng, T, 25.0, [0.7, 1.9, 4.3, 8.2]) + 0.3 * rng.standard_normal(T)
    a = np.poly([1.002, 0.5])
    u = signal.lfilter([0.0, 0.05], a, e) + signal.lfilter([0.0, 0.03], a, x)
    u = u + 1e-3 * rng.standard_normal(T)
    grid = ArxGrid(n_a=[1, 2, 3], n_be=[1, 2, 3], n_ke=[0, 1, 2], n_bx=[0, 1, 2], n_kx=[0, 1, 2])
    ident = identify(u, e, x, 25.0, grid=grid)
    m = ident.models
    finite = m["distinct"] & np.isfinite(m["ln_V"])
    best = np.flatnonzero(finite)[np.argmin(m["ln_V"][finite])]
    assert not m["stable"][best]  # the case is meaningful: the best fit is unstable
    assert (~m["stable"] & finite).sum() > 10
    for c in [0.0, 0.5, 1.0, 3.0, 10.0, 100.0]:
        assert ident.selected(c).stable
    assert np.all(m["stable"][ident.c_row])


# ---------------------------------------------------------------------------------------------
# selection over c


def test_mbic_formula():
    assert mbic(1.0, 5, 1024, 2.0) == pytest.approx(2.0 * 5 * np.log(1024) / 1024)
    np.testing.assert_allclose(mbic(np.e, [1, 2], 100, 0.0), [1.0, 1.0])


def test_lower_envelope_matches_brute_force():
    rng = np.random.default_rng(4)
    for _ in range(50):
        n = rng.integers(1, 60)
        alpha = rng.normal(size=n)
        beta = rng.integers(0, 12, n) * 0.01  # repeated slopes, as d repeats
        c_start, idx = lower_envelope(alpha, beta)
        assert c_start[0] == 0 and np.all(np.diff(c_start) > 0)
        assert np.all(np.diff(beta[idx]) < 0)
        c = rng.uniform(0, 2 * max(c_start[-1], 1.0), 400)
        brute = np.argmin(alpha[None, :] + c[:, None] * beta[None, :], axis=1)
        got = idx[np.searchsorted(c_start, c, side="right") - 1]
        np.testing.assert_allclose(alpha[got] + c * beta[got], alpha[brute] + c * beta[brute], rtol=0, atol=1e-12)


def test_lower_envelope_ties_go_to_the_lower_index():
    # lines 2 and 3 are equal and lowest at c = 0 (slope 0); 0 and 1 are equal with slope 0.1
    c_start, idx = lower_envelope([1.0, 1.0, 0.5, 0.5], [0.1, 0.1, 0.0, 0.0])
    assert list(idx) == [2] and list(c_start) == [0.0]
    c_start, idx = lower_envelope([0.0, 0.0, 0.5, 0.5], [0.1, 0.1, 0.0, 0.0])
    assert list(idx) == [0, 2] and np.allclose(c_start, [0.0, 5.0])
    c_start, idx = lower_envelope([0.0, 0.0, 0.5, 0.5], [0.1, 0.1, 0.0, 0.0], [False, True, False, True])
    assert list(idx) == [1, 3]


def test_critical_c_edge_cases():
    assert critical_c_of([0.0, 1.0, 2.0], [False, False, False]) == 0.0
    assert critical_c_of([0.0, 1.0, 2.0], [True, False, False]) == 1.0
    assert critical_c_of([0.0, 1.0, 2.0], [True, False, True]) == float("inf")
    assert critical_c_of([0.0, 1.5, 2.0], [False, True, False]) == 2.0


def test_critical_c_inf_when_every_model_has_output_response():
    u, e, x = miso_arx(np.random.default_rng(1))
    g = ArxGrid(n_a=[1, 2], n_be=[1, 2], n_ke=[4, 5], n_bx=[1, 2], n_kx=[2, 3])
    ident = identify(u, e, x, 25.0, grid=g)
    assert ident.critical_c == float("inf")
    assert ident.output_response([0.0, 1e6]).all()


def _sweep(ident, c):
    """Brute-force selection: argmin over selectable rows of ln V + c d ln N / N."""
    m = ident.models
    ok = np.flatnonzero(m["selectable"])
    crit = mbic(m["V"][ok][None, :], m["d"][ok][None, :], ident.N, c[:, None])
    return ok[np.argmin(crit, axis=1)]


@pytest.mark.parametrize("seed, b_x", [(0, (-0.2, 0.1)), (1, (-0.02, 0.01)), (2, (-0.006,)), (3, (-0.05, 0.03))])
def test_critical_c_equals_dense_sweep(seed, b_x):
    u, e, x = miso_arx(np.random.default_rng(seed), b_x=b_x, noise=0.1)
    ident = identify(u, e, x, 25.0, grid=SMALL)
    crit = ident.critical_c
    assert np.isfinite(crit)
    c = np.linspace(0.0, max(2 * crit, 10.0), 20_000)
    rows = _sweep(ident, c)
    has_x = ident.models["n_bx"][rows] > 0
    np.testing.assert_array_equal(ident.output_response(c), has_x)
    np.testing.assert_array_equal(ident.vaf(c), ident.models["VAF"][rows])
    if has_x.any():
        last = np.flatnonzero(has_x)[-1]
        assert c[last] <= crit <= c[last + 1]
    else:
        assert crit == 0.0
    assert not ident.output_response(np.nextafter(crit, np.inf))
    if crit > 0:
        assert ident.output_response(np.nextafter(crit, 0))


def test_critical_c_on_closed_loop_data(closed_loop_ident):
    ident, _ = closed_loop_ident
    crit = ident.critical_c
    c = np.linspace(0.0, 2 * crit, 2000)
    rows = _sweep(ident, c)
    has_x = ident.models["n_bx"][rows] > 0
    np.testing.assert_array_equal(ident.output_response(c), has_x)
    last = np.flatnonzero(has_x)[-1]
    assert c[last] <= crit <= c[last + 1]
    lo, hi, row = ident.selection_breakpoints()
    assert lo[0] == 0 and hi[-1] == np.inf and np.all(hi > lo)
    assert np.all(np.diff(ident.models["d"][row]) < 0)  # d decreases along c
    # the model selected on each interval is the brute-force one at its midpoint
    mid = np.where(np.isfinite(hi), (lo + hi) / 2, lo + 1.0)
    np.testing.assert_array_equal(_sweep(ident, mid), row)


def test_selected_model_is_argmin(closed_loop_ident):
    ident, _ = closed_loop_ident
    for c in [0.0, 0.7, 1.0, 3.3, 9.0, 25.0, 1e3]:
        crit = ident.mbic(c)
        assert ident.selected_index(c) == np.nanargmin(crit)
        assert ident.models["V"][np.nanargmin(crit)] == ident.selected(c).V


# ---------------------------------------------------------------------------------------------
# model object, resampling, input checks


def test_frequency_response_and_simulation_conventions():
    u, e, x = miso_arx(np.random.default_rng(7), noise=0.01)
    ident = identify(u, e, x, 25.0, grid=SMALL.__class__(n_a=[2], n_be=[3], n_ke=[5], n_bx=[2], n_kx=[3]))
    m = ident.selected(1.0)
    w = np.array([0.3, 1.0, 4.0, 20.0])
    H_pe, H_px = m.frequency_response(w)
    z = np.exp(1j * w / 25.0)
    A = np.polyval(m.a[::-1], 1 / z)
    np.testing.assert_allclose(H_pe, z**-5 * np.polyval(m.b_e[::-1], 1 / z) / A, rtol=1e-12)
    np.testing.assert_allclose(H_px, -(z**-3) * np.polyval(m.b_x[::-1], 1 / z) / A, rtol=1e-12)
    # operator convention: u_hat = H_pe e - H_px x
    tf_pe, tf_px = m.transfer_functions()
    _, h = signal.dfreqresp(tf_px, w / 25.0)
    np.testing.assert_allclose(h, H_px, rtol=1e-10)
    u_hat = m.simulate(e, x)
    np.testing.assert_allclose(np.mean((u_hat[1024:] - u[1024:]) ** 2), m.V, rtol=1e-9)


def test_resample_100_to_25_hz():
    rng = np.random.default_rng(0)
    s = rng.standard_normal((3, 8192))
    out = resample(s, 100.0)
    assert out.shape == (3, 2048)
    t = np.arange(8192) / 100.0
    slow = np.sin(1.3 * t)
    np.testing.assert_allclose(resample(slow, 100.0)[100:-100], slow[::4][100:-100], atol=1e-3)
    np.testing.assert_array_equal(resample(s[0], 25.0), s[0])
    # any rate >= 25 Hz is resampled (rational rates: tests/unit/test_resample.py); below 25 Hz is refused
    assert resample(s, 60.0).shape == (3, 3414)
    with pytest.raises(ValueError, match="below the identification rate"):
        resample(s, 20.0)
    with pytest.raises(ValueError, match="below the identification rate"):
        identify(s[0], s[1], s[2], 20.0, grid=SMALL)


def test_identify_rejects_bad_input():
    rng = np.random.default_rng(0)
    u, e, x = rng.standard_normal((3, 512))
    with pytest.raises(ValueError, match="equal lengths"):
        identify(u, e, x[:-1], 25.0, grid=SMALL)
    e2 = e.copy()
    e2[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        identify(u, e2, x, 25.0, grid=SMALL)
    with pytest.raises(ValueError, match="fit rows"):
        identify(u[:30], e[:30], x[:30], 25.0, grid=SMALL)
    with pytest.raises(ValueError, match=">= 0"):
        identify(u, e, x, 25.0, grid=SMALL).selected(-1.0)
