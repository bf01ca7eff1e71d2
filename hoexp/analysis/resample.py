"""Resampling of measurement windows to the identification rate (paper Sec. II.D: 25 Hz).

Two methods, chosen by the ratio of the rates (``method="auto"``):

* **Integer factor** ``q = fs / 25`` (100 Hz recordings, 50, 200, ... Hz): :func:`scipy.signal.decimate`
  (``ftype='fir'``, ``zero_phase=True``), a Hamming FIR of order ``20 q`` with its -6 dB cut-off
  at the new Nyquist frequency, forward and backward. This is what every recording has been
  analysed with; the numbers of a 100 Hz recording are unchanged.
* **Any other rate** (60, 120, 59.94 Hz, ...): rational resampling ``up / down`` with
  :func:`scipy.signal.resample_poly` and a designed linear-phase Kaiser-window FIR
  (:func:`kaiser_lowpass`): passband to 10 Hz (0.8 x the new Nyquist), stopband from 12.5 Hz (the new
  Nyquist), 60 dB stopband attenuation (Kaiser ripple ``delta = 1e-3`` in both bands, so
  <= 0.011 dB in the passband (0.0103-0.0105 dB measured at 60, 120 and 59.94 Hz)), -6 dB at 11.25 Hz. The filter is symmetric with an odd
  length, so ``resample_poly`` removes its delay exactly (zero phase); the signal is extended
  by odd reflection at both ends (``padtype='antireflect'``, as ``filtfilt`` does for
  ``decimate``). Output sample ``k`` lies at ``k / 25`` s from the first input sample.

The ratio ``25 / fs`` is taken as an exact fraction when both rates have at most three
decimals (59.94 Hz: ``1250 / 2997``); otherwise, or when the exact fraction would need a filter
longer than :data:`MAX_TAPS`, it is the closest fraction whose filter fits. The relative
error of the resulting rate (``fs * up / down / 25 - 1``) is returned by
:func:`rational_factors`; above :data:`MAX_RATE_ERROR` the rate is refused (a time-scale error
of 1e-5 shifts the last sample of a 90 s window by 0.9 ms, 2 % of a 25 Hz sample). Rates
below 25 Hz are refused: the models are defined at 25 Hz and nothing is up-sampled.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy import signal

__all__ = [
    "IDENTIFICATION_RATE_HZ",
    "PASSBAND_EDGE",
    "STOPBAND_ATTENUATION_DB",
    "MAX_TAPS",
    "MAX_RATE_ERROR",
    "decimation_factor",
    "rational_factors",
    "kaiser_lowpass",
    "resampling_method",
    "resample",
]

IDENTIFICATION_RATE_HZ = 25.0
"""Sample rate of the ARX identification, Hz (paper: 100 Hz recordings resampled to 25 Hz)."""

PASSBAND_EDGE = 0.8
"""Passband edge of the rational-rate anti-alias filter, as a fraction of the new Nyquist frequency."""

STOPBAND_ATTENUATION_DB = 60.0
"""Stopband attenuation of the rational-rate anti-alias filter (from the new Nyquist frequency on), dB."""

MAX_TAPS = 1 << 20
"""Longest anti-alias filter designed (at the up-sampled rate); bounds ``up`` for awkward rates."""

MAX_RATE_ERROR = 1e-5
"""Largest relative error of the output rate accepted from a rational approximation of ``25 / fs``."""


def _check_rates(fs_hz: float, fs_out_hz: float) -> tuple[float, float]:
    fs_hz, fs_out_hz = float(fs_hz), float(fs_out_hz)
    if not (np.isfinite(fs_hz) and np.isfinite(fs_out_hz) and fs_hz > 0 and fs_out_hz > 0):
        raise ValueError(f"sample rates must be positive and finite, got fs_hz={fs_hz}, fs_out_hz={fs_out_hz}")
    return fs_hz, fs_out_hz


def _integer_factor(fs_hz: float, fs_out_hz: float) -> int | None:
    ratio = fs_hz / fs_out_hz
    q = int(round(ratio))
    return q if q >= 1 and abs(ratio - q) <= 1e-9 * ratio else None


def decimation_factor(fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> int:
    """Integer factor ``fs_hz / fs_out_hz``.

    Raises
    ------
    ValueError
        If the ratio is not a positive integer (within 1e-9).
    """
    fs_hz, fs_out_hz = _check_rates(fs_hz, fs_out_hz)
    q = _integer_factor(fs_hz, fs_out_hz)
    if q is None:
        raise ValueError(
            f"fs_hz={fs_hz:g} Hz is not an integer multiple of {fs_out_hz:g} Hz (ratio {fs_hz / fs_out_hz:g})"
        )
    return q


def _taps(fs_hz: float, up: int, fs_out_hz: float) -> int:
    """Length of the Kaiser anti-alias filter at the up-sampled rate ``fs_hz * up``."""
    width = (1.0 - PASSBAND_EDGE) * (fs_out_hz / 2) / (fs_hz * up / 2)
    n, _ = signal.kaiserord(STOPBAND_ATTENUATION_DB, width)
    return n | 1  # odd: a symmetric filter with an integer delay


def rational_factors(fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> tuple[int, int, float]:
    """``(up, down, rate_error)`` with ``fs_hz * up / down`` the output rate.

    ``rate_error = fs_hz * up / (down * fs_out_hz) - 1`` is 0 when the ratio is represented
    exactly (rates with at most three decimals, e.g. 59.94 Hz -> ``(1250, 2997, 0.0)``).

    Raises
    ------
    ValueError
        If ``fs_hz < fs_out_hz`` (no up-sampling to the identification rate) or no fraction with
        a filter of at most :data:`MAX_TAPS` taps reaches :data:`MAX_RATE_ERROR`.
    """
    fs_hz, fs_out_hz = _check_rates(fs_hz, fs_out_hz)
    if fs_hz < fs_out_hz * (1 - 1e-12):
        raise ValueError(
            f"fs_hz={fs_hz:g} Hz is below the identification rate {fs_out_hz:g} Hz; "
            "the ARX models are defined at that rate and data are never up-sampled to it"
        )

    def error(r: Fraction) -> float:
        return fs_hz * r.numerator / (r.denominator * fs_out_hz) - 1.0

    exact = Fraction(fs_out_hz).limit_denominator(1000) / Fraction(fs_hz).limit_denominator(1000)
    candidates = [exact] if abs(error(exact)) <= 1e-12 else []
    # else the closest fractions for a falling bound on the denominator: the first whose
    # filter fits is the most accurate one that does
    candidates += [Fraction(fs_out_hz / fs_hz).limit_denominator(1 << b) for b in range(24, -1, -2)]
    for r in candidates:
        if r.numerator >= 1 and _taps(fs_hz, r.numerator, fs_out_hz) <= MAX_TAPS:
            err = 0.0 if r is exact else error(r)
            if abs(err) <= MAX_RATE_ERROR:
                return r.numerator, r.denominator, err
            break
    raise ValueError(
        f"fs_hz={fs_hz!r} Hz: no ratio up/down with an anti-alias filter of at most {MAX_TAPS} taps "
        f"gives {fs_out_hz:g} Hz within a relative error of {MAX_RATE_ERROR:g}; resample the data to a "
        f"multiple of {fs_out_hz:g} Hz (or to a rate with at most three decimals) first"
    )


@lru_cache(maxsize=32)
def kaiser_lowpass(fs_hz: float, up: int, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> np.ndarray:
    """The rational-rate anti-alias filter: Kaiser-window FIR at the rate ``fs_hz * up``.

    Passband ``0 .. PASSBAND_EDGE * fs_out_hz / 2``, stopband from ``fs_out_hz / 2``, attenuation
    :data:`STOPBAND_ATTENUATION_DB`; unit DC gain (``resample_poly`` multiplies by ``up``),
    odd length. Read-only (cached).
    """
    fs_up = float(fs_hz) * up
    numtaps = _taps(fs_hz, up, fs_out_hz)
    _, beta = signal.kaiserord(STOPBAND_ATTENUATION_DB, (1.0 - PASSBAND_EDGE) * fs_out_hz / fs_up)
    cutoff = (1.0 + PASSBAND_EDGE) / 2 * (fs_out_hz / 2)
    h = signal.firwin(numtaps, cutoff, window=("kaiser", beta), fs=fs_up)
    h.setflags(write=False)
    return h


def resampling_method(fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ) -> dict:
    """How :func:`resample` (``method='auto'``) brings ``fs_hz`` to ``fs_out_hz``: a JSON-ready dict.

    ``{"method": "none"}``, ``{"method": "decimate", "q": 4, "taps": 81}`` or
    ``{"method": "kaiser", "up": 5, "down": 24, "taps": ..., "rate_error": 0.0}``.
    """
    fs_hz, fs_out_hz = _check_rates(fs_hz, fs_out_hz)
    q = _integer_factor(fs_hz, fs_out_hz)
    if q == 1:
        return {"method": "none"}
    if q is not None:
        return {"method": "decimate", "q": q, "taps": 20 * q + 1}
    up, down, err = rational_factors(fs_hz, fs_out_hz)
    return {"method": "kaiser", "up": up, "down": down, "taps": _taps(fs_hz, up, fs_out_hz), "rate_error": err}


def resample(signals, fs_hz: float, fs_out_hz: float = IDENTIFICATION_RATE_HZ, *, method: str = "auto") -> np.ndarray:
    """Resample signals to ``fs_out_hz`` with a zero-phase FIR anti-alias filter.

    Integer factors ``q = fs_hz / fs_out_hz`` use :func:`scipy.signal.decimate` (``ftype='fir'``,
    ``zero_phase=True``: Hamming FIR of order ``20 q``, cut-off at the new Nyquist frequency,
    every ``q``-th sample from the first); any other rate uses :func:`scipy.signal.resample_poly`
    with the Kaiser filter of :func:`kaiser_lowpass` (see the module docstring). All rows are
    treated identically, so the relative timing of u, e and x is preserved.

    Parameters
    ----------
    signals : array_like, shape (n_signals, n_samples) or (n_samples,)
        Signals sampled at ``fs_hz``.
    fs_hz : float
        Sample rate of ``signals``, Hz; at least ``fs_out_hz``.
    fs_out_hz : float, optional
        Target rate, Hz (default 25).
    method : {"auto", "kaiser"}, optional
        ``"kaiser"`` uses the rational-rate filter for integer factors too (``up = 1``).

    Returns
    -------
    out : ndarray, shape (n_signals, ceil(n_samples * up / down)) or (ceil(...),)
        8192 samples at 100 Hz give 2048 samples at 25 Hz; 10,800 at 120 Hz give 2250.
    """
    if method not in ("auto", "kaiser"):
        raise ValueError(f"method must be 'auto' or 'kaiser', got {method!r}")
    x = np.asarray(signals, dtype=float)
    fs_hz, fs_out_hz = _check_rates(fs_hz, fs_out_hz)
    q = _integer_factor(fs_hz, fs_out_hz)
    if q == 1:
        return x.copy()
    if q is not None and method == "auto":
        return signal.decimate(x, q, ftype="fir", zero_phase=True, axis=-1)
    up, down, _ = (1, q, 0.0) if q is not None else rational_factors(fs_hz, fs_out_hz)
    g = math.gcd(up, down)
    up, down = up // g, down // g
    h = np.array(kaiser_lowpass(fs_hz, up, fs_out_hz))
    return signal.resample_poly(x, up, down, axis=-1, window=h, padtype="antireflect")
