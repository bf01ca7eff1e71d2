"""Fig. 10 of the paper: the fitted operator parameters per condition and subject.

One panel per parameter; per condition one marker per subject with its 95 % bounds (error
bars, coloured by condition as in :mod:`hoexp.reports.figures`), subjects side by side, and
the mean over subjects as a black marker.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hoexp.reports.figures import _color
from hoexp.reports.opfit import PARAMETER_KEYS

LABELS = {
    "k_pe": "K_pe, -",
    "t_lead_s": "T_L, s",
    "tau_e_s": "tau_e, s",
    "k_px": "K_px, -",
    "tau_x_s": "tau_x, s",
    "omega_nm_rad_s": "omega_nm, rad/s",
    "zeta_nm": "zeta_nm, -",
}


def fig10(subject_rows: list[dict], means: list[dict], path: Path) -> Path:
    """Draw Fig. 10 from each subject's estimate (:func:`~hoexp.reports.opfit_report.per_subject`)
    and the means (:func:`~hoexp.reports.opfit_report.table4`) into `path` (PNG)."""
    conditions = sorted({str(r["condition"]) for r in subject_rows})
    subjects = sorted({str(r["subject"]) for r in subject_rows})
    keys = [k for k in PARAMETER_KEYS if any(k in r for r in subject_rows)]
    fig = Figure(figsize=(10.0, 2.2 * ((len(keys) + 1) // 2) + 0.6), dpi=120)
    axes = fig.subplots((len(keys) + 1) // 2, 2, squeeze=False).ravel()
    width = 0.6
    offsets = np.linspace(-width / 2, width / 2, len(subjects)) if len(subjects) > 1 else np.zeros(1)
    for ax, key in zip(axes, keys):
        for ci, cond in enumerate(conditions):
            for si, subj in enumerate(subjects):
                r = next((r for r in subject_rows if str(r["condition"]) == cond and str(r["subject"]) == subj), None)
                if r is None or key not in r:
                    continue
                v = r[key]
                err = [[max(v - r[f"{key}_lo"], 0.0)], [max(r[f"{key}_hi"] - v, 0.0)]]
                ax.errorbar(ci + offsets[si], v, yerr=err, fmt="o", ms=3.5, color=_color(cond), capsize=2, lw=1)
            m = next((m for m in means if str(m["condition"]) == cond and key in m), None)
            if m is not None:
                ax.plot(ci, m[key], marker="s", color="black", ms=6, ls="none")
        ax.set_xticks(range(len(conditions)), conditions)
        ax.set_xlim(-0.6, len(conditions) - 0.4)
        ax.set_ylabel(LABELS[key])
        ax.grid(alpha=0.3)
    for ax in axes[len(keys) :]:
        ax.set_visible(False)
    fig.suptitle(f"Operator model parameters: {len(subjects)} subjects, 95 % bounds; black: mean over subjects")
    fig.tight_layout()
    fig.savefig(path)
    return path
