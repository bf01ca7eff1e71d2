"""Identification of foreign runs (tables of other setups, :mod:`hoexp.exchange.foreign`): one run,
and the sample-by-sample average of a subject's runs of one condition, with the same result keys
as :func:`hoexp.reports.report.analyze_recording` (see docs/foreign-data.md)."""

from __future__ import annotations

import numpy as np

from hoexp.analysis.grid import ArxGrid
from hoexp.analysis.identification import identify
from hoexp.reports.report import summarize

__all__ = ["analyze_foreign", "analyze_foreign_average"]


def _foreign_grid(run, grid: ArxGrid | None) -> ArxGrid:
    """The grid for a foreign run: as given (else the paper's); without x, only ``n_bx = 0``."""
    grid = grid or ArxGrid()
    if run.has_x:
        return grid
    return ArxGrid(n_a=grid.n_a, n_be=grid.n_be, n_ke=grid.n_ke, n_bx=[0], n_kx=[grid.n_kx[0]])


def _foreign_fc(run, u, e, x, fs_hz):
    """FC estimates at the run's forcing frequencies, on bins of this window (`u` at `fs_hz`)."""
    if not run.has_forcing or x is None:
        return None
    from hoexp.analysis.fc import fc_estimates

    n = len(u)
    bins = [
        np.round(np.asarray(w) * n / (2 * np.pi * fs_hz)).astype(int) for w in (run.omega_target, run.omega_disturbance)
    ]
    try:
        return fc_estimates(u, e, x, fs_hz, bins[0], bins[1], n / fs_hz)
    except (ValueError, np.linalg.LinAlgError):
        return None


def _foreign_identify(run, u, e, x, fs_hz, grid, c_values):
    from hoexp.plan import Analysis

    grid = _foreign_grid(run, grid)
    ident = identify(u, e, x if x is not None else np.zeros_like(u), fs_hz, grid=grid)
    c_values = list(c_values or Analysis().c_values)
    return summarize(ident, c_values, fc=_foreign_fc(run, u, e, x, fs_hz))


def analyze_foreign(run, *, grid: ArxGrid | None = None, c_values=None) -> dict:
    """Identify one foreign run (:class:`hoexp.exchange.foreign.ForeignRun`, a table of another setup).

    The result has the keys of :func:`analyze_recording` (``plan_name`` None, ``run_kind``
    ``"measurement"``) and ``source`` (file, format, columns, units, input rate, resampling,
    window, inputs, forcing). Without x the grid is reduced to ``n_bx = 0`` (no output response).
    """
    head = dict(
        file=str(run.path),
        plan_name=None,
        plan_sha256=None,
        subject=run.subject,
        condition=run.condition,
        run_id=run.run_id,
        run_kind="measurement",
        seed=None,
        complete=True,
        rms_e_deg=float(np.sqrt(np.mean(run.e**2))),
        source=run.describe(),
    )
    return {**head, **_foreign_identify(run, run.u, run.e, run.x, run.fs_hz, grid, c_values)}


def _check_in_phase(runs, sig, fs_hz: float, tol: float = 0.01) -> None:
    """Runs averaged sample by sample must see the same forcing at the same sample: with x, their
    targets f_t = e + x must agree (to `tol` of its RMS); without x, their windows must start at
    the same time of the files' time base (to half a sample). Raises ForeignDataError naming them."""
    from hoexp.exchange.foreign import ForeignDataError

    first = runs[0]
    for r, s in zip(runs[1:], sig[1:]):
        if first.has_x:
            ref, target = sig[0][1] + sig[0][2], s[1] + s[2]
            diff = float(np.sqrt(np.mean((target - ref) ** 2)) / max(np.sqrt(np.mean(ref**2)), 1e-300))
            if diff <= tol:
                continue
            why = f"their targets e + x differ by {100 * diff:.0f} % RMS"
        elif abs(r.t0_s - first.t0_s) * fs_hz < 0.5:
            continue
        else:
            why = "their windows start at different times and without x their forcing cannot be compared"
        raise ForeignDataError(
            f"subject {first.subject}, condition {first.condition}: {first.path} and {r.path} cannot be averaged "
            f"sample by sample: {why} (windows from t = {first.t0_s:g} s and {r.t0_s:g} s), so they are not in "
            "phase with the forcing; give --start-s so that both windows start at the same point of the forcing, "
            "or put them into different groups (folders, --subject/--condition)"
        )


def analyze_foreign_average(runs, *, grid: ArxGrid | None = None, c_values=None) -> dict:
    """Identify the run-averaged window of several foreign runs of one subject and condition.

    Runs of one rate and length are averaged sample by sample at their rate (as recordings);
    runs of different rates (a 60 Hz CSV and a 120 Hz MAT file) are each resampled to 25 Hz
    first and averaged there. The windows must be equally long (to one 25 Hz sample), and the
    runs must agree in inputs (x or not) and forcing frequencies; otherwise ForeignDataError
    naming the files.
    """
    from hoexp.analysis.resample import IDENTIFICATION_RATE_HZ, resample
    from hoexp.exchange.foreign import ForeignDataError

    first = runs[0]

    def describe(r):
        return f"{r.path} ({r.n} samples at {r.fs_hz:g} Hz = {r.window_s:g} s{'' if r.has_x else ', no x'})"

    for r in runs[1:]:
        if (
            abs(r.window_s - first.window_s) * IDENTIFICATION_RATE_HZ >= 0.5
            or r.has_x != first.has_x
            or (r.omega_target, r.omega_disturbance) != (first.omega_target, first.omega_disturbance)
        ):
            raise ForeignDataError(
                f"subject {first.subject}, condition {first.condition}: the runs cannot be averaged sample by "
                f"sample: {describe(first)} and {describe(r)} differ in length, inputs or forcing; give "
                "--window-s, or put them into different groups (folders, --subject/--condition)"
            )
    if all((r.fs_hz, r.n) == (first.fs_hz, first.n) for r in runs):
        fs = first.fs_hz
        sig = [(r.u, r.e, r.x) for r in runs]
    else:
        fs = IDENTIFICATION_RATE_HZ
        sig = [resample(np.vstack([r.u, r.e, r.x if r.has_x else np.zeros_like(r.u)]), r.fs_hz) for r in runs]
        n = min(s.shape[1] for s in sig)
        sig = [(s[0, :n], s[1, :n], s[2, :n] if first.has_x else None) for s in sig]
    _check_in_phase(runs, sig, fs)
    u, e = (np.mean([s[i] for s in sig], axis=0) for i in (0, 1))
    x = np.mean([s[2] for s in sig], axis=0) if first.has_x else None
    src = {k: v for k, v in first.describe().items() if k not in ("file", "n_file_samples", "time_jitter")}
    src["fs_in_hz"] = sorted({r.fs_hz for r in runs}) if fs == IDENTIFICATION_RATE_HZ else fs
    head = dict(
        files=[str(r.path) for r in runs],
        plan_name=None,
        subject=first.subject,
        condition=first.condition,
        n_runs=len(runs),
        averaged_at_hz=fs,
        rms_e_deg=float(np.sqrt(np.mean(e**2))),
        source=src,
    )
    return {**head, **_foreign_identify(first, u, e, x, fs, grid, c_values)}
