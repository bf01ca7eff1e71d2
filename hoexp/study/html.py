"""``report.html`` of ``hoexp study``: one self-contained file (Jinja2 template ``templates/report.html.j2``).

Every figure is embedded as a base64 PNG, every table is on the page (sortable by a click on a
column head; a few lines of inline script, no CDN, nothing fetched), each table and figure links
the CSV/JSON/PNG it was made from (relative links: keep the study folder together). The
content is read from the stage folders' files, so the report describes what is on disk.
"""

from __future__ import annotations

import base64
import csv
import json
import math
import os
import platform
from importlib import metadata
from pathlib import Path

from hoexp import __version__

__all__ = ["write_report", "collect"]

PARAM_LABELS = {
    "k_pe": "K_pe",
    "t_lead_s": "T_L, s",
    "tau_e_s": "τ_e, s",
    "k_px": "K_px",
    "tau_x_s": "τ_x, s",
    "omega_nm_rad_s": "ω_nm, rad/s",
    "zeta_nm": "ζ_nm",
}


def _read_csv(path: Path) -> list[dict]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))
    except OSError:
        return []


def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _num(v, digits: int = 4) -> str:
    """A number as the tables show it: 4 significant digits; text as it is; '' for missing."""
    if v is None or v == "":
        return ""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    if math.isnan(f):
        return ""
    if f == int(f) and abs(f) < 1e6:
        return str(int(f))
    return f"{f:.{digits}g}"


class _Page:
    def __init__(self, out: Path):
        self.out, self.figures, self.tables = out, [], []

    def link(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.out)).as_posix()

    def figure(self, section: str, fid: str, path: Path, title: str, caption: str = "") -> None:
        if not path.is_file():
            return
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.figures.append(
            dict(
                section=section,
                id=fid,
                title=title,
                caption=caption,
                src=f"data:image/png;base64,{data}",
                href=self.link(path),
            )
        )

    def table(self, section, tid, title, columns, rows, source: Path | None, caption="", large=False) -> None:
        self.tables.append(
            dict(
                section=section,
                id=tid,
                title=title,
                caption=caption,
                columns=columns,
                rows=[[_num(c) for c in r] for r in rows],
                href=self.link(source) if source is not None else None,
                source=source.name if source is not None else None,
                large=large,
            )
        )

    def of(self, section: str) -> dict:
        return dict(
            figures=[f for f in self.figures if f["section"] == section],
            tables=[t for t in self.tables if t["section"] == section],
        )


def _pivot_table(page, section, tid, title, records, row_key, col_key, value_key, source, caption="", head=str):
    """A table of `records` (dicts): a row per `row_key` value (shorter first, then by text), a column
    per `col_key` value (sorted; headed ``head(value)``, after `row_key`), `value_key` in each cell
    ('' where no record)."""
    cols = sorted({r[col_key] for r in records})
    keys = sorted({r[row_key] for r in records}, key=lambda s: (len(s), s))
    cell = {(r[row_key], r[col_key]): r[value_key] for r in records}
    rows = [[k] + [cell.get((k, c), "") for c in cols] for k in keys]
    page.table(section, tid, title, [row_key, *(head(c) for c in cols)], rows, source, caption)


def _every_row(page, section, tid, title, records, columns, source) -> None:
    """A large (folded) table of all `records` (dicts), the values of `columns` in that order."""
    page.table(section, tid, title, columns, [[r[c] for c in columns] for r in records], source, large=True)


