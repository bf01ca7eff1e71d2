"""Analysis results next to a replayed run: Bode plot against the FC estimates, and c sweeps.

Rerun has no logarithmic plot axes, so the charts are drawn as static 2D line strips in a chart
frame of their own (x = log10 of the frequency for the Bode plots), each under its own
``/analysis/...`` origin, shown by the *analysis* tab of
:func:`hoexp.replay_blueprint.run_blueprint`:

* ``/analysis/bode/H_pe_magnitude``, ``H_pe_phase``, ``H_px_magnitude``, ``H_px_phase``:
  the selected models (one curve per distinct model over the plan's c values) and the FC
  estimates as points;
* ``/analysis/output_response``: percentage of selected models with an output response H_px
  versus c (this run: 0 or 100 %; with other results of the same condition: their fraction);
* ``/analysis/vaf``: VAF of the selected model versus c;
* ``/analysis/summary``: markdown with critical c and the selected orders.

Results are the dicts of :func:`hoexp.analysis.report.analyze_recording` (also written as JSON
by ``hoexp analyze`` into ``<report>/runs/``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from hoexp.errors import HoexpError

__all__ = ["CHART_SIZE", "load_results", "log_analysis", "match_result"]

CHART_SIZE = (820.0, 380.0)
"""Chart frame in scene units (the 2D views fit it)."""
_LEFT, _RIGHT, _TOP, _BOTTOM = 70.0, 230.0, 36.0, 45.0
_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]
_GRID, _FRAME, _TEXT = (90, 90, 90), (200, 200, 200), (230, 230, 230)


@dataclass(frozen=True)
class _Axes:
    xlim: tuple[float, float]
    ylim: tuple[float, float]

    def px(self, x, y) -> np.ndarray:
        w, h = CHART_SIZE
        x, y = np.asarray(x, float), np.asarray(y, float)
        u = _LEFT + (x - self.xlim[0]) / (self.xlim[1] - self.xlim[0]) * (w - _LEFT - _RIGHT)
        v = h - _BOTTOM - (y - self.ylim[0]) / (self.ylim[1] - self.ylim[0]) * (h - _TOP - _BOTTOM)
        return np.stack([u, v], axis=-1)


def _nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    raw = (hi - lo) / max(n, 1)
    step = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    step *= next(m for m in (1, 2, 5, 10) if m * step >= raw)
    return np.arange(math.floor(lo / step) * step, hi + 0.5 * step, step)


def _chart(
    rec, entity: str, axes: _Axes, xticks, xtick_labels, yticks, xlabel: str, ylabel: str, curves=(), points=()
) -> None:
    """Draw a static chart: frame, grid, tick labels, curves (line strips) and points, with a legend."""
    (x0, x1), (y0, y1) = axes.xlim, axes.ylim
    grid = [axes.px([x, x], [y0, y1]) for x in xticks] + [axes.px([x0, x1], [y, y]) for y in yticks]
    rec.log(f"{entity}/grid", rr.LineStrips2D(grid, colors=_GRID, radii=0.5, draw_order=0.0), static=True)
    rec.log(
        f"{entity}/frame",
        rr.LineStrips2D(
            [axes.px([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])], colors=_FRAME, radii=1.0, draw_order=1.0
        ),
        static=True,
    )
    labels = [(axes.px(x, y0) + [0, 14], t) for x, t in zip(xticks, xtick_labels)]
    labels += [(axes.px(x0, y) - [28, 0], f"{y:g}") for y in yticks]
    labels += [(axes.px(0.5 * (x0 + x1), y0) + [0, 32], xlabel), (axes.px(x0, y1) + [90, -20], ylabel)]
    rec.log(
        f"{entity}/labels",
        rr.Points2D([p for p, _ in labels], labels=[t for _, t in labels], radii=0.1, colors=_TEXT, show_labels=True),
        static=True,
    )
    for i, (_name, x, y, color) in enumerate(curves):
        keep = np.isfinite(x) & np.isfinite(y)
        rec.log(
            f"{entity}/curve_{i}",
            rr.LineStrips2D(
                [axes.px(np.asarray(x)[keep], np.asarray(y)[keep])], colors=color, radii=1.5, draw_order=2.0
            ),
            static=True,
        )
    for i, (_name, x, y, color) in enumerate(points):
        rec.log(
            f"{entity}/points_{i}", rr.Points2D(axes.px(x, y), colors=color, radii=4.0, draw_order=3.0), static=True
        )
    legend = [name for name, *_ in curves] + [name for name, *_ in points]
    colors = [c for *_, c in curves] + [c for *_, c in points]
    if legend:
        pos = [axes.px(x1, y1) + [_RIGHT / 2, 12 + 26 * i] for i in range(len(legend))]  # label centred
        rec.log(
            f"{entity}/legend",
            rr.Points2D(pos, labels=legend, colors=colors, radii=4.0, show_labels=True, draw_order=4.0),
            static=True,
        )


def _model_response(s: dict, fs_hz: float, omega: np.ndarray):
    from hoexp.analysis.arx import ArxModel

    model = ArxModel(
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
    return model.frequency_response(omega)


def _fmt(value) -> str:
    return f"{value:.3g}" if isinstance(value, (int, float)) else str(value)


def _orders(s: dict) -> str:
    return "({n_a},{n_be},{n_bx},{n_ke},{n_kx})".format(**s)


def _log_bode(rec, result: dict) -> None:
    fs = float(result["fs_hz"])
    omega = np.geomspace(0.2, min(30.0, 0.95 * math.pi * fs), 300)
    models: dict[str, list] = {}
    for s in result.get("selected", []):  # one curve per distinct model, named by its c values
        models.setdefault(_orders(s), [s, []])[1].append(s["c"])
    fc = result.get("fc") or {}
    w_fc = np.asarray(fc.get("omega", []), float)
    lx = np.log10(omega)
    xticks = np.log10([v for v in (0.2, 0.5, 1, 2, 5, 10, 20, 50) if omega[0] <= v <= omega[-1]])
    xtick_labels = [f"{10**x:g}" for x in xticks]
    for col, key in enumerate(("H_pe", "H_px")):
        curves_mag, curves_ph = [], []
        for i, (orders, (s, cs)) in enumerate(models.items()):
            if key == "H_px" and not s["has_output_response"]:
                continue
            h = _model_response(s, fs, omega)[col]
            name = f"c {'/'.join(f'{c:g}' for c in cs)} {orders}"
            color = _COLORS[i % len(_COLORS)]
            curves_mag.append((name, lx, 20 * np.log10(np.abs(h)), color))
            curves_ph.append((name, lx, np.degrees(np.unwrap(np.angle(h))), color))
        h_fc = np.array([complex(re, im) for re, im in fc.get(key, [])])
        pts_mag = [("FC", np.log10(w_fc), 20 * np.log10(np.abs(h_fc)), (255, 255, 255))] if h_fc.size else []
        pts_ph = [("FC", np.log10(w_fc), np.degrees(np.unwrap(np.angle(h_fc))), (255, 255, 255))] if h_fc.size else []
        for part, curves, pts, unit in (("magnitude", curves_mag, pts_mag, "dB"), ("phase", curves_ph, pts_ph, "deg")):
            ys = np.concatenate([np.asarray(c[2])[np.isfinite(c[2])] for c in curves + pts] or [np.zeros(1)])
            lo, hi = (float(ys.min()), float(ys.max())) if ys.size else (0.0, 1.0)
            if hi - lo < 1e-6:
                lo, hi = lo - 1, hi + 1
            yt = _nice_ticks(lo, hi)
            axes = _Axes((float(lx[0]), float(lx[-1])), (float(yt[0]), float(yt[-1])))
            _chart(
                rec,
                f"analysis/bode/{key}_{part}",
                axes,
                xticks,
                xtick_labels,
                yt,
                "frequency, rad/s",
                f"{key} {part}, {unit}",
                curves,
                pts,
            )


def _log_sweeps(rec, result: dict, others: list[dict]) -> None:
    c = np.asarray(result["sweep"]["c"], float)
    xticks = _nice_ticks(0.0, float(c[-1]), 6)
    axes = _Axes((0.0, float(c[-1])), (0.0, 100.0))
    curves = [("this run", c, 100.0 * np.asarray(result["sweep"]["output_response"], float), _COLORS[0])]
    same = [r for r in others if r.get("condition") == result.get("condition") and "sweep" in r]
    if same:
        frac = 100.0 * np.mean([r["sweep"]["output_response"] for r in same], axis=0)
        curves.append((f"{result.get('condition')}: {len(same)} results", c, frac, _COLORS[1]))
    _chart(
        rec,
        "analysis/output_response",
        axes,
        xticks,
        [f"{x:g}" for x in xticks],
        np.arange(0, 101, 20),
        "c, -",
        "selected models with H_px, %",
        curves,
    )
    vaf = np.asarray(result["sweep"]["vaf"], float)
    finite = vaf[np.isfinite(vaf)]
    yt = _nice_ticks(float(finite.min()) if finite.size else 0.0, float(finite.max()) if finite.size else 100.0)
    _chart(
        rec,
        "analysis/vaf",
        _Axes(axes.xlim, (float(yt[0]), float(yt[-1]))),
        xticks,
        [f"{x:g}" for x in xticks],
        yt,
        "c, -",
        "VAF, %",
        [("this run", c, vaf, _COLORS[0])],
    )


def log_analysis(rec: rr.RecordingStream, result: dict, *, others: list[dict] = ()) -> None:
    """Log one analysis result next to its run (static ``/analysis/...`` entities).

    Parameters
    ----------
    rec : rerun.RecordingStream
        The run's recording.
    result : dict
        From :func:`hoexp.analysis.report.analyze_recording` (keys ``fs_hz``, ``selected``,
        ``sweep``, ``fc`` (optional), ``critical_c``).
    others : list of dict, optional
        Further results (e.g. the other runs of the session); those of the same condition give
        the output-response fraction versus c.

    Raises
    ------
    HoexpError
        If `result` is not an analysis result.
    """
    if not isinstance(result, dict) or not {"fs_hz", "selected", "sweep"} <= set(result):
        raise HoexpError(
            "not an analysis result: expected the keys fs_hz, selected and sweep "
            "(as written by `hoexp analyze` into <report>/runs/*.json)"
        )
    _log_bode(rec, result)
    _log_sweeps(rec, result, list(others))
    rows = "".join(
        f"| {s['c']:g} | {_orders(s)} | {s['VAF']:.1f} | {'yes' if s['has_output_response'] else 'no'} |\n"
        for s in result["selected"]
    )
    text = (
        f"# analysis: {result.get('run_id', '')}, subject {result.get('subject', '')}, "
        f"{result.get('condition', '')}\n\ncritical c: **{_fmt(result.get('critical_c'))}**, "
        f"{result.get('n_models', '?')} models, N = {result.get('N', '?')} at {result['fs_hz']:g} Hz\n\n"
        "| c | orders (n_a,n_be,n_bx,n_ke,n_kx) | VAF, % | H_px |\n|---|---|---|---|\n" + rows
    )
    rec.log("analysis/summary", rr.TextDocument(text, media_type="text/markdown"), static=True)


def load_results(path: str | os.PathLike) -> list[dict]:
    """Analysis results from a JSON file or a report folder (searched recursively for ``*.json``).

    Raises
    ------
    HoexpError
        If the path does not exist or holds no analysis result.
    """
    path = Path(path)
    if not path.exists():
        raise HoexpError(f"analysis results {path} do not exist")
    files = sorted(path.rglob("*.json")) if path.is_dir() else [path]
    results = []
    for f in files:
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            if not path.is_dir():
                raise HoexpError(f"analysis results {f}: not readable JSON ({err})") from None
            continue
        if isinstance(data, dict) and {"fs_hz", "selected", "sweep"} <= set(data):
            results.append(data)
    if not results:
        raise HoexpError(f"{path} holds no analysis result (the JSON files of `hoexp analyze`, <report>/runs/)")
    return results


def match_result(results: list[dict], run) -> dict | None:
    """The result of `run` among `results`: same file, else same plan, subject, condition and run id."""
    target = Path(run.path).resolve()
    for r in results:
        if r.get("file") and Path(r["file"]).resolve() == target:
            return r
    md = run.metadata
    keys = ("plan_name", "subject", "condition", "run_id")
    return next((r for r in results if "file" in r and all(str(r.get(k)) == str(md.get(k)) for k in keys)), None)
