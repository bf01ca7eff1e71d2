"""Output-error fit of the McRuer precision model with an output response (paper Eqs. 12-14).

    u = H_pe(s) e - H_px(s) x_p + remnant
    H_pe = K_pe (T_L s + 1) e^{-s tau_e} H_nm,   H_px = K_px s e^{-s tau_x} H_nm,
    H_nm = omega_nm^2 / (s^2 + 2 zeta_nm omega_nm s + omega_nm^2)

The model output is computed in the frequency domain on zero-padded real FFTs of e and x_p
over the whole record (the pre-roll before the measurement window included): the continuous
responses at the FFT bins, exact continuous delays e^{-j omega tau}, and one inverse FFT per
signal. The record starts from rest, so this is the linear convolution from rest; the
padding absorbs the wrap-around, and a raised-cosine tail (``TAIL_S``) after the last sample
keeps the band-limited delay from ringing back into the window. Only the measurement window
``start .. end`` enters the cost ``0.5 * sum((u - u_hat)^2)``.

Fit: for given nonlinear parameters (tau_e, tau_x, omega_nm, zeta_nm) the model is linear in
(K_pe, K_pe T_L, K_px), which are profiled out by linear least squares (variable projection).
A global stage (:func:`scipy.optimize.differential_evolution`, fixed seed, vectorised over
the population) searches the 4 (or, without x_p, 3) nonlinear parameters; then
:func:`scipy.optimize.least_squares` refines all 7 (5) parameters with the analytic Jacobian,
which the confidence intervals (:mod:`hoexp.analysis.opfit_ci`) use. Same input, same fit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft
from scipy import optimize

__all__ = [
    "PARAMETER_KEYS",
    "FitData",
    "OperatorFit",
    "prepare",
    "model_spectra",
    "simulate",
    "fit_operator",
]

PARAMETER_KEYS = ("k_pe", "t_lead_s", "tau_e_s", "k_px", "tau_x_s", "omega_nm_rad_s", "zeta_nm")
"""The parameters, named as the plan's ``simulated_pilot.parameters`` keys."""
E_KEYS = ("k_pe", "t_lead_s", "tau_e_s", "omega_nm_rad_s", "zeta_nm")
"""The parameters of a fit without output response (C0)."""

GLOBAL_OMEGA_MAX = 30.0
"""Highest frequency of the global stage's cost (window DFT bins), rad/s."""

TAIL_S = 1.0
"""Raised-cosine decay appended to e and x after the record, s (only the padding sees it)."""

BOUNDS = {
    "tau_e_s": (0.0, 0.8),
    "tau_x_s": (0.0, 0.8),
    "omega_nm_rad_s": (2.0, 40.0),
    "zeta_nm": (0.02, 1.5),
}
"""Search ranges of the nonlinear parameters (the global stage; the refinement may not leave them)."""


@dataclass(frozen=True)
class FitData:
    """Spectra and window of one dataset, ready for :func:`simulate`.

    Attributes
    ----------
    s : (F,) complex ndarray
        ``j omega`` at the real-FFT bins, rad/s.
    e_spec, xp_spec : (F,) complex ndarray
        Spectra of e and x_p (``xp_spec`` None without output response), deg * samples.
    u : (W,) ndarray
        Measured u over the window, deg.
    start, end : int
        Window samples ``start .. end - 1`` of the record.
    n_fft : int
    fs_hz : float
    """

    s: np.ndarray
    e_spec: np.ndarray
    xp_spec: np.ndarray | None
    u: np.ndarray
    start: int
    end: int
    n_fft: int
    fs_hz: float
    w_s: np.ndarray | None = None
    """``j omega`` at the window's DFT bins up to ``GLOBAL_OMEGA_MAX`` (the global stage)."""
    w_u: np.ndarray | None = None
    w_e: np.ndarray | None = None
    w_xp: np.ndarray | None = None

    @property
    def has_x(self) -> bool:
        return self.xp_spec is not None

    @property
    def keys(self) -> tuple[str, ...]:
        return PARAMETER_KEYS if self.has_x else E_KEYS


def _with_tail(sig: np.ndarray, n_tail: int) -> np.ndarray:
    taper = 0.5 * (1.0 + np.cos(np.pi * np.arange(1, n_tail + 1) / (n_tail + 1)))
    return np.r_[sig, sig[-1] * taper]


