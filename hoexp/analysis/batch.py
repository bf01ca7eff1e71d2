"""Fast fit and simulation of every model of an ARX grid on one dataset.

The method is the paper's (Sec. II.D); only the arithmetic is shared between models:

1. One regressor matrix ``Phi`` holds every lag any model uses: ``u(k-1..k-NA)``,
   ``e(k-0..k-LE)``, ``x(k-0..k-LX)`` (zero before the window).
2. All models are fitted on the same rows ``k = max_lag .. n//2 - 1`` (first half). One QR
   ``[Phi | u] = Q R`` of those rows; a model with column set S solves
   ``(R_S^T R_S) theta = R_S^T r_u``. The normal matrices are principal sub-matrices of
   ``G = R^T R``; one Cholesky factor per *family* (models differing only in ``n_a``, u lags
   ordered last) serves all its members, and one refinement step with the residual computed
   from ``R`` (corrected semi-normal equations) restores QR accuracy.
3. Every model is simulated over the whole window (output error, zero initial conditions).
   Models sharing the delays ``(n_ke, n_kx)`` share their FIR regressors: one matrix product per
   time block gives all their FIR parts, a compiled recursion applies ``1/A`` to all of them.
4. ``V`` is the mean squared simulation error over the second half.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hoexp.analysis import _kernels
from hoexp.analysis.grid import ArxGrid

__all__ = [
    "RegressorLayout",
    "lagged",
    "regressors",
    "GridFit",
    "fit_grid",
    "simulate_grid",
    "time_block",
    "TIME_BLOCKS",
]

TIME_BLOCKS = (16, 64, 256)
"""Samples per FIR block of the simulation that :func:`time_block` chooses from: one matrix
product (block x taps) @ (taps x models) per block, then the recursion over it. Any multiple of
the recursion's four rows per pass gives the same sums bit for bit (``tests/unit/test_arx.py``),
so the block is a speed setting only, and the fastest differs by machine: simulation of the paper
grid 336 ms with 16, 637 ms with 64 on a Zen 1 EPYC (OpenBLAS runs these shapes at 5.9 GFLOP/s
with 16 rows, 3.2 with 64); 83.5 ms with 16, 70.5 with 64, 67.8 with 256 on a Zen 5 EPYC
(AVX-512); a Zen 3 EPYC ran 64 best of 32, 64, 128, 256."""


@lru_cache(maxsize=1)
def time_block() -> int:
    """The fastest of :data:`TIME_BLOCKS` on this machine, measured once per process.

    Each block simulates a group of the paper grid's shape (2,048 samples, 13 FIR taps, 7
    poles, 280 models; ~1/143 of a dataset's simulation) three times; the least time wins.
    Takes a few milliseconds; the choice changes no result (see :data:`TIME_BLOCKS`).
    """
    import time

    rng = np.random.default_rng(0)
    T, taps, models = 2048, 13, 280
    phi = rng.standard_normal((T, taps))
    coef = 0.1 * rng.standard_normal((taps, models))
    a = np.zeros((_kernels._TAPS, models))  # every tap is computed; zero keeps the outputs finite
    cnt = np.full(_kernels._TAPS, models, dtype=np.int64)
    u, err = rng.standard_normal(T), np.empty(models)
    best = {}
    for _ in range(3):
        for block in TIME_BLOCKS:
            t0 = time.perf_counter()
            _kernels.simulate_group(phi, coef, a, cnt, u, T // 2, block, err)
            best[block] = min(best.get(block, np.inf), time.perf_counter() - t0)
    return min(TIME_BLOCKS, key=best.__getitem__)


def lagged(s: np.ndarray, lags) -> np.ndarray:
    """Columns ``s(k - lag)`` for each lag, zero where ``k - lag < 0``.

    Parameters
    ----------
    s : (T,) array_like
    lags : iterable of int >= 0

    Returns
    -------
    out : (T, len(lags)) ndarray
    """
    s = np.asarray(s, dtype=float)
    lags = list(lags)
    out = np.zeros((s.shape[0], len(lags)))
    for j, lag in enumerate(lags):
        out[lag:, j] = s[: s.shape[0] - lag] if lag else s
    return out


@dataclass(frozen=True)
class RegressorLayout:
    """Column layout of the shared regressor ``[u lags 1..n_u | e lags 0..l_e | x lags 0..l_x]``."""

    n_u: int
    l_e: int
    l_x: int  # -1: no x columns

    @classmethod
    def of(cls, grid: ArxGrid) -> RegressorLayout:
        l_x = max(grid.n_kx) + max(grid.n_bx) - 1 if max(grid.n_bx) > 0 else -1
        return cls(max(grid.n_a), max(grid.n_ke) + max(grid.n_be) - 1, l_x)

    @property
    def n_columns(self) -> int:
        return self.n_u + self.l_e + 1 + self.l_x + 1

    def u(self, lag):
        """Column of ``u(k - lag)``, ``lag >= 1``."""
        return np.asarray(lag) - 1

    def e(self, lag):
        """Column of ``e(k - lag)``."""
        return self.n_u + np.asarray(lag)

    def x(self, lag):
        """Column of ``x(k - lag)``."""
        return self.n_u + self.l_e + 1 + np.asarray(lag)


def regressors(u, e, x, layout: RegressorLayout) -> np.ndarray:
    """The shared regressor matrix over the whole window, shape (T, layout.n_columns)."""
    return np.hstack(
        [
            lagged(u, range(1, layout.n_u + 1)),
            lagged(e, range(layout.l_e + 1)),
            lagged(x, range(layout.l_x + 1)),
        ]
    )


@dataclass(frozen=True)
class GridFit:
    """Coefficients of the distinct fits of a grid (row ``i`` = fit index ``i``).

    Attributes
    ----------
    n_a, n_be, n_bx, n_ke, n_kx : (F,) ndarray of int
        Orders (``n_kx`` of a fit without output response is the grid's first value).
    a : (F, max n_a) ndarray
        ``a_1 .. a_na`` zero-padded (``A = 1 + a_1 q^-1 + ...``).
    b_e : (F, max n_be) ndarray
    b_x : (F, max n_bx) ndarray
    first_row, n_fit_rows : int
        Fitted samples ``first_row .. first_row + n_fit_rows - 1``.
    """

    n_a: np.ndarray
    n_be: np.ndarray
    n_bx: np.ndarray
    n_ke: np.ndarray
    n_kx: np.ndarray
    a: np.ndarray
    b_e: np.ndarray
    b_x: np.ndarray
    first_row: int
    n_fit_rows: int
    grid: ArxGrid | None = None
    """The grid fitted (its simulation groups are then built once per grid, not per call)."""


def _frozen(*arrays) -> None:
    """Make `arrays` read-only (a cached grid plan is shared by every dataset of the grid)."""
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class _GridPlan:
    """What the fit and the simulation of a grid need besides the data (built once per grid).

    ``orders``: ``n_a, n_be, n_bx, n_ke, n_kx`` of the distinct fits (fit index order). Families
    (fits differing only in ``n_a``): ``fam_order`` (F/n_na, n_na) fit indices, ``cols`` their
    regressor columns, ``fam_be``/``fam_bx``. Simulation groups (fits sharing ``(n_ke, n_kx)``,
    ``n_a`` descending): ``sim_order`` fit indices, ``starts``, and per group ``n_ke``, ``n_kx``,
    ``with_x``. All arrays are read-only.
    """

    orders: tuple
    fam_order: np.ndarray
    cols: np.ndarray
    fam_be: np.ndarray
    fam_bx: np.ndarray
    na_values: np.ndarray
    sim_order: np.ndarray
    starts: np.ndarray
    group_ke: np.ndarray
    group_kx: np.ndarray
    group_x: np.ndarray


@lru_cache(maxsize=8)
def _plan(grid: ArxGrid) -> _GridPlan:
    from hoexp.analysis.grid import model_table

    rows = model_table(grid)
    rows = rows[rows["distinct"]]
    n_a, n_be, n_bx, n_ke, n_kx = (rows[k].astype(np.int64) for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx"))
    layout = RegressorLayout.of(grid)
    na_values = np.asarray(grid.n_a, dtype=np.int64)
    # families: fits that differ only in n_a; table order has n_a slowest, so sort it last
    fam_order = np.lexsort((n_a, n_kx, n_bx, n_be, n_ke)).reshape(-1, len(na_values))
    head = fam_order[:, 0]
    fam_be, fam_bx, fam_ke, fam_kx = n_be[head], n_bx[head], n_ke[head], n_kx[head]
    p_max = max(grid.n_be) + max(grid.n_bx) + max(grid.n_a)
    cols = np.full((len(head), max(p_max, 1)), -1, dtype=np.int64)
    j = np.arange(cols.shape[1])
    e_part = j[None, :] < fam_be[:, None]
    x_part = (j[None, :] >= fam_be[:, None]) & (j[None, :] < (fam_be + fam_bx)[:, None])
    u_part = (j[None, :] >= (fam_be + fam_bx)[:, None]) & (j[None, :] < (fam_be + fam_bx)[:, None] + max(grid.n_a))
    cols = np.where(e_part, layout.e(fam_ke[:, None] + j[None, :]), cols)
    cols = np.where(x_part, layout.x(fam_kx[:, None] + j[None, :] - fam_be[:, None]), cols)
    cols = np.where(u_part, layout.u(1 + j[None, :] - (fam_be + fam_bx)[:, None]), cols)
    sim = _sim_groups(n_a, n_bx, n_ke, n_kx)
    _frozen(n_a, n_be, n_bx, n_ke, n_kx, fam_order, cols, fam_be, fam_bx, na_values, *sim)
    orders = (n_a, n_be, n_bx, n_ke, n_kx)
    return _GridPlan(orders, fam_order, cols, fam_be, fam_bx, na_values, *sim)


def _sim_groups(n_a, n_bx, n_ke, n_kx):
    """Simulation groups: fits that share ``(n_ke, n_kx)`` [or ``n_ke`` alone, without output
    response]; within a group ``n_a`` descends, so the fits with ``n_a > i`` are a prefix of its
    columns. Returns ``sim_order, starts, group_ke, group_kx, group_x``."""
    has_x = n_bx > 0
    key = n_ke * (n_kx.max() + 2) + np.where(has_x, n_kx + 1, 0)
    sim_order = np.lexsort((-n_a, key))
    starts = np.r_[0, np.flatnonzero(np.diff(key[sim_order])) + 1, len(sim_order)].astype(np.int64)
    head = sim_order[starts[:-1]]
    return sim_order, starts, n_ke[head], n_kx[head], has_x[head]


def _qr_factor(u, e, x, layout: RegressorLayout, k0: int, k1: int) -> np.ndarray:
    """``R`` of the QR of ``[Phi | u]`` on the fit rows ``k0 .. k1-1``: upper triangular, one row and
    column per regressor and the regressand last."""
    phi = regressors(u, e, x, layout)
    return np.linalg.qr(np.column_stack([phi[k0:k1], u[k0:k1]]), mode="r")


def fit_grid(u, e, x, grid: ArxGrid, table: np.ndarray, *, n_refine: int = 1) -> GridFit:
    """Least-squares fit of every distinct model of ``grid`` on the first half of the window.

    Parameters
    ----------
    u, e, x : (T,) ndarray
        Signals at the identification rate.
    grid : ArxGrid
    table : ndarray
        Model table of ``grid`` (:func:`hoexp.analysis.grid.model_table`).
    n_refine : int, optional
        Refinement steps (see :func:`hoexp.analysis._kernels.fit_families`).

    Returns
    -------
    GridFit
    """
    T = u.shape[0]
    layout = RegressorLayout.of(grid)
    k0, k1 = grid.max_lag, T // 2
    n_rows = k1 - k0
    if n_rows <= grid.max_parameters:
        raise ValueError(
            f"{T} samples give {n_rows} fit rows (first half from the largest lag {k0}); "
            f"the grid needs more than {grid.max_parameters}"
        )
    if len(table) != grid.size:
        raise ValueError(f"table has {len(table)} rows, the grid {grid.size}: give model_table(grid)")
    R = _qr_factor(u, e, x, layout, k0, k1)
    G = R.T @ R

    plan = _plan(grid)
    n_a, n_be, n_bx, n_ke, n_kx = plan.orders
    F = len(n_a)
    a = np.zeros((F, max(grid.n_a)))
    b_e = np.zeros((F, max(grid.n_be)))
    b_x = np.zeros((F, max(grid.n_bx)))
    p0 = plan.fam_be + plan.fam_bx
    fam = (plan.cols, p0, plan.na_values, plan.fam_order, int(n_refine), a, b_e, b_x, plan.fam_be, plan.fam_bx)
    _kernels.fit_families(G, R, *fam)
    return GridFit(n_a, n_be, n_bx, n_ke, n_kx, a, b_e, b_x, k0, n_rows, grid)


def simulate_grid(u, e, x, fit: GridFit, *, block: int | None = None) -> np.ndarray:
    """Sum of squared output-error simulation errors over the second half, per fit.

    Every model is simulated over the whole window from the measured ``e`` and ``x`` with
    zero initial conditions; the error is summed over samples ``T//2 .. T-1``.

    Parameters
    ----------
    u, e, x : (T,) ndarray
        Signals at the identification rate.
    fit : GridFit
    block : int, optional
        Samples per time block, a multiple of 4 (default: :func:`time_block`); speed only.

    Returns
    -------
    sse : (F,) ndarray
        NaN or inf for models whose simulation diverges.
    """
    T = u.shape[0]
    if fit.grid is not None:
        plan = _plan(fit.grid)
        groups = (plan.sim_order, plan.starts, plan.group_ke, plan.group_kx, plan.group_x)
    else:
        groups = _sim_groups(fit.n_a, fit.n_bx, fit.n_ke, fit.n_kx)
    l_e = int((fit.n_ke + fit.b_e.shape[1]).max())
    l_x = int((fit.n_kx + fit.b_x.shape[1]).max())
    sse = np.empty(len(fit.n_a))
    inputs = (lagged(e, range(l_e)), lagged(x, range(l_x)))
    block = time_block() if block is None else int(block)
    if block <= 0 or block % _kernels._ROWS:
        raise ValueError(f"block {block}: a positive multiple of {_kernels._ROWS} samples")
    _kernels.simulate_all(*inputs, *groups, fit.a, fit.b_e, fit.b_x, fit.n_a, u, T // 2, block, sse)
    return sse
