"""The grid of MISO ARX model orders and its model table.

The paper (Roggenkämper et al., Sec. II.D, Fig. 4) fits every combination of

========  =======  =========================================
order     default  meaning
========  =======  =========================================
``n_a``   1 ... 7  denominator order of A(q)
``n_be``  1 ... 8  number of coefficients of B_e(q)
``n_ke``  0 ... 12 delay (samples) of the error response
``n_bx``  0 ... 5  number of coefficients of B_x(q); 0: no output response
``n_kx``  0 ... 9  delay (samples) of the output response
========  =======  =========================================

which is 7 * 8 * 13 * 6 * 10 = 43,680 models, the count the paper reports. A model with
``n_bx = 0`` has no output response, so its ``n_kx`` has no meaning: the ten rows that differ
only in ``n_kx`` are one and the same fit (37,128 distinct fits in the default grid). The model
table keeps all rows, as the paper counts them, and marks the first row of each such set as the
``distinct`` one; ``fit`` gives every row the index of its distinct fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["ArxGrid", "n_parameters", "TABLE_DTYPE", "model_table"]


def _as_orders(name: str, values, minimum: int) -> tuple[int, ...]:
    out = tuple(sorted({int(v) for v in values}))
    if not out:
        raise ValueError(f"ArxGrid.{name} is empty; give at least one value")
    if out[0] < minimum:
        raise ValueError(f"ArxGrid.{name} must be >= {minimum}, got {out[0]}")
    return out


@dataclass(frozen=True)
class ArxGrid:
    """Ranges of the ARX orders to be fitted (full Cartesian product).

    Parameters
    ----------
    n_a, n_be, n_ke, n_bx, n_kx : iterable of int
        Values of each order. Duplicates are dropped and values sorted. ``n_a >= 0``,
        ``n_be >= 1``, ``n_bx >= 0``, delays ``>= 0``.

    Examples
    --------
    >>> ArxGrid().size
    43680
    >>> ArxGrid().n_distinct
    37128
    >>> ArxGrid(n_a=range(1, 4), n_be=range(1, 4), n_ke=range(0, 3),
    ...         n_bx=range(0, 3), n_kx=range(0, 3)).size
    243
    """

    n_a: tuple[int, ...] = tuple(range(1, 8))
    n_be: tuple[int, ...] = tuple(range(1, 9))
    n_ke: tuple[int, ...] = tuple(range(0, 13))
    n_bx: tuple[int, ...] = tuple(range(0, 6))
    n_kx: tuple[int, ...] = tuple(range(0, 10))

    def __post_init__(self):
        for name, minimum in (("n_a", 0), ("n_be", 1), ("n_ke", 0), ("n_bx", 0), ("n_kx", 0)):
            object.__setattr__(self, name, _as_orders(name, getattr(self, name), minimum))

    @property
    def size(self) -> int:
        """Number of models as the paper counts them (rows of the model table)."""
        return len(self.n_a) * len(self.n_be) * len(self.n_ke) * len(self.n_bx) * len(self.n_kx)

    @property
    def n_distinct(self) -> int:
        """Number of distinct fits (``n_bx = 0`` rows counted once over ``n_kx``)."""
        with_x = sum(1 for b in self.n_bx if b > 0) * len(self.n_kx)
        without_x = 1 if 0 in self.n_bx else 0
        return len(self.n_a) * len(self.n_be) * len(self.n_ke) * (with_x + without_x)

    @property
    def max_lag(self) -> int:
        """Largest lag any model of the grid uses: the first fitted row.

        ``max(n_a, n_ke + n_be - 1, n_kx + n_bx - 1)`` over the grid; the x term only counts
        for ``n_bx > 0``.
        """
        lag = max(max(self.n_a), max(self.n_ke) + max(self.n_be) - 1)
        if max(self.n_bx) > 0:
            lag = max(lag, max(self.n_kx) + max(self.n_bx) - 1)
        return lag

    @property
    def max_parameters(self) -> int:
        """Largest number of regression coefficients, ``n_a + n_be + n_bx``."""
        return max(self.n_a) + max(self.n_be) + max(self.n_bx)


def n_parameters(n_a, n_be, n_bx, n_ke, n_kx):
    """Number of free parameters ``d`` of a MISO ARX model (paper Eq. 7).

    ``d = n_a + n_be + n_bx + [n_ke > 0] + [n_kx > 0 and n_bx > 0]``: a nonzero delay counts
    as one parameter; the output-response delay only exists when there is an output response.

    Parameters
    ----------
    n_a, n_be, n_bx, n_ke, n_kx : int or array_like of int
        Model orders (broadcast against each other).

    Returns
    -------
    d : int or ndarray of int

    Examples
    --------
    >>> int(n_parameters(2, 3, 2, 5, 3))
    9
    >>> int(n_parameters(2, 3, 0, 5, 3))   # n_kx is meaningless without B_x
    6
    """
    n_a, n_be, n_bx, n_ke, n_kx = np.broadcast_arrays(*map(np.asarray, (n_a, n_be, n_bx, n_ke, n_kx)))
    d = n_a + n_be + n_bx + (n_ke > 0) + ((n_kx > 0) & (n_bx > 0))
    return d.astype(np.int64) if d.ndim else int(d)


TABLE_DTYPE = np.dtype(
    [
        ("n_a", np.int16),
        ("n_be", np.int16),
        ("n_bx", np.int16),
        ("n_ke", np.int16),
        ("n_kx", np.int16),
        ("d", np.int16),
        ("distinct", np.bool_),
        ("fit", np.int32),
        ("V", np.float64),
        ("VAF", np.float64),
        ("ln_V", np.float64),
        ("penalty", np.float64),
        ("stable", np.bool_),
        ("selectable", np.bool_),
    ]
)
"""Columns of the model table (one row per grid point, paper order).

