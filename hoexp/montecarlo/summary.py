"""Summary tables of a Monte Carlo study, rebuilt from the stored per-realization results.

* ``fig9.csv``: one row per condition, F_n and c of the sweep (:data:`hoexp.analysis.report.C_SWEEP`,
  0 to 60 in steps of 0.1, so c = 1, 3, 5, 10 are rows): the fraction of realizations whose
  selected model has an output response (paper Fig. 9) and the mean VAF of the selected models.
* ``realizations.csv``: one row per realization: seed, K_n, measured F_n (per run and of the
  averaged data), critical c and the selected orders, VAF and output response at c = 1, 3, 5, 10.

The thresholds used for ``recommended_c.json`` (:data:`FALSE_POSITIVE_MAX`, :data:`TRUE_POSITIVE_MIN`)
live here; :mod:`hoexp.montecarlo.recommend` computes and writes that file.

Every curve carries its binomial 95 % confidence band (:func:`clopper_pearson`). Computation
only: :mod:`hoexp.montecarlo.figures` draws.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoexp.montecarlo.study import SELECTED_C
from hoexp.reports.report import C_SWEEP

__all__ = [
    "CI_LEVEL",
    "CI_METHOD",
    "FALSE_POSITIVE_MAX",
    "FIG9_COLUMNS",
    "TRUE_POSITIVE_MIN",
    "Curve",
    "clopper_pearson",
    "critical_c_quartiles",
    "curves",
    "read_folder",
    "write_fig9",
    "write_realizations",
]

FIG9_COLUMNS = ["condition", "f_n", "c", "output_response_fraction", "mean_vaf"]

CI_LEVEL = 0.95
"""Confidence level of the curves' bands and of the bounds' ranges (two-sided)."""
CI_METHOD = "Clopper-Pearson (exact binomial, scipy.stats.beta), two-sided"
FALSE_POSITIVE_MAX = 0.05
"""Largest fraction of false positives (H_px selected, none simulated) the lower bound of c allows."""
TRUE_POSITIVE_MIN = 0.95
"""Smallest fraction of found output responses (H_px simulated) the upper bound of c allows."""


@dataclass(frozen=True)
class Curve:
    """Selection curve of one condition and F_n over the c sweep.

    Attributes
    ----------
    c : ndarray
    fraction : ndarray
        Fraction (0-1) of realizations whose selected model has an output response.
    mean_vaf : ndarray
        Mean VAF (percent) of the selected models.
    n : int
        Realizations that entered (failed identifications excluded).
    ci_low, ci_high : ndarray or None
        The fraction's two-sided 95 % Clopper-Pearson interval at every c (None for curves
        that are not binomial estimates, e.g. the experiment's).
    """

    c: np.ndarray
    fraction: np.ndarray
    mean_vaf: np.ndarray
    n: int
    ci_low: np.ndarray | None = None
    ci_high: np.ndarray | None = None

    @property
    def count(self) -> np.ndarray:
        """Realizations with an output response at every c (fraction times n, as whole numbers)."""
        return np.rint(np.asarray(self.fraction, float) * self.n)


def clopper_pearson(k, n, level: float = CI_LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided Clopper-Pearson (exact) confidence interval of a binomial fraction k / n.

    ``lo = Beta^-1(alpha/2; k, n - k + 1)`` (0 for k = 0) and
    ``hi = Beta^-1(1 - alpha/2; k + 1, n - k)`` (1 for k = n), alpha = 1 - `level`: the
    interval of ``scipy.stats.binomtest(k, n).proportion_ci(level, method="exact")``.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 100)
    >>> float(lo), round(float(hi), 4)
    (0.0, 0.0362)
    """
    from scipy.stats import beta

    k = np.asarray(k, dtype=float)
    n = np.broadcast_to(np.asarray(n, dtype=float), k.shape)
    if np.any(k < 0) or np.any(k > n) or np.any(n < 1):
        raise ValueError("clopper_pearson needs 0 <= k <= n and n >= 1")
    alpha = 1.0 - float(level)
    lo = np.where(k > 0, beta.ppf(alpha / 2, np.maximum(k, 1), n - k + 1), 0.0)
    hi = np.where(k < n, beta.ppf(1 - alpha / 2, k + 1, np.maximum(n - k, 1)), 1.0)
    return lo, hi


def curves(results: list[dict]) -> dict[tuple[str, float], Curve]:
    """Per (condition, F_n), in the order first met, the curve over the c sweep."""
    groups: dict[tuple[str, float], list[dict]] = defaultdict(list)
    for r in results:
        if "error" not in r:
            groups[(r["condition"], float(r["f_n"]))].append(r)
    out = {}
    for key, items in groups.items():
        resp = np.array([r["output_response"] for r in items], dtype=float)
        vaf = np.array([r["vaf"] for r in items], dtype=float)
        with np.errstate(all="ignore"):
            mean_vaf = np.nanmean(vaf, axis=0) if np.isfinite(vaf).any() else np.full(C_SWEEP.size, np.nan)
        lo, hi = clopper_pearson(resp.sum(axis=0), len(items))
        out[key] = Curve(C_SWEEP.copy(), resp.mean(axis=0), mean_vaf, len(items), lo, hi)
    return out


