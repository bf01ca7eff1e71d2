"""Figures of the Monte Carlo study (matplotlib figures drawn without pyplot, PNG).

* :func:`fig9`: one panel per condition, one curve per F_n (percentage of realizations whose
  selected model has an output response versus c), the experiment curve in thick gray, as the
  paper's Fig. 9.
* :func:`fig9_kc`: the same curves of two or more studies that differ in Kc, overlaid.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from hoexp.montecarlo.summary import Curve

__all__ = ["fig9", "fig9_kc"]

_NICE = (5, 10, 15, 20, 30, 40, 50, 60)


def _x_max(curves) -> float:
    """A readable c range: a little beyond the last c at which any curve is above zero."""
    last = 0.0
    for cur in curves:
        nz = np.flatnonzero(np.asarray(cur.fraction) > 0)
        if nz.size:
            last = max(last, float(cur.c[nz[-1]]))
    want = last * 1.15 + 0.5
    return float(next((n for n in _NICE if n >= want), _NICE[-1]))


def _panels(n: int):
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.2 * cols, 3.3 * rows), dpi=110)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_axis_off()
    return fig, list(axes.flat[:n])


def _legend(fig, axes) -> None:
    """In the free panel slot if there is one, else inside the last panel."""
    handles, labels = axes[0].get_legend_handles_labels()
    spare = [ax for ax in fig.axes if not ax.axison]
    if spare:
        spare[0].legend(handles, labels, loc="center", fontsize=9, frameon=False)
    else:
        axes[-1].legend(handles, labels, loc="upper right", fontsize=7, framealpha=0.8)


def _fn_colors(f_ns):
    cmap = colormaps["viridis"]
    return {f: cmap(0.9 * i / max(len(f_ns) - 1, 1)) for i, f in enumerate(f_ns)}


def _style(ax, cond: str, description: str, xmax: float) -> None:
    ax.set_title(f"{cond}" + (f": {description}" if description else ""), fontsize=10)
    ax.set_xlim(0, xmax)
    ax.set_ylim(-3, 103)
    ax.set_xlabel("c, -")
    ax.set_ylabel("selected models with $H_{p_x}$, %")
    ax.grid(alpha=0.3)


def fig9(
    sim: dict[tuple[str, float], Curve],
    path,
    *,
    experiment: dict | None = None,
    kc: float | None = None,
    descriptions: dict | None = None,
    title: str = "",
) -> Path:
    """Paper Fig. 9: per condition, the output-response percentage versus c for every F_n.

    Parameters
    ----------
    sim : dict
        ``(condition, f_n) -> Curve`` (:func:`hoexp.montecarlo.summary.curves`).
    path : path
        PNG to write.
    experiment : dict, optional
        ``condition -> dict(curve=Curve, ...)`` (:func:`hoexp.montecarlo.compare.experiment_curves`),
        drawn as a thick gray line.
    kc : float, optional
        Shown in the title.
    descriptions : dict, optional
        Condition descriptions for the panel titles.
    """
    conds = list(dict.fromkeys(c for c, _ in sim))
    f_ns = sorted({f for _, f in sim})
    colors = _fn_colors(f_ns)
    fig, axes = _panels(len(conds))
    for ax, cond in zip(axes, conds):
        drawn = [sim[(cond, f)] for f in f_ns if (cond, f) in sim]
        exp = (experiment or {}).get(cond)
        if exp is not None:
            e = exp["curve"]
            ax.plot(e.c, 100 * e.fraction, color="0.6", lw=5, alpha=0.8, label=f"experiment (n={e.n})", zorder=1)
            drawn.append(e)
        for f in f_ns:
            cur = sim.get((cond, f))
            if cur is not None:
                ax.plot(cur.c, 100 * cur.fraction, color=colors[f], lw=1.4, label=f"$F_n$ = {f:g}", zorder=2)
        _style(ax, cond, (descriptions or {}).get(cond, ""), _x_max(drawn))
    n = max((cur.n for cur in sim.values()), default=0)
    _legend(fig, axes)
    head = title or "Fig. 9: identified $H_{p_x}$ versus c for different noise intensity levels"
    fig.suptitle(head + (f" (Kc = {kc:g}, {n} realizations per curve)" if kc is not None else ""), fontsize=10)
    fig.tight_layout(rect=(0, 0.0, 1, 0.96))
    fig.savefig(path)
    return Path(path)


def fig9_kc(
    studies: dict[float, dict[tuple[str, float], Curve]],
    path,
    *,
    f_ns=None,
    experiment: dict | None = None,
    title: str = "",
) -> Path:
    """Selection curves of studies at different Kc overlaid (solid, dashed, ... per Kc).

    Parameters
    ----------
    studies : dict
        ``kc -> {(condition, f_n): Curve}``.
    path : path
    f_ns : sequence of float, optional
        The noise levels to draw (default: all in common).
    experiment : dict, optional
        As for :func:`fig9`.
    """
    kcs = sorted(studies)
    common = set.intersection(*({f for _, f in s} for s in studies.values()))
    f_ns = sorted(common if f_ns is None else set(f_ns) & common)
    conds = list(dict.fromkeys(c for s in studies.values() for c, _ in s))
    colors = _fn_colors(f_ns)
    styles = ["-", "--", ":", "-."]
    fig, axes = _panels(len(conds))
    for ax, cond in zip(axes, conds):
        drawn = []
        exp = (experiment or {}).get(cond)
        if exp is not None:
            ax.plot(
                exp["curve"].c, 100 * exp["curve"].fraction, color="0.6", lw=5, alpha=0.8, label="experiment", zorder=1
            )
            drawn.append(exp["curve"])
        for j, kc in enumerate(kcs):
            for f in f_ns:
                cur = studies[kc].get((cond, f))
                if cur is not None:
                    ax.plot(
                        cur.c,
                        100 * cur.fraction,
                        color=colors[f],
                        ls=styles[j % len(styles)],
                        lw=1.4,
                        label=f"Kc = {kc:g}, $F_n$ = {f:g}",
                        zorder=2,
                    )
                    drawn.append(cur)
        _style(ax, cond, "", _x_max(drawn))
    _legend(fig, axes)
    fig.suptitle(title or "Selection curves at different controlled-element gains Kc", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path)
    return Path(path)