def _analysis(page: _Page, folder: Path) -> dict:
    page.figure(
        "analysis", "fig6a", folder / "fig6a_output_response.png", "Fig. 6a: models with an output response vs c"
    )
    page.figure("analysis", "fig6b", folder / "fig6b_vaf.png", "Fig. 6b: VAF of the selected model vs c")
    for p in sorted(folder.glob("fig7_bode_*.png")):
        name = p.stem.removeprefix("fig7_bode_")
        page.figure("analysis", f"fig7-{name}", p, f"Fig. 7: Bode plot of the selected models, {name}")
    page.figure("analysis", "fig8b", folder / "fig8b_critical_c.png", "Fig. 8b: critical c per condition over subjects")
    cond = _read_csv(folder / "conditions.csv")
    info: dict = dict(n_subjects=len({r["subject"] for r in cond}), conditions=sorted({r["condition"] for r in cond}))
    if cond:
        _pivot_table(
            page,
            "analysis",
            "critical-c",
            "Critical c per subject and condition (run averages)",
            cond,
            "subject",
            "condition",
            "critical_c",
            folder / "conditions.csv",
            "the smallest c above which no selected model has an output response; inf: one at every c",
        )
        _pivot_table(
            page,
            "methods",
            "runs-per-cell",
            "Measurement runs per subject and condition",
            cond,
            "subject",
            "condition",
            "n_runs",
            folder / "conditions.csv",
        )
        info["runs"] = sum(int(r["n_runs"] or 0) for r in cond)
    stats = _read_json(folder / "stats.json") or {}
    info["anovas"] = stats.get("analyses", [])
    for k, a in enumerate(info["anovas"]):
        if a.get("status") != "ok":
            continue
        an, mau, nor = a["anova"], a["mauchly"], a["normality"]
        rows = [
            [
                "conditions",
                an["df1"],
                an["ss_effect"],
                an["ms_effect"],
                an["F"],
                an["p_unc"],
                an["p_gg"],
                an["eps_gg"],
                an["np2"],
                an["ng2"],
            ],
            ["error", an["df2"], an["ss_error"], an["ms_error"], "", "", "", "", "", ""],
        ]
        page.table(
            "analysis",
            f"anova-{k}",
            "Repeated-measures ANOVA of the critical c" + (f" ({a['plan']})" if a.get("plan") else ""),
            ["source", "df", "SS", "MS", "F", "p", "p (GG)", "ε (GG)", "η²p", "η²G"],
            rows,
            folder / "stats.json",
            f"{a['n_subjects']} subjects x {a['k']} conditions. {mau['note']}. Correction: {a['correction']} "
            f"({a['correction_why']}). Normality: {nor.get('note', '')}.",
        )
        page.table(
            "analysis",
            f"posthoc-{k}",
            "Pairwise comparisons (paired t-tests, Holm correction)",
            ["A", "B", "t", "df", "p", "p (Holm)", "Hedges' g"],
            [[r["a"], r["b"], r["t"], r["dof"], r["p_unc"], r["p_holm"], r["hedges_g"]] for r in a["posthoc"]],
            folder / "posthoc.csv",
        )
    runs = _read_csv(folder / "runs.csv")
    if runs:
        _every_row(page, "analysis", "runs", "Every measurement run", runs, list(runs[0]), folder / "runs.csv")
        info["n_models"] = None
    first = next(iter(sorted((folder / "runs").glob("*.json"))), None)
    if first is not None:
        run = _read_json(first) or {}
        info["n_models"] = run.get("n_models")
        info["c_values"] = [s["c"] for s in run.get("selected", [])]
        info["fs_hz"] = run.get("fs_hz")
        info["N"] = run.get("N")
    return info


def _fit(page: _Page, folder: Path) -> dict:
    page.figure(
        "fit",
        "fig10",
        folder / "fig10_parameters.png",
        "Fig. 10: operator parameters per subject and condition, 95 % bounds; means in black",
    )
    t4 = _read_csv(folder / "table4.csv")
    keys = [k for k in PARAM_LABELS if t4 and k in t4[0]]
    if t4:
        rows = [
            [r["condition"], r["n_subjects"]]
            + [f"{_num(r[k])} [{_num(r[f'{k}_lo'])}, {_num(r[f'{k}_hi'])}]" if r[k] else "" for k in keys]
            for r in t4
        ]
        page.table(
            "fit",
            "table4",
            "Table 4: operator parameters, mean over subjects [95 % interval]",
            ["condition", "subjects", *(PARAM_LABELS[k] for k in keys)],
            rows,
            folder / "table4.csv",
        )
    fits = _read_csv(folder / "fits.csv")
    if fits:
        cols = ["subject", "condition", "run"] + [k for k in PARAM_LABELS if k in fits[0]] + ["vaf"]
        _every_row(page, "fit", "fits", "Every fit (run and run average)", fits, cols, folder / "fits.csv")
    return dict(n_fits=len(fits), fitted_plan=(folder / "fitted_plan.yaml").is_file())


