"""Tracking data from other setups: tables of named columns (CSV, MAT, Parquet) at any rate.

A *foreign run* is one file with the operator's control output u, the tracking error e and
(optionally) the controlled-element output x as columns, sampled at a constant rate given by
``fs_hz`` or by a time column. :func:`load_run` reads and validates one file into a
:class:`ForeignRun` -- the measurement window the report code identifies like a recording's
(:func:`hoexp.reports.foreign.analyze_foreign`). Every problem is a :class:`ForeignDataError`
that names the file and, for a missing column, the columns the file has.

This module holds the entry points (:class:`ForeignRun`, :func:`load_run`) and re-exports the
names of its parts: :mod:`hoexp.exchange.foreign_spec` (the options :class:`TableSpec`, the
tables of a folder :func:`find_tables`, their groups :func:`group_names`),
:mod:`hoexp.exchange.tables` (formats and column readers: CSV, MAT, Parquet),
:mod:`hoexp.exchange.timebase` (rate and jitter from a time column) and
:mod:`hoexp.exchange.forcing_window` (forcing frequencies, the window periodic in them).

See ``docs/foreign-data.md`` for the options, the window and grouping rules and examples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoexp.analysis.grid import ArxGrid
from hoexp.analysis.resample import resampling_method
from hoexp.exchange.forcing_window import (
    BIN_TOLERANCE,
    Forcing,
    _bins_of,
    _bins_valid,
    _classify,
    _periodic_window,
    min_window_s,
    parse_forcing,
)
from hoexp.exchange.foreign_spec import TableSpec, find_tables, group_names
from hoexp.exchange.tables import TABLE_SUFFIXES, ForeignDataError, detect_format, read_columns
from hoexp.exchange.timebase import MAX_JITTER, TIME_NAMES, _time_base

__all__ = [
    "TABLE_SUFFIXES",
    "ForeignDataError",
    "Forcing",
    "TableSpec",
    "ForeignRun",
    "parse_forcing",
    "detect_format",
    "read_columns",
    "load_run",
    "find_tables",
    "group_names",
    "min_window_s",
    "MAX_JITTER",
    "BIN_TOLERANCE",
]

# ------------------------------------------------------------------------------------------
# the result


@dataclass(frozen=True, eq=False)
class ForeignRun:
    """The measurement window of one foreign file, ready for identification.

    Attributes
    ----------
    path : Path
    format : str
        ``csv``, ``mat`` or ``parquet``.
    u, e : (n,) ndarray
        Window samples at ``fs_hz`` in the file's units (deg expected).
    x : (n,) ndarray or None
        None: the file has no x; the identification uses the error input only.
    fs_hz : float
        Sample rate (from ``--fs`` or the time column).
    t0_s : float
        Time of the window's first sample in the file's time base.
    columns : dict
        Role (``u``, ``e``, ``x``, ``time``) -> column name used.
    units : dict
        Role -> unit as the file states it (CSV units row, Parquet metadata), or None.
    n_file : int
        Samples in the file.
    jitter : float or None
        Largest deviation of the time stamps from the uniform grid, fraction of a step (time
        column only).
    n_target, n_disturbance : tuple of int
        DFT bins of the forcing frequencies in the window (empty: no FC estimates).
    omega_target, omega_disturbance : tuple of float
        The forcing frequencies as given, rad/s.
    bin_deviation : float
        Largest distance of a forcing frequency from its bin, in bins.
    subject, condition, run_id : str
        Group names (see :func:`group_names`) and the run's name (the file stem).
    notes : list of str
        What the reader decided (time column found, x absent, window chosen), for the log.
    """

    path: Path
    format: str
    u: np.ndarray
    e: np.ndarray
    x: np.ndarray | None
    fs_hz: float
    t0_s: float
    columns: dict
    units: dict
    n_file: int
    jitter: float | None = None
    n_target: tuple[int, ...] = ()
    n_disturbance: tuple[int, ...] = ()
    omega_target: tuple[float, ...] = ()
    omega_disturbance: tuple[float, ...] = ()
    bin_deviation: float = 0.0
    subject: str = ""
    condition: str = ""
    run_id: str = ""
    notes: list = field(default_factory=list)

    @property
    def n(self) -> int:
        """Samples in the window."""
        return int(self.u.shape[0])

    @property
    def window_s(self) -> float:
        return self.n / self.fs_hz

    @property
    def has_x(self) -> bool:
        return self.x is not None

    @property
    def has_forcing(self) -> bool:
        return bool(self.n_target and self.n_disturbance)

    def describe(self) -> dict:
        """JSON-ready description of the source (file, columns, rate, window, forcing)."""
        return dict(
            file=str(self.path),
            format=self.format,
            columns=dict(self.columns),
            units=dict(self.units),
            fs_in_hz=self.fs_hz,
            resampling=resampling_method(self.fs_hz),
            n_file_samples=self.n_file,
            window=dict(start_s=self.t0_s, length_s=self.window_s, n_samples=self.n),
            time_jitter=self.jitter,
            inputs=["e", "x"] if self.has_x else ["e"],
            forcing=dict(
                target_rad_s=list(self.omega_target),
                disturbance_rad_s=list(self.omega_disturbance),
                n_target=list(self.n_target),
                n_disturbance=list(self.n_disturbance),
                max_bin_deviation=self.bin_deviation,
            )
            if self.has_forcing
            else None,
        )


# ------------------------------------------------------------------------------------------
# loading


def load_run(
    path,
    spec: TableSpec | None = None,
    *,
    grid: ArxGrid | None = None,
    root=None,
) -> ForeignRun:
    """Read and validate one foreign table into its measurement window.

    The window (``spec.window_s`` seconds from ``spec.start_s``):

    * ``window_s`` given: from ``start_s`` if given, else the *last* ``window_s`` seconds (the run-in
      comes first, as in the paper's runs).
    * else, with forcing frequencies: at the end of the data (or from ``start_s``), a length from
      the longest stretch in which every forcing frequency lies within :data:`BIN_TOLERANCE` of a
      DFT bin, the one closest to the bins (an integer number of periods of every sine; the FC
      estimates need it). A ``window_s`` in the forcing
      YAML counts as given.
    * else: everything from ``start_s`` (default: the whole file).

    Parameters
    ----------
    path : path-like
    spec : TableSpec, optional
        Columns, rate, window, forcing (default: columns ``u``, ``e``, ``x``, a time column
        ``time``/``t``/``time_s``).
    grid : ArxGrid, optional
        The grid to be fitted (default: the paper's); the window must be long enough for it.
    root : path-like, optional
        The folder the file was found in, for the group names (:func:`group_names`).

    Raises
    ------
    ForeignDataError
        Naming the file and the problem: a missing column (with the columns that exist), a
        non-numeric or non-finite value (with its line or sample), a non-uniform time column
        (with its jitter), no rate, a window too short for the grid (with the seconds needed),
        forcing frequencies that fit no window.
    """
    spec = spec or TableSpec()
    grid = grid or ArxGrid()
    path = Path(path)
    notes = []
    optional = [] if spec.x is not None else ["x"]
    if spec.time is None and spec.fs_hz is None:
        optional += [n for n in TIME_NAMES]
    required = [spec.u, spec.e] + ([spec.x] if spec.x is not None else []) + ([spec.time] if spec.time else [])
    fmt, cols, units, available = read_columns(path, required, optional=optional, sniff=spec.sniff)
    if spec.time is None and spec.fs_hz is None:
        lower = {a.lower(): a for a in available}
        found = next((lower[n] for n in TIME_NAMES if n in lower), None)
        if found is None:
            raise ForeignDataError(
                f"{path}: no sample rate: give --fs HZ or --time COLUMN (no column named time, t or time_s; "
                f"columns: {', '.join(available)})"
            )
        if found not in cols:  # another case than the optional names asked for
            _, extra, extra_units, _ = read_columns(path, [found], sniff=spec.sniff)
            cols.update(extra)
            units.update(extra_units)
        time_col = found
        notes.append(f"time column {found!r}")
    else:
        time_col = spec.time
    x_col = spec.x if spec.x is not None else ("x" if "x" in cols else None)
    if x_col is None:
        notes.append("no x column (give --x COLUMN): identified with the error input only")
    roles = {"u": spec.u, "e": spec.e, "x": x_col, "time": time_col}
    roles = {r: c for r, c in roles.items() if c is not None}
    lengths = {c: cols[c].size for c in roles.values()}
    if len(set(lengths.values())) > 1:
        raise ForeignDataError(
            f"{path}: the columns differ in length: " + ", ".join(f"{c} {n}" for c, n in lengths.items())
        )
    n_file = next(iter(lengths.values()))
    for role, c in roles.items():
        bad = ~np.isfinite(cols[c])
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ForeignDataError(
                f"{path}: column {c!r} ({role}) has {int(bad.sum())} missing or non-finite value(s), the first at sample {k}"
                + (f" (CSV data row {k + 1})" if fmt == "csv" else "")
                + "; the identification needs every sample"
            )
    if time_col is not None:
        fs, t_first, jitter = _time_base(path, time_col, cols[time_col])
    else:
        fs, t_first, jitter = float(spec.fs_hz), 0.0, None
    try:
        resampling_method(fs)
    except ValueError as exc:
        raise ForeignDataError(f"{path}: {exc}") from None

    # the window
    forcing = spec.forcing
    window_s = spec.window_s if spec.window_s is not None else (forcing.window_s if forcing else None)
    k0 = 0
    if spec.start_s is not None:
        k0 = int(math.ceil((spec.start_s - t_first) * fs - 1e-6))
        if k0 < 0 or k0 >= n_file:
            raise ForeignDataError(
                f"{path}: --start-s {spec.start_s:g} lies outside the data ({t_first:g} .. {t_first + (n_file - 1) / fs:g} s)"
            )
    n_min = int(math.ceil(min_window_s(grid) * fs))
    need = f"the ARX grid needs at least {min_window_s(grid):g} s ({int(min_window_s(grid) * 25)} samples at 25 Hz)"
    omega = forcing.all if forcing else np.zeros(0)
    if window_s is not None:
        n_w = int(round(window_s * fs))
        if spec.start_s is None:
            k0 = n_file - n_w
        if k0 < 0 or k0 + n_w > n_file:
            raise ForeignDataError(
                f"{path}: the window of {window_s:g} s (from {t_first + max(k0, 0) / fs:g} s) does not fit in the "
                f"{n_file / fs:g} s of data"
            )
        dev = 0.0
        if omega.size:
            bins, dev = _bins_of(omega, n_w, fs)
            if dev > BIN_TOLERANCE or not _bins_valid(bins, n_w):
                raise ForeignDataError(
                    f"{path}: the forcing frequencies do not fit the {n_w / fs:g} s window (a frequency lies "
                    f"{dev:.2f} bins from the nearest DFT bin, at most {BIN_TOLERANCE:g}, or two share a bin); "
                    "the window must hold an integer number of periods of every sine"
                )
    elif omega.size:
        found = _periodic_window(omega, n_min, n_file - k0, fs)
        if found is None:
            raise ForeignDataError(
                f"{path}: no window of {n_min / fs:g} .. {(n_file - k0) / fs:g} s holds an integer number of periods "
                f"of every forcing frequency (within {BIN_TOLERANCE:g} bins); check the frequencies (rad/s) or give "
                "--window-s (and --start-s)"
            )
        n_w, dev = found
        if spec.start_s is None:
            k0 = n_file - n_w
        notes.append(f"window periodic in the forcing frequencies (at most {dev:.3f} bins off)")
    else:
        n_w, dev = n_file - k0, 0.0
    if n_w < n_min:
        raise ForeignDataError(f"{path}: the window has {n_w / fs:g} s ({n_w} samples at {fs:g} Hz); {need}")
    s = slice(k0, k0 + n_w)
    u, e = cols[spec.u][s].copy(), cols[spec.e][s].copy()
    x = cols[x_col][s].copy() if x_col is not None else None

    n_t = n_d = ()
    w_t = w_d = ()
    if forcing is not None:
        if x is None:
            raise ForeignDataError(
                f"{path}: the FC estimates (--forcing-freqs) need x; give --x COLUMN or leave out --forcing-freqs"
            )
        if forcing.split:
            w_t, w_d = tuple(sorted(forcing.target)), tuple(sorted(forcing.disturbance))
        else:
            b_all, _ = _bins_of(omega, n_w, fs)
            it, id_ = _classify(path, omega, b_all, e, x)
            w_t, w_d = tuple(float(omega[i]) for i in it), tuple(float(omega[i]) for i in id_)
        n_t = tuple(int(b) for b in _bins_of(np.asarray(w_t), n_w, fs)[0])
        n_d = tuple(int(b) for b in _bins_of(np.asarray(w_d), n_w, fs)[0])
    subject, condition, run_id = group_names(path, root, spec)
    return ForeignRun(
        path=path,
        format=fmt,
        u=u,
        e=e,
        x=x,
        fs_hz=fs,
        t0_s=t_first + k0 / fs,
        columns=roles,
        units={r: units.get(c) for r, c in roles.items()},
        n_file=n_file,
        jitter=jitter,
        n_target=n_t,
        n_disturbance=n_d,
        omega_target=w_t,
        omega_disturbance=w_d,
        bin_deviation=dev,
        subject=subject,
        condition=condition,
        run_id=run_id,
        notes=notes,
    )
