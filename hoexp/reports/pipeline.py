"""Batch analysis of recordings: ``hoexp analyze PATH... [--out DIR]``.

Every completed measurement run is identified on its own, and the run-averaged data of each
subject and condition once more (the paper's Figs. 6 and 8 use the average of the five
measurement runs). Tables of other setups (CSV, MAT, Parquet; :mod:`hoexp.exchange.foreign`)
are runs too: each file is read and validated here, identified like a recording and
averaged per subject and condition (from the folders, see ``docs/foreign-data.md``). The work is spread over a Dask cluster (extra ``cluster``): a local one on
this machine's cores by default (scheduler and workers bound to 127.0.0.1, no dashboard), or
an existing one given by its address; without Dask, over a local process pool
(:mod:`hoexp.parallel`). With two or more subjects, ``stats.json`` and ``posthoc.csv`` hold the
repeated-measures ANOVA of the critical c over conditions (:mod:`hoexp.reports.stats_report`).
"""

from __future__ import annotations

from pathlib import Path

from hoexp.errors import HoexpError, RecordingError
from hoexp.exchange.foreign import ForeignDataError, TableSpec, find_tables, load_run
from hoexp.exchange.recognise import export_source
from hoexp.exchange.tables import TABLE_SUFFIXES, detect_format
from hoexp.parallel import as_completed, close_client, open_client
from hoexp.reports import figures
from hoexp.reports.foreign import analyze_foreign, analyze_foreign_average
from hoexp.reports.report import (
    analyze_average,
    analyze_recording,
    group_by_subject_condition,
    measurement_runs,
    safe_stem,
    write_json,
    write_tables,
)
from hoexp.reports.stats_report import write_stats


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


def split_paths(paths, spec: TableSpec) -> tuple[list[Path], list[tuple[Path, Path | None]], list[tuple[str, str]]]:
    """Recordings (MCAP files and folders), tables (with the folder each was found in) and
    problems (file, message) among the command line's paths.

    A folder holds both kinds: its ``*.mcap`` (searched by :func:`measurement_runs`) and its
    tables (``.csv``, ``.tsv``, ``.mat``, ``.parquet``, ``.pq``; an export ``X.csv`` beside a
    recording ``X.mcap`` is left out; in a folder with recordings, a table that cannot be read
    is skipped, not an error). A file is a recording by the ending ``.mcap``,
    a table by a table ending, or by its content when ``spec.sniff`` (a column option given);
    any other file is a problem that names the known formats.
    """
    recordings: list[Path] = []
    tables: list[tuple[Path, Path | None]] = []
    problems: list[tuple[str, str]] = []
    for item in map(Path, paths):
        if item.is_dir():
            recordings.append(item)
            tables += [(t, item) for t in find_tables(item)]
        elif not item.exists():
            raise RecordingError(f"{item}: no such file or folder")
        elif item.suffix.lower() == ".mcap":
            recordings.append(item)
        elif item.suffix.lower() in TABLE_SUFFIXES or spec.sniff:
            tables.append((item, None))
        else:
            try:
                detect_format(item)
            except ForeignDataError as exc:
                problems.append((str(item), str(exc)))
    seen: set[Path] = set()
    unique = []
    for path, root in tables:  # a file named and found in a named folder is one run
        if path.resolve() not in seen:
            seen.add(path.resolve())
            unique.append((path, root))
    return recordings, unique, problems


