"""Forcing frequencies and the measurement window of a foreign run.

:class:`Forcing` holds the experiment's forcing frequencies (rad/s) as ``--forcing-freqs`` gives
them (:func:`parse_forcing`: a list, a YAML file or a hoexp plan). The window helpers find their
DFT bins in a window (:func:`_bins_of`), the longest window in which every forcing frequency lies
within :data:`BIN_TOLERANCE` of a distinct bin (:func:`_periodic_window`), split a flat list into
target and disturbance frequencies from the data (:func:`_classify`), and give the shortest
window an ARX grid can be fitted on (:func:`min_window_s`). See ``docs/foreign-data.md``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoexp.analysis.grid import ArxGrid
from hoexp.analysis.resample import IDENTIFICATION_RATE_HZ
from hoexp.errors import UsageError
from hoexp.exchange.tables import ForeignDataError

__all__ = ["BIN_TOLERANCE", "Forcing", "parse_forcing", "min_window_s"]

BIN_TOLERANCE = 0.05
"""Largest distance of a forcing frequency from a DFT bin of the window, in bins."""


@dataclass(frozen=True)
class Forcing:
    """Forcing frequencies of the experiment, rad/s.

    Either split into ``target`` and ``disturbance`` (as in a YAML file), or one flat list
    ``frequencies`` that :func:`hoexp.exchange.foreign.load_run` splits from the data: with ``e = f_t - x`` the target
    is ``f_t = e + x``, which has power at the target frequencies and none at the
    disturbance frequencies.
    """

    target: tuple[float, ...] = ()
    disturbance: tuple[float, ...] = ()
    frequencies: tuple[float, ...] = ()
    window_s: float | None = None
    source: str = ""

    @property
    def split(self) -> bool:
        return bool(self.target or self.disturbance)

    @property
    def all(self) -> np.ndarray:
        return np.sort(np.asarray(self.target + self.disturbance + self.frequencies, dtype=float))


def _freq_list(values, where: str) -> tuple[float, ...]:
    if isinstance(values, (int, float)):
        values = [values]
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ForeignDataError(f"{where}: give a list of frequencies in rad/s, got {values!r}") from None
    if not out or any(not (math.isfinite(v) and v > 0) for v in out):
        raise ForeignDataError(f"{where}: frequencies must be positive numbers (rad/s), got {list(values)!r}")
    if len(set(out)) != len(out):
        raise ForeignDataError(f"{where}: a frequency is given twice: {sorted(out)}")
    return out


def parse_forcing(text: str) -> Forcing:
    """``--forcing-freqs``: a comma-separated list of rad/s, or a YAML file.

    The YAML file holds ``target`` and ``disturbance`` (lists of rad/s; or ``frequencies`` for one
    list to be split from the data) and optionally ``window_s``; or it is a hoexp plan, whose
    ``forcing`` bins ``n`` and ``timing.measurement_window_s`` give ``2 pi n / window_s``.
    """
    text = str(text).strip()
    if not re.fullmatch(r"[\d.,;\s eE+-]+", text):
        return _forcing_yaml(Path(text))
    try:
        values = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
    except ValueError:
        raise UsageError(
            f"--forcing-freqs {text!r}: give comma-separated frequencies in rad/s (e.g. 0.23,0.38,0.69) or a YAML file"
        ) from None
    return Forcing(frequencies=_freq_list(values, "--forcing-freqs"), source="--forcing-freqs")


def _forcing_yaml(path: Path) -> Forcing:
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ForeignDataError(f"{path}: cannot read the forcing file ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise ForeignDataError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ForeignDataError(f"{path}: expected a mapping with 'target' and 'disturbance' (rad/s)")
    where = str(path)
    window = data.get("window_s")
    forcing = data.get("forcing")
    if isinstance(forcing, dict) and isinstance(data.get("timing"), dict):  # a hoexp plan
        window = data["timing"].get("measurement_window_s")
        try:
            w = float(window)
            bins = {k: [int(s["n"]) for s in forcing.get(k) or []] for k in ("target", "disturbance")}
        except (TypeError, ValueError, KeyError):
            raise ForeignDataError(
                f"{where}: a plan's forcing needs 'n' for every sinusoid and timing.measurement_window_s"
            ) from None
        t, d = (tuple(2 * math.pi * n / w for n in bins[k]) for k in ("target", "disturbance"))
        target, disturbance = _freq_list(t, where + ": target"), _freq_list(d, where + ": disturbance")
        return Forcing(target=target, disturbance=disturbance, window_s=w, source=where)
    known = {"target", "disturbance", "frequencies", "window_s"}
    if set(data) - known:
        raise ForeignDataError(
            f"{where}: unknown key(s) {sorted(set(data) - known)}; known: target, disturbance (rad/s), "
            "frequencies (one list, split from the data), window_s"
        )
    if window is not None:
        try:
            ok = math.isfinite(float(window)) and float(window) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ForeignDataError(f"{where}: window_s must be a positive number of seconds, got {window!r}")
        window = float(window)
    if "frequencies" in data:
        if "target" in data or "disturbance" in data:
            raise ForeignDataError(f"{where}: give either 'frequencies' or 'target' and 'disturbance', not both")
        return Forcing(frequencies=_freq_list(data["frequencies"], where), window_s=window, source=where)
    if "target" not in data or "disturbance" not in data:
        raise ForeignDataError(f"{where}: give both 'target' and 'disturbance' (lists of rad/s), or 'frequencies'")
    t = _freq_list(data["target"], where + ": target")
    d = _freq_list(data["disturbance"], where + ": disturbance")
    if set(t) & set(d):
        raise ForeignDataError(f"{where}: frequencies both in target and disturbance: {sorted(set(t) & set(d))}")
    return Forcing(target=t, disturbance=d, window_s=window, source=where)


def min_window_s(grid: ArxGrid) -> float:
    """Shortest window the grid can be fitted on, s (at 25 Hz)."""
    t25 = 2 * (grid.max_lag + grid.max_parameters + 1)
    return t25 / IDENTIFICATION_RATE_HZ


def _bins_of(omega: np.ndarray, n: int, fs: float) -> tuple[np.ndarray, float]:
    b = omega * n / (2 * np.pi * fs)
    r = np.round(b)
    return r.astype(np.int64), float(np.max(np.abs(b - r))) if b.size else 0.0


def _bins_valid(bins: np.ndarray, n: int) -> bool:
    return bins.size > 0 and bins.min() >= 1 and bins.max() < (n + 1) // 2 and np.unique(bins).size == bins.size


def _periodic_window(omega: np.ndarray, n_min: int, n_max: int, fs: float) -> tuple[int, float] | None:
    """A window length (samples, ``n_min .. n_max``) in which every forcing frequency lies within
    :data:`BIN_TOLERANCE` of a distinct DFT bin: among the longest stretch of such lengths (the one
    nearest `n_max`), the length whose bins the frequencies fit best — not necessarily the longest."""
    stretch: list[tuple[float, int]] = []  # (deviation, -length) of the fitting lengths, longest first
    hi = n_max
    while hi >= n_min:  # scan down in chunks (a long file has many candidate lengths)
        n = np.arange(hi, max(n_min, hi - 4095) - 1, -1)
        b = omega[None, :] * n[:, None] / (2 * np.pi * fs)
        dev = np.max(np.abs(b - np.round(b)), axis=1)
        fits = dev <= BIN_TOLERANCE
        for k in np.flatnonzero(fits):
            fits[k] = _bins_valid(np.round(b[k]).astype(np.int64), int(n[k]))
        if stretch and not fits[0]:
            break  # the stretch ended at the chunk's border
        if fits.any():
            first = int(np.argmax(fits))
            if stretch and first:
                break
            rest = np.flatnonzero(~fits[first:])
            end = first + int(rest[0]) if rest.size else n.size
            stretch += [(float(dev[k]), -int(n[k])) for k in range(first, end)]
            if end < n.size:
                break
        hi = int(n[-1]) - 1
    if not stretch:
        return None
    dev_best, n_best = min(stretch)  # closest to the bins; on a tie the longer
    return -n_best, dev_best


def _classify(path, omega, bins, e, x) -> tuple[list[int], list[int]]:
    """Split the forcing bins into target and disturbance bins: f_t = e + x has power at the
    target bins only (the disturbance acts on x, and e = f_t - x cancels it)."""
    E, X = np.fft.rfft(e), np.fft.rfft(x)
    Ft = E + X
    ratio = np.abs(Ft[bins]) / np.maximum(np.abs(E[bins]) + np.abs(X[bins]), 1e-300)
    t = [i for i, r in enumerate(ratio) if r >= 0.2]
    d = [i for i, r in enumerate(ratio) if r <= 0.05]
    unclear = [i for i in range(len(bins)) if i not in t and i not in d]
    if unclear or not t or not d:
        detail = ", ".join(f"{omega[i]:.4g} rad/s: {ratio[i]:.2f}" for i in range(len(bins)))
        why = (
            "some frequencies are neither clearly target nor disturbance frequencies"
            if unclear
            else f"all frequencies look like {'target' if t else 'disturbance'} frequencies"
        )
        raise ForeignDataError(
            f"{path}: cannot split the forcing frequencies into target and disturbance from the data ({why}; "
            f"|f_t| / (|e| + |x|) with f_t = e + x, target >= 0.2, disturbance <= 0.05: {detail}); give them "
            "separately in a YAML file (target: [...], disturbance: [...])"
        )
    return t, d
