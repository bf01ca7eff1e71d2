"""Batch analysis of recordings: ``hoexp analyze PATH... [--out DIR]``.

Every completed measurement run is identified on its own, and the run-averaged data of each
subject and condition once more (the paper's Figs. 6 and 8 use the average of the five
measurement runs). The work is spread over a Dask cluster (extra ``cluster``): a local one on
this machine's cores by default (scheduler and workers bound to 127.0.0.1, no dashboard), or
an existing one given by its address; without Dask, over a local process pool
(:mod:`hoexp.parallel`).
"""

from __future__ import annotations

from pathlib import Path

from hoexp.errors import HoexpError, RecordingError
from hoexp.parallel import as_completed, close_client, open_client
from hoexp.reports import figures
from hoexp.reports.report import (
    analyze_average,
    analyze_recording,
    group_by_subject_condition,
    measurement_runs,
    safe_stem,
    write_json,
    write_tables,
)


def _guarded(fn, *args, **kwargs):
    """Run on a worker; a bad recording becomes an error entry instead of failing the batch."""
    try:
        return "ok", fn(*args, **kwargs)
    except (RecordingError, HoexpError, ValueError) as exc:
        return "error", str(exc)


def dask_client(scheduler: str | None = None, n_workers: int | None = None):
    """A client of the given scheduler, or of a new loopback-only local cluster (see :mod:`hoexp.parallel`)."""
    return open_client(scheduler, n_workers)


def _run_all(client, tasks, progress: bool, desc: str):
    from tqdm import tqdm

    futures = {client.submit(_guarded, fn, *args, pure=False, **kw): key for key, (fn, args, kw) in tasks.items()}
    results = {}
    bar = tqdm(total=len(futures), desc=desc, unit="id", disable=not progress, leave=False)
    for fut in as_completed(list(futures)):
        results[futures[fut]] = fut.result()
        bar.update()
    bar.close()
    return results


def analyze_paths(
    paths, out, *, scheduler: str | None = None, grid=None, c_values=None, progress: bool = True, client=None, log=print
) -> dict:
    """Analyse recordings (files or folders) into the report folder `out`.

    Returns a dict with ``runs`` and ``groups`` (the result dicts), ``errors`` (file, message)
    and ``skipped`` (file, reason).
    """
    out = Path(out)
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        (out / "conditions").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HoexpError(f"{out}: cannot create the report folder ({exc})") from None
    files, skipped = measurement_runs(paths)
    if not files:
        why = "".join(f"\n  {f}: {reason}" for f, reason in skipped[:20])
        more = f"\n  ... and {len(skipped) - 20} more" if len(skipped) > 20 else ""
        raise HoexpError(
            "no completed measurement runs found in "
            + ", ".join(map(str, paths))
            + (f"; skipped:{why}{more}" if skipped else " (no .mcap recordings there)")
        )
    own = client is None
    client = client or dask_client(scheduler)
    try:
        kw = dict(grid=grid, c_values=c_values)
        done = _run_all(client, {str(f): (analyze_recording, (f,), kw) for f in files}, progress, "runs")
        runs, errors = [], []
        for f in files:
            status, value = done[str(f)]
            (runs if status == "ok" else errors).append(value if status == "ok" else (str(f), value))
        groups_in = group_by_subject_condition(runs)
        done = _run_all(client, {k: (analyze_average, (v,), kw) for k, v in groups_in.items()}, progress, "averages")
        groups = []
        for key in groups_in:
            status, value = done[key]
            if status == "ok":
                groups.append(value)
            else:
                errors.append(("/".join(key), value))
    finally:
        if own:
            close_client(client)
    write_report(out, runs, groups)
    if log:
        log(
            f"analysed {len(runs)} runs, {len(groups)} subject x condition averages"
            f" ({runs[0]['n_models'] if runs else 0} ARX models each) into {out}"
        )
        for _file, msg in errors:
            log(f"  error: {msg}")
    return dict(runs=runs, groups=groups, errors=errors, skipped=skipped)


def write_report(out: Path, runs: list[dict], groups: list[dict], *, json_files: bool = True) -> None:
    """JSON per run and per group (unless `json_files` is False), the two tables and the figures."""
    if json_files:
        for r in runs:
            write_json(
                out / "runs" / f"{safe_stem(r.get('plan_name'), r['subject'], r['condition'], r['run_id'])}.json", r
            )
        for g in groups:
            write_json(out / "conditions" / f"{safe_stem(g.get('plan_name'), g['subject'], g['condition'])}.json", g)
    write_tables(out, runs, groups)
    basis = groups or runs
    if not basis:
        return
    figures.fig6a(basis, out / "fig6a_output_response.png")
    figures.fig6b(basis, out / "fig6b_vaf.png")
    figures.fig8b(basis, out / "fig8b_critical_c.png")
    seen = set()
    for g in basis:
        if g["condition"] not in seen:
            seen.add(g["condition"])
            figures.fig7(g, out / f"fig7_bode_{safe_stem(g.get('plan_name'), g['subject'], g['condition'])}.png")
