"""Compiled (numba) inner loops of the batched ARX grid fit and simulation.

Private: the public entry points are :func:`hoexp.analysis.batch.fit_grid` and
:func:`hoexp.analysis.batch.simulate_grid`. Every kernel is ``cache=True`` (compiled once per
machine, then loaded from ``__pycache__``) and single-threaded.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fit_families", "schur_cohn_stable", "simulate_group", "simulate_all"]


@njit(cache=True)
def _cholesky_upto(G, cols, P, L):
    """Cholesky ``L L^T = G[cols[:P], cols[:P]]`` in place; returns the number of good pivots."""
    for j in range(P):
        cj = cols[j]
        s = G[cj, cj]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return j
        ljj = np.sqrt(s)
        L[j, j] = ljj
        for i in range(j + 1, P):
            t = G[cols[i], cj]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / ljj
    return P


@njit(cache=True)
def _forward_members(L, B, ps, n, out):
    """Forward substitution ``L out[t] = B[t]`` (leading ``ps[t]`` rows) for members ``0..n-1`` in
    lockstep: per member the operations and their order of solving it alone (row by row, ``k``
    ascending), interleaved so that one member's divisions overlap another's."""
    pm = 0
    for t in range(n):
        pm = max(pm, ps[t])
    for i in range(pm):
        for t in range(n):
            if i < ps[t]:
                s = B[t, i]
                for k in range(i):
                    s -= L[i, k] * out[t, k]
                out[t, i] = s / L[i, i]


@njit(cache=True)
def _backward_members(L, Z, ps, n, out):
    """Back substitution ``L^T out[t] = Z[t]`` (leading ``ps[t]`` rows) for members ``0..n-1`` in
    lockstep (see :func:`_forward_members`)."""
    pm = 0
    for t in range(n):
        pm = max(pm, ps[t])
    for i in range(pm - 1, -1, -1):
        for t in range(n):
            p = ps[t]
            if i < p:
                s = Z[t, i]
                for k in range(i + 1, p):
                    s -= L[k, i] * out[t, k]
                out[t, i] = s / L[i, i]


@njit(cache=True)
def fit_families(G, R, cols, p0, na_values, fit_index, n_refine, a_out, be_out, bx_out, nbe, nbx):
    """Least-squares fits of all models, one Cholesky factor per family.

    A family is a set of models that differ only in ``n_a``; its regression columns are ordered
    ``[e lags, x lags, u lags 1..n_a]`` so that each member's normal matrix is a leading block of
    the largest member's, and its Cholesky factor the leading block of that factor.

    Parameters
    ----------
    G : (n+1, n+1) float64
        ``R^T R``: Gram matrix of the full regressor with the regressand as last column.
    R : (n+1, n+1) float64
        Upper-triangular factor of the QR of ``[Phi | y]`` (fit rows).
    cols : (n_fam, p_max) int64
        Regressor column of each family parameter (u lags last).
    p0 : (n_fam,) int64
        ``n_be + n_bx`` of each family.
    na_values : (n_na,) int64
        The grid's ``n_a`` values, ascending (same for every family).
    fit_index : (n_fam, n_na) int64
        Output row of each member.
    n_refine : int
        Refinement steps with the residual in the space of ``R`` (corrected semi-normal
        equations); one step brings the normal-equation error ``~ eps cond^2`` down to the QR
        level ``~ eps cond``.
    a_out, be_out, bx_out : (n_fit, .) float64
        Outputs: ``a_1..a_na``, ``b_e``, ``b_x`` (zero-padded); NaN rows where the normal matrix
        is not positive definite.
    nbe, nbx : (n_fam,) int64

    Notes
    -----
    A family's members are solved in lockstep (:func:`_backward_members`,
    :func:`_forward_members`): each member's operations and their order are those of solving it
    alone, so the coefficients are the same bits, but one member's divisions no longer wait for
    another's (the triangular solves are chains of divisions).
    """
    n_fam, p_max = cols.shape
    n_na = na_values.shape[0]
    ycol = R.shape[0] - 1
    RT = np.ascontiguousarray(R.T)
    L = np.zeros((p_max, p_max))
    z = np.empty((1, p_max))  # the family's forward substitution: one member of size `good`
    g = np.empty((1, p_max))
    size = np.empty(1, dtype=np.int64)
    Z = np.empty((n_na, p_max))
    TH = np.empty((n_na, p_max))
    DL = np.empty((n_na, p_max))
    HH = np.empty((n_na, p_max))
    r = np.empty(ycol + 1)
    ps = np.empty(n_na, dtype=np.int64)
    rows = np.empty(n_na, dtype=np.int64)
    for f in range(n_fam):
        c = cols[f]
        P = p0[f] + na_values[n_na - 1]
        good = _cholesky_upto(G, c, P, L)
        for i in range(P):
            g[0, i] = G[c[i], ycol]
        size[0] = good
        _forward_members(L, g, size, 1, z)
        n = 0  # members with a positive definite normal matrix, in n_a order
        for t in range(n_na):
            p = p0[f] + na_values[t]
            row = fit_index[f, t]
            if p > good:
                a_out[row, :] = np.nan
                be_out[row, :] = np.nan
                bx_out[row, :] = np.nan
                continue
            ps[n] = p
            rows[n] = row
            for i in range(p):
                Z[n, i] = z[0, i]
            n += 1
        _backward_members(L, Z, ps, n, TH)
        for _ in range(n_refine):
            for t in range(n):
                p = ps[t]
                th = TH[t]
                # r = r_y - R_S theta ; h = R_S^T r  (R^T rows: contiguous)
                for i in range(ycol + 1):
                    r[i] = RT[ycol, i]
                for j in range(p):
                    cj = c[j]
                    tj = th[j]
                    Rj = RT[cj]
                    for i in range(cj + 1):
                        r[i] -= Rj[i] * tj
                for j in range(p):
                    cj = c[j]
                    Rj = RT[cj]
                    s = 0.0
                    for i in range(cj + 1):
                        s += Rj[i] * r[i]
                    HH[t, j] = s
            # (L L^T) dl = h
            _forward_members(L, HH, ps, n, DL)
            _backward_members(L, DL, ps, n, HH)
            for t in range(n):
                for j in range(ps[t]):
                    TH[t, j] += HH[t, j]
        ne = nbe[f]
        nx = nbx[f]
        for t in range(n):
            row = rows[t]
            th = TH[t]
            p = ps[t]
            for j in range(ne):
                be_out[row, j] = th[j]
            for j in range(nx):
                bx_out[row, j] = th[ne + j]
            for j in range(p - ne - nx):
                a_out[row, j] = -th[ne + nx + j]  # u(k) = -a_1 u(k-1) - ... + B e + B x


@njit(cache=True)
def schur_cohn_stable(a, n_a):
    """Strict stability of ``A(z) = 1 + a_1 z^-1 + ... + a_n z^-n`` for every row.

    Schur-Cohn / step-down (Levinson) recursion: all roots lie strictly inside the unit circle
    iff every reflection coefficient ``k_m`` satisfies ``|k_m| < 1``.

    Parameters
    ----------
    a : (n_models, n_max) float64
        ``a_1 .. a_n`` zero-padded.
    n_a : (n_models,) int64

    Returns
    -------
    stable : (n_models,) bool
        False also for non-finite coefficients.
    """
    n_models, n_max = a.shape
    out = np.zeros(n_models, dtype=np.bool_)
    c = np.empty(n_max + 1)
    tmp = np.empty(n_max + 1)
    for m in range(n_models):
        n = n_a[m]
        ok = True
        for j in range(n):
            c[j + 1] = a[m, j]
            if not np.isfinite(a[m, j]):
                ok = False
        deg = n
        while ok and deg > 0:
            k = c[deg]
            if not abs(k) < 1.0:
                ok = False
                break
            s = 1.0 - k * k
            for j in range(1, deg):
                tmp[j] = (c[j] - k * c[deg - j]) / s
            for j in range(1, deg):
                c[j] = tmp[j]
            deg -= 1
        out[m] = ok
    return out


_TAPS = 7  # the register-blocked recursion holds 7 taps (the paper grid's largest n_a)
_ROWS = 4  # outputs per model computed from registers in one pass


@njit(cache=True, fastmath={"contract"})
def _recursion_4(a, buf, r, err, t0, k0, u):
    """Four outputs ``buf[r .. r+3]`` of every model from the 7 outputs before them, in place.

    Vectorised over models; each model's 7 past outputs and coefficients stay in registers for
    the four steps. The taps are summed oldest first in two partial sums, so only the last
    product waits for the newest output (the dependency chain of one step is one FMA, not 7).
    Rows of ``a`` beyond a model's ``n_a`` are zero. Adds ``(y - u)^2`` of samples ``>= k0``
    (sample ``t0`` is row ``r``) to ``err``.
    """
    a1, a2, a3, a4, a5, a6, a7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6]
    b7, b6, b5, b4 = buf[r - 7], buf[r - 6], buf[r - 5], buf[r - 4]
    b3, b2, b1 = buf[r - 3], buf[r - 2], buf[r - 1]
    f0, f1, f2, f3 = buf[r], buf[r + 1], buf[r + 2], buf[r + 3]
    e0, e1, e2, e3 = t0 >= k0, t0 + 1 >= k0, t0 + 2 >= k0, t0 + 3 >= k0
    u0, u1, u2, u3 = u[t0], u[t0 + 1], u[t0 + 2], u[t0 + 3]
    for m in range(buf.shape[1]):
        y1, y2, y3, y4, y5, y6, y7 = b1[m], b2[m], b3[m], b4[m], b5[m], b6[m], b7[m]
        c1, c2, c3, c4, c5, c6, c7 = a1[m], a2[m], a3[m], a4[m], a5[m], a6[m], a7[m]
        y = (f0[m] - c7 * y7 - c6 * y6 - c5 * y5) - (c4 * y4 + c3 * y3 + c2 * y2) - c1 * y1
        z = (f1[m] - c7 * y6 - c6 * y5 - c5 * y4) - (c4 * y3 + c3 * y2 + c2 * y1) - c1 * y
        w = (f2[m] - c7 * y5 - c6 * y4 - c5 * y3) - (c4 * y2 + c3 * y1 + c2 * y) - c1 * z
        v = (f3[m] - c7 * y4 - c6 * y3 - c5 * y2) - (c4 * y1 + c3 * y + c2 * z) - c1 * w
        f0[m], f1[m], f2[m], f3[m] = y, z, w, v
        s = err[m]
        if e0:
            s += (y - u0) * (y - u0)
        if e1:
            s += (z - u1) * (z - u1)
        if e2:
            s += (w - u2) * (w - u2)
        if e3:
            s += (v - u3) * (v - u3)
        err[m] = s


@njit(cache=True, fastmath={"contract"})
def _recursion_1(a, cnt, buf, r, err, t0, k0, u):
    """One output row ``buf[r]`` (any number of taps ``a.shape[0]``), oldest tap first."""
    yk = buf[r]
    for i in range(a.shape[0] - 1, -1, -1):
        ai = a[i]
        yp = buf[r - 1 - i]
        for m in range(cnt[i]):
            yk[m] -= ai[m] * yp[m]
    if t0 >= k0:
        uk = u[t0]
        for m in range(buf.shape[1]):
            d = yk[m] - uk
            err[m] += d * d


@njit(cache=True, fastmath={"contract"})
def simulate_group(phi, coef, a, cnt, u, k0, block, err):
    """Output-error simulation of a group of models that share their FIR regressors.

    ``y(k) = phi(k) @ coef - sum_i a_i y(k-i)``, zero initial conditions, evaluated in time
    blocks: one matrix product gives the FIR part of all models for ``block`` samples, then the
    all-pole recursion runs over them, vectorised over models (four samples per pass from
    registers when ``a`` has 7 rows, :func:`_recursion_4`; else one sample per pass).

    Parameters
    ----------
    phi : (T, n_lag) float64, C-contiguous
        Lagged inputs (zero before the window) shared by the group.
    coef : (n_lag, M) float64, C-contiguous
        FIR coefficients of each model (zero-padded).
    a : (n_max, M) float64
        ``a_1..`` of each model, zero-padded; models sorted by ``n_a`` descending.
    cnt : (n_max,) int64
        ``cnt[i]`` = number of models with ``n_a > i`` (a prefix of the columns).
    u : (T,) float64
        Measured output.
    k0 : int
        First sample of the error sum (the second half).
    block : int
        Samples per time block.
    err : (M,) float64
        Output: ``sum_{k >= k0} (y(k) - u(k))^2``.
    """
    T = phi.shape[0]
    M = coef.shape[1]
    H = a.shape[0]
    buf = np.zeros((H + block, M))
    for m in range(M):
        err[m] = 0.0
    rows = _ROWS if H == _TAPS else T + 1
    for s in range(0, T, block):
        nb = min(block, T - s)
        np.dot(phi[s : s + nb], coef, buf[H : H + nb])
        r = H
        while r + rows <= H + nb:
            _recursion_4(a, buf, r, err, s + r - H, k0, u)
            r += rows
        while r < H + nb:
            _recursion_1(a, cnt, buf, r, err, s + r - H, k0, u)
            r += 1
        # keep the last H outputs as history of the next block
        for i in range(H):
            for m in range(M):
                buf[i, m] = buf[nb + i, m]


@njit(cache=True)
def simulate_all(lag_e, lag_x, order, starts, n_ke, n_kx, with_x, a, b_e, b_x, n_a, u, k0, block, sse):
    """:func:`simulate_group` for every group of fits.

    Parameters
    ----------
    lag_e, lag_x : (T, l_e + 1), (T, l_x + 1) float64
        ``e(k - lag)`` and ``x(k - lag)`` for all lags (zero before the window).
    order : (F,) int64
        Fit indices sorted by group, then ``n_a`` descending.
    starts : (G + 1,) int64
        Group ``g`` is ``order[starts[g] .. starts[g+1] - 1]``.
    n_ke, n_kx : (G,) int64
        Delays of each group.
    with_x : (G,) bool
        Whether the group has an output response.
    a, b_e, b_x : (F, .) float64
        Coefficients of the fits (fit index order), zero-padded.
    n_a : (F,) int64
    u : (T,) float64
    k0, block : int
    sse : (F,) float64
        Output, in fit index order.
    """
    T = u.shape[0]
    nbe = b_e.shape[1]
    nbx = b_x.shape[1]
    na = a.shape[1]
    for g in range(starts.shape[0] - 1):
        s = starts[g]
        M = starts[g + 1] - s
        k = nbe + (nbx if with_x[g] else 0)
        phi = np.empty((T, k))
        coef = np.empty((k, M))
        for r in range(T):
            for j in range(nbe):
                phi[r, j] = lag_e[r, n_ke[g] + j]
            for j in range(k - nbe):
                phi[r, nbe + j] = lag_x[r, n_kx[g] + j]
        # at least _TAPS rows (zero beyond n_a) so that the register-blocked recursion applies
        ag = np.zeros((max(na, _TAPS), M))
        cnt = np.zeros(max(na, _TAPS), dtype=np.int64)
        for m in range(M):
            f = order[s + m]
            for j in range(nbe):
                coef[j, m] = b_e[f, j]
            for j in range(k - nbe):
                coef[nbe + j, m] = b_x[f, j]
            for i in range(na):
                ag[i, m] = a[f, i]
                if n_a[f] > i:
                    cnt[i] += 1
        err = np.empty(M)
        simulate_group(phi, coef, ag, cnt, u, k0, block, err)
        for m in range(M):
            sse[order[s + m]] = err[m]