def prepare(u, e, x, fs_hz: float, *, start: int = 0, end: int | None = None, washout=(1.0, 0.0)) -> FitData:
    """Spectra of a record for the fit.

    Parameters
    ----------
    u, e : (T,) array_like
        Operator output u and displayed error e over the whole record, deg; the record should
        start from rest (the pre-roll ``0 .. start - 1`` lets the model's response settle).
    x : (T,) array_like or None
        Controlled-element output x, deg; None for a fit without output response.
    fs_hz : float
        Sample rate, Hz.
    start, end : int
        The measurement window ``start .. end - 1`` (default: the whole record).
    washout : (float, float)
        ``(K_mf, omega_mf)``: x_p = K_mf s / (s + omega_mf) x (``omega_mf = 0``: x_p = K_mf x;
        the default (1, 0) is x_p = x), rad/s.

    Returns
    -------
    FitData
    """
    u, e = np.asarray(u, float), np.asarray(e, float)
    T = u.shape[0]
    end = T if end is None else int(end)
    if not (0 <= start < end <= T) or e.shape != u.shape or (x is not None and np.shape(x) != u.shape):
        raise ValueError(f"signals of {T} samples, window {start}..{end}: lengths or window do not match")
    n_tail = max(int(round(TAIL_S * fs_hz)), 1)
    n_fft = sfft.next_fast_len(T + n_tail + int(np.ceil(BOUNDS["tau_e_s"][1] * fs_hz)), real=True)
    s = 2j * np.pi * np.fft.rfftfreq(n_fft, 1.0 / fs_hz)
    e_spec = sfft.rfft(_with_tail(e, n_tail), n_fft)
    xp_spec = None
    if x is not None:
        k_mf, w_mf = (float(v) for v in washout)
        xp_spec = sfft.rfft(_with_tail(np.asarray(x, float), n_tail), n_fft)
        xp_spec = xp_spec * (k_mf * (s / (s + w_mf) if w_mf > 0 else 1.0))
    data = FitData(s, e_spec, xp_spec, u[start:end].copy(), int(start), end, n_fft, float(fs_hz))
    # the global stage: the window's own DFT, bins up to GLOBAL_OMEGA_MAX (the signals' band)
    n_w = end - start
    w = 2 * np.pi * np.fft.rfftfreq(n_w, 1.0 / fs_hz)
    keep = (w > 0) & (w <= GLOBAL_OMEGA_MAX)
    window = {"u": u[start:end], "e": e[start:end]}
    if xp_spec is not None:
        window["xp"] = _to_time(data, xp_spec)
    spec = {k: np.fft.rfft(v)[keep] for k, v in window.items()}
    return FitData(
        s,
        e_spec,
        xp_spec,
        data.u,
        int(start),
        end,
        n_fft,
        float(fs_hz),
        1j * w[keep],
        spec["u"],
        spec["e"],
        spec.get("xp"),
    )


def _hnm(s, w, z):
    return w * w / (s * s + 2.0 * z * w * s + w * w)


def _to_time(data: FitData, spectra) -> np.ndarray:
    return sfft.irfft(spectra, data.n_fft, axis=-1)[..., data.start : data.end]


def model_spectra(data: FitData, theta) -> dict[str, np.ndarray]:
    """Spectra of the model's error and output-response parts of u for parameters `theta`
    (in the order of ``data.keys``)."""
    p = dict(zip(data.keys, np.asarray(theta, float)))
    s = data.s
    hnm = _hnm(s, p["omega_nm_rad_s"], p["zeta_nm"])
    out = {"e": p["k_pe"] * (p["t_lead_s"] * s + 1.0) * np.exp(-s * p["tau_e_s"]) * hnm * data.e_spec}
    if data.has_x:
        out["x"] = -p["k_px"] * s * np.exp(-s * p["tau_x_s"]) * hnm * data.xp_spec
    return out


def simulate(data: FitData, theta) -> np.ndarray:
    """Model output u_hat over the window for parameters `theta` (order of ``data.keys``), deg."""
    return _to_time(data, sum(model_spectra(data, theta).values()))


def jacobian(data: FitData, theta) -> np.ndarray:
    """d u_hat / d theta over the window, shape (W, len(theta)) (analytic, in the frequency domain)."""
    p = dict(zip(data.keys, np.asarray(theta, float)))
    s = data.s
    parts = model_spectra(data, theta)
    w, z = p["omega_nm_rad_s"], p["zeta_nm"]
    den = s * s + 2.0 * z * w * s + w * w
    dlog_w = 2.0 / w - (2.0 * z * s + 2.0 * w) / den
    dlog_z = -2.0 * w * s / den
    total = sum(parts.values())
    hnm = _hnm(s, w, z)
    delay_e = np.exp(-s * p["tau_e_s"])
    cols = {
        "k_pe": (p["t_lead_s"] * s + 1.0) * delay_e * hnm * data.e_spec,
        "t_lead_s": p["k_pe"] * s * delay_e * hnm * data.e_spec,
        "tau_e_s": -s * parts["e"],
        "omega_nm_rad_s": dlog_w * total,
        "zeta_nm": dlog_z * total,
    }
    if data.has_x:
        cols["k_px"] = -s * np.exp(-s * p["tau_x_s"]) * hnm * data.xp_spec
        cols["tau_x_s"] = -s * parts["x"]
    return _to_time(data, np.stack([cols[k] for k in data.keys])).T


