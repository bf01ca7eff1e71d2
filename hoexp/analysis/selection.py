"""Model selection with the modified BIC (paper Eq. 5) and its exact dependence on ``c``.

For every model ``m``, ``mbic_m(c) = ln V_m + c * d_m ln(N) / N`` is a straight line in ``c``
with intercept ``ln V_m`` and slope ``d_m ln(N) / N``. The model selected for a given ``c`` is
the line lowest at ``c``, so the selection over all ``c >= 0`` is the *lower envelope* of the
lines: a finite sequence of intervals ``[c_i, c_{i+1})``, each with one selected model, along
which ``d`` decreases. The critical ``c`` (paper Fig. 8) is the right end of the last interval
whose model has an output response.

Ties (two models with exactly equal mBIC) are resolved toward the smaller ``d`` and then the
lower row index: at a breakpoint ``c_i`` itself the model of ``[c_i, c_{i+1})`` is selected.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mbic", "penalty_slope", "lower_envelope", "critical_c_of"]


def penalty_slope(d, N):
    """Model-complexity term per unit ``c``: ``d ln(N) / N``.

    Parameters
    ----------
    d : int or array_like
        Number of free parameters (Eq. 7).
    N : int
        Number of samples of the evaluation (second) half.
    """
    return np.asarray(d, dtype=float) * np.log(N) / N


def mbic(V, d, N, c):
    """Modified Bayesian information criterion ``ln V + c d ln(N) / N`` (paper Eq. 5).

    Parameters
    ----------
    V : float or array_like
        Mean squared output-error simulation error (Eq. 6).
    d : int or array_like
        Number of free parameters (Eq. 7).
    N : int
        Number of samples ``V`` was averaged over.
    c : float or array_like
        Complexity penalty factor (``c = 1``: the conventional BIC).

    Returns
    -------
    float or ndarray
        Broadcast over ``V``, ``d`` and ``c``.

    Examples
    --------
    >>> round(float(mbic(0.5, 6, 1024, 3.0)), 6)
    -0.571305
    """
    return np.log(V) + np.asarray(c, dtype=float) * penalty_slope(d, N)


def lower_envelope(intercept, slope, valid=None):
    """Lower envelope over ``c >= 0`` of the lines ``intercept + c * slope``.

    Exact (no sampling of ``c``): only the lowest line of each slope can ever be lowest, and
    from the line lowest at ``c_i`` the next one is the line of smaller slope that crosses it
    first. ``O(S^2)`` in the number ``S`` of distinct slopes (at most ~20 for an ARX grid).

    Parameters
    ----------
    intercept, slope : (M,) array_like
        Lines; ``slope >= 0``.
    valid : (M,) bool array_like, optional
        Lines to consider (default: all with finite intercept and slope).

    Returns
    -------
    c_start : (K,) ndarray
        Left ends of the envelope intervals, ``c_start[0] = 0``, strictly increasing; the
        interval ``k`` is ``[c_start[k], c_start[k+1])``, the last one reaches to infinity.
    index : (K,) ndarray of int
        Index of the selected line on each interval. Empty arrays if no line is valid.

    Examples
    --------
    >>> lower_envelope([0.0, 0.5, 2.0], [3.0, 1.0, 0.0])
    (array([0.  , 0.25, 1.5 ]), array([0, 1, 2]))
    """
    alpha = np.asarray(intercept, dtype=float)
    beta = np.asarray(slope, dtype=float)
    ok = np.isfinite(alpha) & np.isfinite(beta)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    if np.any(beta[ok] < 0):
        raise ValueError("lower_envelope needs slopes >= 0")
    cand = np.flatnonzero(ok)
    if cand.size == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    # lowest intercept per slope, ties to the lower index (argmin: the first of equal minima)
    a_c, b_c = alpha[cand], beta[cand]
    best = np.array(
        [cand[m[np.argmin(a_c[m])]] for m in (np.flatnonzero(b_c == s) for s in np.unique(b_c))],
        dtype=np.int64,
    )  # ascending slopes; a handful of them (one per d)
    a, b = alpha[best], beta[best]

    # line lowest at c = 0 (ties: smaller slope)
    cur = int(np.flatnonzero(a == a.min())[0])
    c_cur = 0.0
    starts, idx = [0.0], [cur]
    while cur > 0:
        j = np.arange(cur)  # lines of smaller slope
        cross = (a[j] - a[cur]) / (b[cur] - b[j])
        cross = np.maximum(cross, c_cur)  # rounding: never step back
        c_next = cross.min()
        nxt = int(j[np.flatnonzero(cross == c_next)[0]])  # ties: smallest slope
        if c_next == c_cur:
            idx[-1] = nxt
        else:
            starts.append(float(c_next))
            idx.append(nxt)
        cur, c_cur = nxt, c_next
    return np.asarray(starts), best[np.asarray(idx)]


def critical_c_of(c_start, has_output_response) -> float:
    """Smallest ``c`` above which no selected model has an output response.

    Parameters
    ----------
    c_start : (K,) array_like
        Envelope interval starts (:func:`lower_envelope`).
    has_output_response : (K,) bool array_like
        Whether the model of each interval has ``n_bx > 0``.

    Returns
    -------
    float
        ``inf`` if the model selected as ``c -> inf`` has an output response; 0 if no model
        with an output response is selected for any ``c >= 0`` (or nothing is selectable).
    """
    flags = np.asarray(has_output_response, dtype=bool)
    hits = np.flatnonzero(flags)
    if hits.size == 0:
        return 0.0
    last = hits[-1]
    return float("inf") if last == flags.size - 1 else float(np.asarray(c_start)[last + 1])