def read_folder(out, seed: int | None = None) -> list[dict]:
    """Every stored result of a study folder (optionally of one seed), sorted like a study's.

    Unlike :func:`hoexp.montecarlo.runner.load_results` this needs no :class:`StudySpec`:
    handy to compare finished studies (e.g. two values of Kc) after the fact.
    """
    pattern = f"r*_s{int(seed)}.json" if seed is not None else "r*_s*.json"
    results = [json.loads(p.read_text(encoding="utf-8")) for p in Path(out).glob(f"results/*/*/{pattern}")]
    return sorted(results, key=lambda r: (r["condition"], r["f_n"], r["seed"], r["realization"]))


def _num(v: float, digits: int = 6) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}".rstrip("0").rstrip(".")


def write_fig9(path: Path, curve_map: dict[tuple[str, float], Curve]) -> Path:
    """``fig9.csv`` with :data:`FIG9_COLUMNS`."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(FIG9_COLUMNS)
        for (cond, f_n), cur in curve_map.items():
            for c, frac, vaf in zip(cur.c, cur.fraction, cur.mean_vaf):
                w.writerow([cond, f"{f_n:g}", f"{c:g}", _num(float(frac)), _num(float(vaf), 4)])
    return path


REALIZATION_COLUMNS = (
    ["condition", "f_n", "k_n", "kc", "average_runs", "realization", "seed", "critical_c"]
    + ["f_n_measured", "f_avg_measured", "rms_e_deg"]
    + [f"c{c:g}_{k}" for c in SELECTED_C for k in ("orders", "vaf", "output_response")]
    + ["error"]
)


def write_realizations(path: Path, results: list[dict]) -> Path:
    """``realizations.csv``: one row per realization (columns :data:`REALIZATION_COLUMNS`)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=REALIZATION_COLUMNS)
        w.writeheader()
        for r in results:
            row = {
                k: r.get(k)
                for k in ("condition", "realization", "seed", "critical_c", "f_n_measured", "rms_e_deg", "error")
            }
            row.update(f_n=f"{r['f_n']:g}", k_n=_num(r["k_n"], 6), kc=f"{r['kc']:g}")
            # files written before --average-runs are single runs: the averaged data are the run
            row.update(average_runs=r.get("average_runs", 1), f_avg_measured=r.get("f_avg_measured", r["f_n_measured"]))
            for s in r.get("selected", []):
                tag = f"c{s['c']:g}"
                row[f"{tag}_orders"] = "({},{},{},{},{})".format(*s["orders"])
                row[f"{tag}_vaf"] = _num(s["VAF"], 3)
                row[f"{tag}_output_response"] = int(s["has_output_response"])
            w.writerow(row)
    return path


def critical_c_quartiles(results: list[dict]) -> dict[tuple[str, float], tuple[float, float, float]]:
    """Per (condition, F_n): 25th, 50th and 75th percentile of the critical c (inf counts as large)."""
    groups: dict[tuple[str, float], list[float]] = defaultdict(list)
    for r in results:
        if "error" not in r:
            v = r["critical_c"]
            groups[(r["condition"], float(r["f_n"]))].append(math.inf if v == "inf" else float(v))
    return {k: tuple(float(q) for q in np.percentile(v, [25, 50, 75])) for k, v in groups.items()}


def format_summary(curve_map: dict[tuple[str, float], Curve], quartiles, f_avg: dict | None = None) -> str:
    """Plain-text table: output-response percentage at c = 1, 3, 5, 10 and the median critical c.

    `f_avg` (``(condition, f_n) -> (measured, expected)``, for averaged runs) adds the measured
    and the closed-form F_n of the averaged data.
    """
    idx = [int(np.argmin(np.abs(C_SWEEP - c))) for c in SELECTED_C]
    head = (
        "condition  F_n    n   " + "".join(f"H_px% c={c:<4g}" for c in SELECTED_C) + "  critical c (q25 / median / q75)"
    )
    if f_avg:
        head += "   F_avg measured / expected"
    lines = [head]
    for (cond, f_n), cur in curve_map.items():
        q = quartiles.get((cond, f_n), (math.nan,) * 3)
        cells = "".join(f"{100 * cur.fraction[i]:>10.0f}  " for i in idx)
        line = f"{cond:<9}  {f_n:<5g} {cur.n:>4}  {cells}  {q[0]:6.2f} / {q[1]:6.2f} / {q[2]:6.2f}"
        if f_avg and (cond, f_n) in f_avg:
            line += "   {:.4f} / {:.4f}".format(*f_avg[(cond, f_n)])
        lines.append(line)
    return "\n".join(lines)


def mean_f_avg(results: list[dict]) -> dict[tuple[str, float], float]:
    """Per (condition, F_n): the mean over realizations of the measured F_n of the averaged data."""
    groups: dict[tuple[str, float], list[float]] = defaultdict(list)
    for r in results:
        groups[(r["condition"], float(r["f_n"]))].append(float(r.get("f_avg_measured", r["f_n_measured"])))
    return {k: float(np.mean(v)) for k, v in groups.items()}