def _profile_freq(data: FitData, nonlinear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Approximate cost of the global stage for a population (P, 4 or 3): the window treated as
    periodic, residual ``U - H E`` at the window's DFT bins in the signals' band, linear
    coefficients profiled out by real least squares on the stacked real and imaginary parts."""
    nl = np.atleast_2d(nonlinear)
    s = data.w_s
    w_col = 2 if data.has_x else 1
    hnm = _hnm(s, nl[:, w_col, None], nl[:, w_col + 1, None])
    ae = hnm * np.exp(-s * nl[:, 0, None]) * data.w_e
    parts = [ae, s * ae]
    if data.has_x:
        parts.append(-s * hnm * np.exp(-s * nl[:, 1, None]) * data.w_xp)
    phi = np.stack(parts, axis=1)  # (P, m, F) complex
    gram = np.einsum("pmf,pnf->pmn", phi.real, phi.real) + np.einsum("pmf,pnf->pmn", phi.imag, phi.imag)
    rhs = np.einsum("pmf,f->pm", phi.real, data.w_u.real) + np.einsum("pmf,f->pm", phi.imag, data.w_u.imag)
    gram = gram + 1e-12 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(gram.shape[1])
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    uu = float(np.vdot(data.w_u, data.w_u).real)
    return 0.5 * (uu - np.einsum("pm,pm->p", coef, rhs)), coef


def _theta(data: FitData, nonlinear, coef) -> np.ndarray:
    """Full parameter vector (order of ``data.keys``) from nonlinear parameters and (K_pe, K_pe T_L, K_px)."""
    k_pe = coef[0]
    t_lead = coef[1] / k_pe if k_pe != 0 else 0.0
    if data.has_x:
        tau_e, tau_x, w, z = nonlinear
        return np.array([k_pe, t_lead, tau_e, coef[2], tau_x, w, z])
    tau_e, w, z = nonlinear
    return np.array([k_pe, t_lead, tau_e, w, z])


@dataclass(frozen=True)
class OperatorFit:
    """Result of :func:`fit_operator`.

    Attributes
    ----------
    keys : tuple of str
        Parameter names (:data:`PARAMETER_KEYS`, or :data:`E_KEYS` without output response).
    theta : (p,) ndarray
        Estimates in the units of the keys (s, rad/s, -).
    jac : (W, p) ndarray
        d u_hat / d theta over the window at the estimate.
    residual : (W,) ndarray
        u - u_hat over the window, deg.
    cost : float
        0.5 * sum(residual^2), deg^2.
    vaf : float
        Variance accounted for over the window, %.
    seconds : float
        Wall time of the fit, s.
    nfev : int
        Model evaluations (global stage population members and refinement).
    """

    keys: tuple[str, ...]
    theta: np.ndarray
    jac: np.ndarray
    residual: np.ndarray
    cost: float
    vaf: float
    seconds: float
    nfev: int

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.keys, self.theta)}


def fit_operator(data: FitData, *, seed: int = 0, popsize: int = 12, maxiter: int = 60) -> OperatorFit:
    """Fit the operator model to one dataset (global stage, then local refinement).

    Parameters
    ----------
    data : FitData
        From :func:`prepare`.
    seed : int
        Seed of the global stage (the same data and seed give the same fit).
    popsize, maxiter : int
        Settings of :func:`scipy.optimize.differential_evolution`.

    Returns
    -------
    OperatorFit
    """
    t0 = time.perf_counter()
    names = (
        ("tau_e_s", "tau_x_s", "omega_nm_rad_s", "zeta_nm") if data.has_x else ("tau_e_s", "omega_nm_rad_s", "zeta_nm")
    )
    bounds = [BOUNDS[k] for k in names]
    nfev = 0

    def cost_pop(nl):  # nl: (n_nl, P) when vectorised
        nonlocal nfev
        nl = np.asarray(nl, float)
        pop = nl.T if nl.ndim == 2 else nl[None, :]
        nfev += pop.shape[0]
        c, _ = _profile_freq(data, pop)
        return c if nl.ndim == 2 else float(c[0])

    de = optimize.differential_evolution(
        cost_pop,
        bounds,
        seed=seed,
        popsize=popsize,
        maxiter=maxiter,
        tol=1e-7,
        init="sobol",
        polish=False,
        vectorized=True,
        updating="deferred",
    )
    _, coef = _profile_freq(data, de.x[None, :])
    theta0 = _theta(data, de.x, coef[0])
    keys = data.keys
    lo = np.array([BOUNDS.get(k, (-np.inf, np.inf))[0] for k in keys])
    hi = np.array([BOUNDS.get(k, (-np.inf, np.inf))[1] for k in keys])
    inner = np.isfinite(lo) & np.isfinite(hi)
    margin = np.where(inner, 1e-9 * (hi - lo), 0.0)
    theta0 = np.clip(theta0, lo + margin, hi - margin)
    ls = optimize.least_squares(
        lambda th: data.u - simulate(data, th),
        theta0,
        jac=lambda th: -jacobian(data, th),
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
    )
    theta = ls.x
    res = data.u - simulate(data, theta)
    cost = 0.5 * float(res @ res)
    vaf = float(100.0 * (1.0 - np.var(res) / np.var(data.u)))
    return OperatorFit(
        tuple(keys),
        theta,
        jacobian(data, theta),
        res,
        cost,
        vaf,
        time.perf_counter() - t0,
        nfev + int(ls.nfev),
    )
