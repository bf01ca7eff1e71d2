"""Resampling of measurement windows to the identification rate (paper Sec. II.D: 25 Hz)."""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["IDENTIFICATION_RATE_HZ", "decimation_factor", "resample"]

IDENTIFICATION_RATE_HZ = 25.0
"""Sample rate of the ARX identification, Hz (paper: 100 Hz recordings resampled to 25 Hz)."""


def decimation_factor(fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> int:
    """Integer factor ``fs_hz / fs_out_hz``.

    Raises
    ------
    ValueError
        If the ratio is not a positive integer (within 1e-9).
    """
    fs_hz, fs_out_hz = float(fs_hz), float(fs_out_hz)
    if not (np.isfinite(fs_hz) and fs_hz > 0 and fs_out_hz > 0):
        raise ValueError(f"sample rates must be positive and finite, got fs_hz={fs_hz}, fs_out_hz={fs_out_hz}")
    ratio = fs_hz / fs_out_hz
    q = int(round(ratio))
    if q < 1 or abs(ratio - q) > 1e-9 * ratio:
        raise ValueError(
            f"fs_hz={fs_hz:g} Hz is not an integer multiple of {fs_out_hz:g} Hz "
            f"(ratio {ratio:g}); resample the recording to a multiple of {fs_out_hz:g} Hz first"
        )
    return q


def resample(signals, fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> np.ndarray:
    """Decimate signals to ``fs_out_hz`` with a zero-phase FIR anti-alias filter.

    Uses :func:`scipy.signal.decimate` (``ftype='fir'``, ``zero_phase=True``): a Hamming-window
    FIR low-pass of order ``20 * q`` with cut-off at the new Nyquist frequency, applied forward
    and backward, then every ``q``-th sample is kept starting with the first. All rows are
    treated identically, so the relative timing of u, e and x is preserved.

    Parameters
    ----------
    signals : array_like, shape (n_signals, n_samples) or (n_samples,)
        Signals sampled at ``fs_hz``.
    fs_hz : float
        Sample rate of ``signals``, Hz; must be an integer multiple of ``fs_out_hz``.
    fs_out_hz : float, optional
        Target rate, Hz (default 25).

    Returns
    -------
    out : ndarray, shape (n_signals, ceil(n_samples / q)) or (ceil(n_samples / q),)
        8192 samples at 100 Hz give 2048 samples at 25 Hz.
    """
    x = np.asarray(signals, dtype=float)
    q = decimation_factor(fs_hz, fs_out_hz)
    if q == 1:
        return x.copy()
    return signal.decimate(x, q, ftype="fir", zero_phase=True, axis=-1)
