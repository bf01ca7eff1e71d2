"""Steppable discrete-time building blocks with explicit state and a leading batch axis.

Every block here advances by one tick per :meth:`step` call and keeps its state in plain
arrays of shape ``(batch, ...)``, so one object steps one run or many independent
realizations at once (Monte Carlo) with the same code.

:func:`tf2ss` and :func:`c2d` are ``scipy.signal.tf2ss`` and ``scipy.signal.cont2discrete`` (zoh,
foh) operation for operation, so their results are the same to the bit (tests/unit/test_lti_conversion.py
checks them against scipy.signal), without importing ``scipy.signal`` (about 0.5-0.9 s of every
command's start-up: it imports ``scipy.stats``).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.linalg import block_diag, expm


@numba.njit(cache=True)
def _lti_step(xu, m, n, u):  # pragma: no cover - compiled
    """[x, u] <- [[A^T, C^T], [B^T, D^T]] product for every batch row; returns y.

    A compiled loop: for the 2-5 state blocks of the tick it is ~4x faster than numpy's
    per-call overhead, which dominates at batch sizes of one.
    """
    b, width = xu.shape
    cols = m.shape[1]
    r = np.empty((b, cols))
    for i in range(b):
        for q in range(width - n):
            xu[i, n + q] = u[i, q]
        for j in range(cols):
            acc = 0.0
            for q in range(width):
                acc += xu[i, q] * m[q, j]
            r[i, j] = acc
        for j in range(n):
            xu[i, j] = r[i, j]
    return r[:, n:]


def c2d(a, b, c, d, dt_s: float, method: str = "zoh"):
    """Discretise a continuous state-space model (A, B, C, D) with sample time `dt_s`.

    Parameters
    ----------
    a, b, c, d : array_like
        Continuous-time state-space matrices.
    dt_s : float
        Sample time, s.
    method : {'zoh', 'foh'}
        Zero-order hold (input constant over a tick: exact for a held stick command) or
        first-order hold (input linear between samples: accurate for smooth sampled signals).

    Returns
    -------
    tuple of ndarray
        Discrete (Ad, Bd, Cd, Dd).
    """
    a, b, c, d = np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(c), np.atleast_2d(d)
    n, m = a.shape[0], b.shape[1]
    if method == "zoh":  # scipy.signal.cont2discrete(method="zoh"), step by step
        em_upper = np.hstack((a, b))
        em_lower = np.hstack((np.zeros((m, n)), np.zeros((m, m))))
        ms = expm(dt_s * np.vstack((em_upper, em_lower)))[:n, :]
        return ms[:, 0:n], ms[:, n:], c, d
    if method == "foh":  # scipy.signal.cont2discrete(method="foh"), step by step
        em_upper = block_diag(np.block([a, b]) * dt_s, np.eye(m))
        em_lower = np.zeros((m, n + 2 * m))
        ms = expm(np.block([[em_upper], [em_lower]]))
        ms11, ms12, ms13 = ms[:n, 0:n], ms[:n, n : n + m], ms[:n, n + m :]
        return ms11, ms12 - ms13 + ms11 @ ms13, c, d + c @ ms13
    raise ValueError(f"Unknown transformation method '{method}'")


def tf2ss(num, den):
    """Controller canonical state space of a single-input single-output transfer function.

    ``scipy.signal.tf2ss`` for a one-dimensional numerator, operation for operation (leading
    numerator coefficients with ``|b| <= 1e-14`` are dropped, as ``scipy.signal.normalize``
    does, but without its ``BadCoefficients`` warning).

    Parameters
    ----------
    num, den : array_like
        Numerator and denominator coefficients in descending powers of s (``len(num) <= len(den)``).

    Returns
    -------
    A, B, C, D : ndarray
        The state-space matrices (2-D).
    """
    den = np.atleast_1d(np.asarray(den))
    num = np.asarray(num)
    if den.ndim != 1 or num.ndim != 1:
        raise ValueError("tf2ss here takes one numerator and one denominator, both one-dimensional")
    if np.all(den == 0):
        raise ValueError("Denominator must have at least on nonzero element.")
    first = 0
    for value in den:
        if value != 0.0:
            break
        first += 1
    den = den[first:]
    num = np.atleast_2d(num)
    num, den = num / den[0], den / den[0]
    leading = 0
    for j in range(num.shape[-1]):
        if np.all(np.abs(num[:, j]) <= 1e-14):
            leading += 1
        else:
            break
    if leading:
        num = num[:, min(leading, num.shape[1] - 1) :]
    num = np.asarray([num[0, :]], num.dtype)
    m_len, k_len = num.shape[1], len(den)
    if m_len > k_len:
        raise ValueError("Improper transfer function. `num` is longer than `den`.")
    if m_len == 0 or k_len == 0:  # null system
        return np.array([], float), np.array([], float), np.array([], float), np.array([], float)
    num = np.hstack((np.zeros((num.shape[0], k_len - m_len), dtype=num.dtype), num))
    d = np.atleast_2d(num[:, 0])
    if k_len == 1:
        d = d.reshape(num.shape)
        return np.zeros((1, 1)), np.zeros((1, d.shape[1])), np.zeros((d.shape[0], 1)), d
    a = np.r_[-np.array([den[1:]]), np.eye(k_len - 2, k_len - 1)]
    b = np.eye(k_len - 1, 1)
    c = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return a, b, c, d.reshape((c.shape[0], b.shape[1]))


def zoh_exact(a, b, dt_s: float):
    """Exact ZOH discretisation via the block matrix exponential (Van Loan).

    Returns ``(Ad, Bd)`` with ``Ad = expm(A dt)`` and ``Bd = int_0^dt expm(A s) ds B``.
    """
    a = np.atleast_2d(np.asarray(a, float))
    b = np.asarray(b, float).reshape(a.shape[0], -1)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


class DiscreteLTI:
    """x[k+1] = Ad x[k] + Bd u[k],  y[k] = Cd x[k] + Dd u[k], for a batch of systems.

    Parameters
    ----------
    ad, bd, cd, dd : array_like
        Discrete state-space matrices (shared by every batch member).
    batch : int
        Number of independent systems stepped together.
    input_gain : array_like, optional
        Per-member gain on the input, shape ``(batch,)`` (for example the remnant intensity K_n).
    """

    def __init__(self, ad, bd, cd, dd, batch: int = 1, input_gain=None):
        self.ad = np.atleast_2d(np.asarray(ad, float))
        self.bd = np.atleast_2d(np.asarray(bd, float))
        self.cd = np.atleast_2d(np.asarray(cd, float))
        self.dd = np.atleast_2d(np.asarray(dd, float))
        self.batch = batch
        self.input_gain = None if input_gain is None else np.broadcast_to(np.asarray(input_gain, float), (batch,))
        n, m = self.ad.shape[0], self.bd.shape[1]
        # One product per tick: [x, u] @ [[A^T, C^T], [B^T, D^T]] gives [x_next, y].
        self._m = np.block([[self.ad.T, self.cd.T], [self.bd.T, self.dd.T]])
        self._xu = np.zeros((batch, n + m))
        self._n = n

    @property
    def n_states(self) -> int:
        return self.ad.shape[0]

    @property
    def state(self) -> np.ndarray:
        """The state x[k], shape (batch, n_states) (a view: copy it to keep it)."""
        return self._xu[:, : self._n]

    @state.setter
    def state(self, value) -> None:
        self._xu[:, : self._n] = value

    def reset(self) -> None:
        self._xu[...] = 0.0

    def output(self) -> np.ndarray:
        """y[k] for a zero input (the part of the output the state alone determines)."""
        return self.state @ self.cd.T

    def step(self, u) -> np.ndarray:
        """Advance one tick with input `u` (shape ``(batch,)`` or ``(batch, n_inputs)``).

        Returns the output y[k] (shape ``(batch, n_outputs)``) computed from the state
        before the update and the input `u` = u[k].
        """
        u = np.asarray(u, np.float64).reshape(self.batch, -1)
        if self.input_gain is not None:
            u = u * self.input_gain[:, None]
        return _lti_step(self._xu, self._m, self._n, u)

    def frequency_response(self, omega_rad_s, dt_s: float) -> np.ndarray:
        """Frequency response C (zI - A)^-1 B + D at z = exp(j omega dt), shape (n_omega, ny, nu)."""
        z = np.exp(1j * np.asarray(omega_rad_s, float).ravel() * dt_s)
        lhs = z[:, None, None] * np.eye(self.n_states) - self.ad
        rhs = np.broadcast_to(self.bd.astype(complex), (z.size,) + self.bd.shape)
        return self.cd @ np.linalg.solve(lhs, rhs) + self.dd


class FractionalDelay:
    """Delay a sampled signal by `delay_s`, exact to the tick or better.

    An integer number of ticks is a pure shift; a fractional remainder is interpolated
    linearly between the two neighbouring samples (exact for signals linear between
    samples, as the first-order-hold pilot filters assume).

    Parameters
    ----------
    delay_s : float
        Delay, s (>= 0).
    dt_s : float
        Tick period, s.
    batch : int or tuple of int
        Shape of the signal delayed (number of signals, or e.g. ``(batch, 3)``).
    """

    def __init__(self, delay_s: float, dt_s: float, batch: int | tuple = 1):
        if delay_s < 0:
            raise ValueError(f"delay_s must be >= 0, got {delay_s}")
        ticks = delay_s / dt_s
        self.whole = int(np.floor(ticks + 1e-9))
        self.frac = max(ticks - self.whole, 0.0)
        if self.frac < 1e-9:
            self.frac = 0.0
        self.batch = batch
        self.length = self.whole + 2
        self.buffer = np.zeros((self.length,) + (batch if isinstance(batch, tuple) else (batch,)))
        self.head = 0  # index where the current sample is written

    def reset(self) -> None:
        self.buffer[...] = 0.0
        self.head = 0

    def step(self, value) -> np.ndarray:
        """Push the sample of tick k and return the delayed value at tick k, shape (batch,)."""
        self.buffer[self.head] = value
        i0 = (self.head - self.whole) % self.length
        out = self.buffer[i0]
        if self.frac:
            out = (1.0 - self.frac) * out + self.frac * self.buffer[(i0 - 1) % self.length]
        else:
            out = out.copy()
        self.head = (self.head + 1) % self.length
        return out

    def frequency_response(self, omega_rad_s, dt_s: float) -> np.ndarray:
        """Response z^-whole ((1 - frac) + frac z^-1) at z = exp(j omega dt)."""
        z = np.exp(1j * np.asarray(omega_rad_s, float) * dt_s)
        return z ** (-self.whole) * ((1.0 - self.frac) + self.frac / z)
