"""The paper's figures from analysis results (matplotlib figures drawn without pyplot, PNG files).

* Fig. 6a: fraction of selected models with an output response H_px versus c, per condition.
* Fig. 6b: VAF of the selected model versus c, per condition.
* Fig. 7:  Bode plot of the selected models for a few c values with FC estimates as markers.
* Fig. 8b: critical c per condition as box plots over subjects.

Each function takes result dicts as written by :mod:`hoexp.analysis.report` and a path.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np  # noqa: E402
from matplotlib.figure import Figure

from hoexp.analysis.arx import ArxModel  # noqa: E402

CONDITION_COLORS = {"C0": "tab:blue", "C1": "tab:orange", "C2": "tab:green", "C3": "tab:red", "P0": "tab:purple"}


def _by_condition(results: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = defaultdict(list)
    for r in results:
        out[str(r["condition"])].append(r)
    return dict(sorted(out.items()))


def _color(condition: str):
    return CONDITION_COLORS.get(condition)


def output_response_fraction(results: list[dict]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per condition: (c, percentage of results whose selected model has H_px)."""
    out = {}
    for cond, items in _by_condition(results).items():
        c = np.asarray(items[0]["sweep"]["c"])
        frac = np.mean([r["sweep"]["output_response"] for r in items], axis=0) * 100
        out[cond] = (c, frac)
    return out


def _versus_c(curves: dict, path: Path, ylabel: str, title: str, ylim=None) -> Path:
    """One line per condition of (c, value) curves: the layout of Figs. 6a and 6b."""
    fig = Figure(figsize=(6.4, 4.0), dpi=120)
    ax = fig.subplots()
    for label, (cond, c, values) in curves.items():
        ax.plot(c, values, label=label, color=_color(cond), lw=1.8)
    ax.set_xlabel("c, -")
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    return path


def fig6a(results: list[dict], path: Path, title: str = "") -> Path:
    """Fig. 6a: percentage of results whose selected model has an output response, versus c."""
    groups = _by_condition(results)
    curves = {
        f"{cond} (n={len(groups[cond])})": (cond, c, frac)
        for cond, (c, frac) in output_response_fraction(results).items()
    }
    return _versus_c(
        curves, path, "selected models with $H_{p_x}$, %", title or "Fig. 6a: output response versus c", ylim=(-3, 103)
    )


def fig6b(results: list[dict], path: Path, title: str = "") -> Path:
    """Fig. 6b: mean VAF of the selected model versus c."""
    curves = {
        cond: (cond, np.asarray(items[0]["sweep"]["c"]), np.nanmean([r["sweep"]["vaf"] for r in items], axis=0))
        for cond, items in _by_condition(results).items()
    }
    return _versus_c(curves, path, "VAF of the selected model, %", title or "Fig. 6b: VAF versus c")


def _model(s: dict, fs_hz: float) -> ArxModel:
    return ArxModel(
        n_a=s["n_a"],
        n_be=s["n_be"],
        n_bx=s["n_bx"],
        n_ke=s["n_ke"],
        n_kx=s["n_kx"],
        a=np.asarray(s["a"]),
        b_e=np.asarray(s["b_e"]),
        b_x=np.asarray(s["b_x"]),
        V=s["V"],
        VAF=s["VAF"],
        d=s["d"],
        stable=True,
        fs_hz=fs_hz,
    )


def fig7(result: dict, path: Path, c_values=None, title: str = "") -> Path:
    """Bode plot of the selected models of one result for a few c, with FC markers."""
    fs = result["fs_hz"]
    chosen = [s for s in result["selected"] if c_values is None or s["c"] in c_values][:4]
    w = np.geomspace(0.2, min(30.0, 0.95 * np.pi * fs), 400)
    fig = Figure(figsize=(9, 6), dpi=110)
    axes = fig.subplots(2, 2, sharex=True)
    for s in chosen:
        h_pe, h_px = _model(s, fs).frequency_response(w)
        label = f"c = {s['c']:g}: ({s['n_a']},{s['n_be']},{s['n_bx']},{s['n_ke']},{s['n_kx']}), VAF {s['VAF']:.1f}%"
        for col, h in enumerate((h_pe, h_px)):
            if col == 1 and not s["has_output_response"]:
                continue
            axes[0, col].loglog(w, np.abs(h), label=label)
            axes[1, col].semilogx(w, np.degrees(np.unwrap(np.angle(h))))
    fc = result.get("fc")
    if fc:
        wf = np.asarray(fc["omega"])
        for col, key in enumerate(("H_pe", "H_px")):
            h = np.array([complex(re, im) for re, im in fc[key]])
            axes[0, col].loglog(wf, np.abs(h), "ko", ms=4, mfc="none", label="FC")
            axes[1, col].semilogx(wf, np.degrees(np.unwrap(np.angle(h))), "ko", ms=4, mfc="none")
    for col, name in enumerate(("$H_{p_e}$", "$H_{p_x}$")):
        axes[0, col].set_title(name)
        axes[0, col].set_ylabel("magnitude, -")
        axes[1, col].set_ylabel("phase, deg")
        axes[1, col].set_xlabel("frequency, rad/s")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title or f"Fig. 7: subject {result.get('subject')}, {result.get('condition')}")
    fig.tight_layout()
    fig.savefig(path)
    return path


def fig8b(results: list[dict], path: Path, title: str = "") -> Path:
    """Critical c per condition over subjects (inf drawn at the top of the axis)."""
    groups = _by_condition(results)
    data, labels = [], []
    top = 60.0
    for cond, items in groups.items():
        vals = [r["critical_c"] for r in items]
        data.append([top if v == "inf" else (np.nan if v is None else float(v)) for v in vals])
        labels.append(cond)
    fig = Figure(figsize=(6.4, 4.0), dpi=120)
    ax = fig.subplots()
    if data:
        ax.boxplot(data, whis=(0, 100))
        ax.set_xticks(range(1, len(labels) + 1), labels)
        for i, vals in enumerate(data, start=1):
            ax.plot(np.full(len(vals), i), vals, "k.", alpha=0.6)
    ax.set_ylabel("critical c, -")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title or "Fig. 8b: critical c per condition")
    fig.tight_layout()
    fig.savefig(path)
    return path
