"""Naive per-model ARX fit and simulation: the reference the fast grid path is checked against.

One model at a time, from scratch: its own regressor matrix, ``numpy.linalg.lstsq`` (SVD) on
the fit rows, ``scipy.signal.lfilter`` for the output-error simulation. Slow (about a
millisecond per model) and deliberately independent of :mod:`hoexp.analysis.batch`.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["naive_fit", "naive_simulate", "naive_model"]


def naive_fit(u, e, x, orders, first_row: int):
    """Least-squares ARX fit of one model on rows ``first_row .. len(u)//2 - 1``.

    Parameters
    ----------
    u, e, x : (T,) array_like
    orders : tuple of int
        ``(n_a, n_be, n_bx, n_ke, n_kx)``.
    first_row : int
        First fitted sample (the grid's largest lag, so all models share the rows).

    Returns
    -------
    a : ndarray, shape (n_a + 1,)
        ``[1, a_1, ..., a_na]``.
    b_e : ndarray, shape (n_be,)
    b_x : ndarray, shape (n_bx,)
    """
    n_a, n_be, n_bx, n_ke, n_kx = (int(o) for o in orders)
    u, e, x = (np.asarray(s, dtype=float) for s in (u, e, x))
    rows = np.arange(first_row, u.shape[0] // 2)
    if np.any(rows - max(n_a, n_ke + n_be - 1, n_kx + n_bx - 1 if n_bx else 0) < 0):
        raise ValueError("first_row is smaller than the model's largest lag")
    columns = [-u[rows - i] for i in range(1, n_a + 1)]
    columns += [e[rows - n_ke - j] for j in range(n_be)]
    columns += [x[rows - n_kx - j] for j in range(n_bx)]
    theta = np.linalg.lstsq(np.column_stack(columns), u[rows], rcond=None)[0]
    return np.r_[1.0, theta[:n_a]], theta[n_a : n_a + n_be], theta[n_a + n_be :]


def naive_simulate(e, x, a, b_e, b_x, n_ke: int, n_kx: int):
    """Output-error simulation ``u_hat = z^-n_ke B_e/A e + z^-n_kx B_x/A x`` (zero initial state)."""
    with np.errstate(all="ignore"):
        u_hat = signal.lfilter(np.r_[np.zeros(n_ke), b_e], a, e)
        if len(b_x):
            u_hat = u_hat + signal.lfilter(np.r_[np.zeros(n_kx), b_x], a, x)
    return u_hat


def naive_model(u, e, x, orders, first_row: int) -> dict:
    """Fit and score one model: coefficients, ``V`` and VAF on the second half.

    Returns
    -------
    dict
        ``a, b_e, b_x, V, VAF, stable`` (stability from ``numpy.roots``).
    """
    u = np.asarray(u, dtype=float)
    a, b_e, b_x = naive_fit(u, e, x, orders, first_row)
    u_hat = naive_simulate(e, x, a, b_e, b_x, int(orders[3]), int(orders[4]))
    half = u.shape[0] // 2
    with np.errstate(all="ignore"):
        err = u_hat[half:] - u[half:]
        V = float(np.mean(err**2))
        VAF = float((1.0 - np.sum(err**2) / np.sum(u[half:] ** 2)) * 100.0)
    stable = bool(np.all(np.abs(np.roots(a)) < 1.0)) if len(a) > 1 else True
    return dict(a=a, b_e=b_e, b_x=b_x, V=V, VAF=VAF, stable=stable)
