"""A single identified MISO ARX operator model (paper Eqs. 1-4).

``A(q) u(k) = B_e(q) e(k - n_ke) + B_x(q) x(k - n_kx) + w(k)`` with
``A = 1 + a_1 q^-1 + ... + a_na q^-na``, ``B_e = b_e0 + ... + b_e(n_be-1) q^-(n_be-1)`` and
``B_x`` likewise (``n_bx = 0``: no output response).

Sign convention. The project writes the operator as ``u = H_pe e - H_px x`` (a positive
``H_px`` opposes the controlled-element output, as in the paper's block diagrams). The ARX
model adds ``+B_x x``, so in operator convention

    H_pe(z) = z^-n_ke B_e(z) / A(z),        H_px(z) = -z^-n_kx B_x(z) / A(z).

:meth:`ArxModel.frequency_response` returns both in that convention; the coefficient arrays
``b_e``, ``b_x`` are the raw ARX coefficients of Eq. (1).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = ["ArxModel", "polynomial_response"]


def polynomial_response(coefficients, omega_rad_s, dt_s: float, delay: int = 0) -> np.ndarray:
    """``z^-delay * sum_j c_j z^-j`` at ``z = exp(j omega dt)``.

    Parameters
    ----------
    coefficients : (n,) array_like
        ``c_0, c_1, ...`` (coefficients of ``z^0, z^-1, ...``).
    omega_rad_s : array_like
        Angular frequencies, rad/s.
    dt_s : float
        Sample time, s.
    delay : int, optional
        Extra delay in samples.

    Returns
    -------
    ndarray of complex, shape of ``omega_rad_s``
    """
    w = np.exp(-1j * np.asarray(omega_rad_s, dtype=float) * dt_s)  # z^-1
    c = np.asarray(coefficients, dtype=float)
    return w**delay * np.polyval(c[::-1], w) if c.size else np.zeros_like(w)


@dataclass(frozen=True, eq=False)
class ArxModel:
    """An identified MISO ARX model and its fit quality.

    Attributes
    ----------
    n_a, n_be, n_bx, n_ke, n_kx : int
        Orders and delays (samples at ``fs_hz``). Without output response (``n_bx = 0``)
        ``n_kx`` has no meaning.
    a : ndarray, shape (n_a + 1,)
        Denominator ``[1, a_1, ..., a_na]`` (scipy.signal convention, powers of ``z^-1``).
    b_e : ndarray, shape (n_be,)
        ``b_e0 ...`` of ``B_e``.
    b_x : ndarray, shape (n_bx,)
        ``b_x0 ...`` of ``B_x`` (raw ARX sign, ``+B_x x`` in Eq. 1).
    V : float
        Mean squared output-error simulation error on the second half (Eq. 6).
    VAF : float
        Variance accounted for on the second half, percent (Eq. 8).
    d : int
        Number of free parameters (Eq. 7).
    stable : bool
        All roots of ``A`` strictly inside the unit circle.
    fs_hz : float
        Sample rate of the model, Hz (25 for :func:`hoexp.analysis.identify`).
    """

    n_a: int
    n_be: int
    n_bx: int
    n_ke: int
    n_kx: int
    a: np.ndarray
    b_e: np.ndarray
    b_x: np.ndarray
    V: float
    VAF: float
    d: int
    stable: bool
    fs_hz: float

    @property
    def has_output_response(self) -> bool:
        """True if the model has an output response ``H_px`` (``n_bx > 0``)."""
        return self.n_bx > 0

    @property
    def dt_s(self) -> float:
        """Sample time, s."""
        return 1.0 / self.fs_hz

    @property
    def orders(self) -> tuple[int, int, int, int, int]:
        """``(n_a, n_be, n_bx, n_ke, n_kx)``, the paper's legend order (Fig. 7)."""
        return (self.n_a, self.n_be, self.n_bx, self.n_ke, self.n_kx)

    def frequency_response(self, omega_rad_s):
        """Operator responses at ``z = exp(j omega T)``, convention ``u = H_pe e - H_px x``.

        Parameters
        ----------
        omega_rad_s : array_like
            Angular frequencies, rad/s.

        Returns
        -------
        H_pe, H_px : ndarray of complex
            ``z^-n_ke B_e / A`` and ``-z^-n_kx B_x / A`` (zeros without output response).
        """
        A = polynomial_response(self.a, omega_rad_s, self.dt_s)
        H_pe = polynomial_response(self.b_e, omega_rad_s, self.dt_s, self.n_ke) / A
        H_px = -polynomial_response(self.b_x, omega_rad_s, self.dt_s, self.n_kx) / A
        return H_pe, H_px

    def transfer_functions(self):
        """Operator responses as ``scipy.signal.dlti`` (convention ``u = H_pe e - H_px x``).

        Returns
        -------
        H_pe, H_px : scipy.signal.dlti
            Numerators and denominators in powers of ``z^-1`` padded to equal length.
        """
        n = max(self.n_ke + self.n_be, self.n_kx + self.n_bx, self.n_a + 1)
        den = np.zeros(n)
        den[: self.n_a + 1] = self.a
        num_e = np.zeros(n)
        num_e[self.n_ke : self.n_ke + self.n_be] = self.b_e
        num_x = np.zeros(n)
        num_x[self.n_kx : self.n_kx + self.n_bx] = -self.b_x
        with warnings.catch_warnings():  # leading zeros (delays) trigger BadCoefficients
            warnings.simplefilter("ignore", signal.BadCoefficients)
            return signal.dlti(num_e, den, dt=self.dt_s), signal.dlti(num_x, den, dt=self.dt_s)

    def simulate(self, e, x):
        """Output-error simulation ``u_hat`` from ``e`` and ``x`` (zero initial conditions).

        Parameters
        ----------
        e, x : (T,) array_like
            Inputs at ``fs_hz``.

        Returns
        -------
        u_hat : (T,) ndarray
        """
        e = np.asarray(e, dtype=float)
        x = np.asarray(x, dtype=float)
        u_hat = signal.lfilter(np.r_[np.zeros(self.n_ke), self.b_e], self.a, e)
        if self.n_bx:
            u_hat = u_hat + signal.lfilter(np.r_[np.zeros(self.n_kx), self.b_x], self.a, x)
        return u_hat

    def __repr__(self) -> str:
        return (
            f"ArxModel(orders(n_a, n_be, n_bx, n_ke, n_kx)={self.orders}, d={self.d}, "
            f"V={self.V:.4g}, VAF={self.VAF:.2f}%, stable={self.stable}, fs_hz={self.fs_hz:g})"
        )