``penalty = d ln(N) / N`` so that ``mbic = ln_V + c * penalty``; ``selectable`` is
``distinct & stable & isfinite(V)``: the rows the mBIC selection considers.
"""


def model_table(grid: ArxGrid) -> np.ndarray:
    """Empty model table of a grid with orders, ``d``, ``distinct`` and ``fit`` filled in.

    Rows are the Cartesian product in the order ``n_a, n_be, n_ke, n_bx, n_kx`` (last varies
    fastest). Numeric fit results (``V`` ...) are NaN / False until filled.

    Parameters
    ----------
    grid : ArxGrid

    Returns
    -------
    table : ndarray, dtype :data:`TABLE_DTYPE`, shape (grid.size,)
        A new array (a copy of the grid's template, built once per grid).
    """
    return _table_template(grid).copy()


@lru_cache(maxsize=8)
def _table_template(grid: ArxGrid) -> np.ndarray:
    mesh = np.meshgrid(grid.n_a, grid.n_be, grid.n_ke, grid.n_bx, grid.n_kx, indexing="ij")
    n_a, n_be, n_ke, n_bx, n_kx = (m.ravel() for m in mesh)
    table = np.zeros(grid.size, dtype=TABLE_DTYPE)
    table["n_a"], table["n_be"], table["n_ke"] = n_a, n_be, n_ke
    table["n_bx"], table["n_kx"] = n_bx, n_kx
    table["d"] = n_parameters(n_a, n_be, n_bx, n_ke, n_kx)
    # rows without output response are one fit for all n_kx: keep the first (smallest n_kx)
    table["distinct"] = (n_bx > 0) | (n_kx == grid.n_kx[0])
    first = np.flatnonzero(table["distinct"])
    # every row maps to its distinct fit: the distinct row at or before it in the same block
    table["fit"] = np.cumsum(table["distinct"]) - 1
    assert len(first) == grid.n_distinct
    for name in ("V", "VAF", "ln_V", "penalty"):
        table[name] = np.nan
    table.setflags(write=False)
    return table