def _montecarlo(page: _Page, folder: Path | None) -> dict:
    if folder is None or not folder.is_dir():
        return {}
    page.figure(
        "montecarlo",
        "fig9",
        folder / "fig9.png",
        "Fig. 9: Monte Carlo output-response curves with the experiment (thick gray)",
    )
    r2 = _read_csv(folder / "r2.csv")
    if r2:
        for r in r2:
            r["cell"] = f"{_num(r['r2'], 3)}{' *' if r.get('best') in ('1', 'True', 'true') else ''}"
        _pivot_table(
            page,
            "montecarlo",
            "table5",
            "Table 5: r² of simulation vs experiment per condition and F_n (* best)",
            r2,
            "condition",
            "f_n",
            "cell",
            folder / "r2.csv",
            head=lambda c: f"F_n = {c}",
        )
    rec = _read_json(folder / "recommended_c.json") or {}
    if rec.get("intervals"):
        rows = [
            [
                e["f_n"],
                e.get("lower"),
                e.get("upper"),
                "empty" if e.get("empty") else "",
                e.get("c"),
                min(e["n_realizations"].values(), default=0),
            ]
            for e in rec["intervals"]
        ]
        page.table(
            "montecarlo",
            "recommended",
            "Recommended interval of c per F_n",
            ["F_n", "lower", "upper", "", "c", "realizations"],
            rows,
            folder / "recommended_c.json",
            f"lower: {', '.join(rec['negative_conditions'])} select H_px in ≤ {100 * rec['false_positive_max']:g} %; "
            f"upper: {', '.join(rec['positive_conditions'])} in ≥ {100 * rec['true_positive_min']:g} %",
        )
    return dict(study=_read_json(folder / "study.json") or {}, recommended=rec)


def _versions() -> str:
    parts = [f"hoexp {__version__}", f"Python {platform.python_version()}"]
    for dist in ("numpy", "scipy", "pingouin", "statsmodels", "matplotlib"):
        try:
            parts.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            pass
    return ", ".join(parts)


def collect(out: Path, summary: dict, opts) -> dict:
    """The template's context from the study folder `out` and the call's `summary`."""
    out = Path(out)
    page = _Page(out)
    mc_entry = summary["stages"].get("montecarlo") or {}
    mc_folder = Path(mc_entry["folder"]) if mc_entry.get("folder") else None
    analysis = _analysis(page, out / "analysis")
    fit = _fit(page, out / "fit")
    mc = _montecarlo(page, mc_folder)
    stages = []
    for name in ("analyze", "fit", "montecarlo"):
        e = summary["stages"].get(name) or {}
        rec = e.get("record") or {}
        stages.append(
            dict(
                name=name,
                status=e.get("status", "-"),
                seconds=rec.get("seconds"),
                finished=rec.get("finished"),
                info=rec.get("info", {}),
            )
        )
    return dict(
        title=f"hoexp study: {summary['plan']['name']}",
        summary=summary,
        stages=stages,
        analysis=analysis,
        fit=fit,
        mc=mc,
        mc_entry=mc_entry,
        mc_link=page.link(mc_folder) if mc_folder else None,
        recommended=mc_entry.get("recommended"),
        recommended_error=mc_entry.get("recommended_error"),
        versions=_versions(),
        opts=opts,
        sections={s: page.of(s) for s in ("analysis", "fit", "montecarlo", "methods")},
        figures=page.figures,
        tables=page.tables,
        num=_num,
    )


def write_report(out, summary: dict, opts) -> Path:
    """Render ``out/report.html`` (atomically); returns its path."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("hoexp.study", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    html = env.get_template("report.html.j2").render(**collect(Path(out), summary, opts))
    path = Path(out) / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(html, encoding="utf-8")
    os.replace(tmp, path)
    return path