def analyze_paths(
    paths,
    out,
    *,
    scheduler: str | None = None,
    grid=None,
    c_values=None,
    progress: bool = True,
    client=None,
    log=print,
    tables: TableSpec | None = None,
    exclude_below_quality: bool = False,
) -> dict:
    """Analyse recordings and tables (files or folders) into the report folder `out`.

    `tables` says how tables are read (columns, rate, window, forcing, groups; default
    :class:`TableSpec`). Returns a dict with ``runs`` and ``groups`` (the result dicts),
    ``errors`` (file, message) and ``skipped`` (file, reason). If nothing can be analysed,
    HoexpError: with the tables' problems if there were tables, else "no completed
    measurement runs". With `exclude_below_quality` a run whose verdict is ``below quality``
    (:mod:`hoexp.experiment.quality`) is still identified on its own but left out of its
    subject and condition's average, and listed in ``skipped`` with why.
    """
    out = Path(out)
    spec = tables or TableSpec()
    rec_paths, table_paths, errors = split_paths(paths, spec)
    files, skipped = measurement_runs(rec_paths) if rec_paths else ([], [])
    foreign = []
    with_recordings: dict[Path, bool] = {}
    for path, root in table_paths:
        source = export_source(path)
        if source is not None:  # the whole run, training and invalid runs too: never identified as a table
            skipped.append((path, f"a `hoexp export` of {source}: analyse the recording (.mcap) itself"))
            continue
        try:
            foreign.append(load_run(path, spec, grid=grid, root=root))
        except ForeignDataError as exc:
            if root is not None and root not in with_recordings:
                with_recordings[root] = any(root.rglob("*.mcap"))
            if root is not None and with_recordings[root]:
                skipped.append((path, f"not analysed as a table beside recordings: {exc}"))
            else:
                errors.append((str(path), str(exc)))
    if not files and not foreign:
        if errors:
            raise HoexpError("\n".join(msg for _, msg in errors))
        why = "".join(f"\n  {f}: {reason}" for f, reason in skipped[:20])
        more = f"\n  ... and {len(skipped) - 20} more" if len(skipped) > 20 else ""
        raise HoexpError(
            "no completed measurement runs found in "
            + ", ".join(map(str, paths))
            + (
                f"; skipped:{why}{more}"
                if skipped
                else " (no .mcap recordings and no tables (" + ", ".join(sorted(TABLE_SUFFIXES)) + ") there)"
            )
        )
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        (out / "conditions").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HoexpError(f"{out}: cannot create the report folder ({exc})") from None
    if log:
        for run in foreign[:20]:
            log(
                f"  {run.path}: {run.fs_hz:g} Hz, window {run.window_s:g} s from {run.t0_s:g} s, "
                f"subject {run.subject}, condition {run.condition}" + "".join(f"; {n}" for n in run.notes)
            )
        if len(foreign) > 20:
            log(f"  ... and {len(foreign) - 20} more tables")
    own = client is None
    client = client or dask_client(scheduler)
    try:
        kw = dict(grid=grid, c_values=c_values)
        tasks = {str(f): (analyze_recording, (f,), kw) for f in files}
        tasks.update({str(r.path): (analyze_foreign, (r,), kw) for r in foreign})
        done = _run_all(client, tasks, progress, "runs")
        runs = []
        for key in tasks:
            status, value = done[key]
            (runs if status == "ok" else errors).append(value if status == "ok" else (key, value))
        recorded = {str(f) for f in files}
        if exclude_below_quality:
            recorded -= _below_quality(runs, skipped)
        groups_in = {
            ("recording",) + k: (analyze_average, (v,), kw)
            for k, v in group_by_subject_condition([r for r in runs if r["file"] in recorded]).items()
        }
        by_group: dict[tuple, list] = {}
        for r in foreign:
            by_group.setdefault(("table", r.subject, r.condition), []).append(r)
        groups_in.update({k: (analyze_foreign_average, (v,), kw) for k, v in sorted(by_group.items())})
        done = _run_all(client, groups_in, progress, "averages")
        groups = []
        for key in groups_in:
            status, value = done[key]
            if status == "ok":
                groups.append(value)
            else:
                errors.append(("/".join(key[1:]), value))
    finally:
        if own:
            close_client(client)
    write_report(out, runs, groups)
    stats = write_stats(out, groups)
    if log:
        log(
            f"analysed {len(runs)} runs, {len(groups)} subject x condition averages"
            f" ({runs[0]['n_models'] if runs else 0} ARX models each) into {out}"
        )
        for _file, msg in errors:
            log(f"  error: {msg}")
    return dict(runs=runs, groups=groups, errors=errors, skipped=skipped, stats=stats)


def _below_quality(runs: list[dict], skipped: list) -> set[str]:
    """The files of the recorded runs below quality, each added to `skipped` with its failed limits."""
    from hoexp.experiment.quality import BELOW, failed_text

    out = set()
    for r in runs:
        if r.get("quality") == BELOW:
            out.add(r["file"])
            why = failed_text(r.get("quality_details"))
            skipped.append(
                (
                    Path(r["file"]),
                    f"completed, below quality{f' ({why})' if why else ''}: left out of the averages "
                    "(--exclude-below-quality; identified on its own in runs.csv)",
                )
            )
    return out


def write_report(out: Path, runs: list[dict], groups: list[dict], *, json_files: bool = True) -> None:
    """JSON per run and per group (unless `json_files` is False), the two tables and the figures."""
    if json_files:
        used: set[str] = set()
        for r in runs:
            write_json(
                out / "runs" / f"{_stem(used, r, r.get('plan_name'), r['subject'], r['condition'], r['run_id'])}.json",
                r,
            )
        used = set()
        for g in groups:
            write_json(
                out / "conditions" / f"{_stem(used, g, g.get('plan_name'), g['subject'], g['condition'])}.json", g
            )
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
            figures.fig7(g, out / f"fig7_bode_{_stem(None, g, g.get('plan_name'), g['subject'], g['condition'])}.png")


def _stem(used: set | None, result: dict, *parts) -> str:
    """A file stem from the result's names (a table's None parts, its plan, left out); a stem
    already in `used` gets a hash of the result's files appended (two tables ``r1.csv`` and
    ``r1.mat`` of one group)."""
    stem = safe_stem(*([p for p in parts if p is not None] if "source" in result else parts))
    if used is not None:
        if stem in used:
            import hashlib

            files = result.get("file") or "|".join(result.get("files") or [])
            stem = f"{stem}_{hashlib.sha256(str(files).encode()).hexdigest()[:8]}"
        used.add(stem)
    return stem
