"""The index of an export: one row per exported run (where its file is, which run it is, how it
ended), written as ``index.csv`` and, for MAT and Parquet exports, as ``index.mat`` /
``index.parquet`` too. See ``docs/export.md``."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from hoexp.exchange.formats import matlab_cell, write_csv, write_mat, write_parquet
from hoexp.recording import Run

__all__ = ["INDEX_COLUMNS", "index_row", "write_index"]

INDEX_COLUMNS: dict[str, str] = {
    "file": "str",
    "plan_name": "str",
    "plan_sha256": "str",
    "subject": "str",
    "condition": "str",
    "run_id": "str",
    "run_kind": "str",
    "run_index": "int",
    "attempt": "int",
    "status": "str",
    "reason": "str",
    "quality": "str",
    "rms_e_deg": "float",
    "n_ticks": "int",
    "tick_rate_hz": "float",
    "start_time_iso": "str",
    "complete": "bool",
    "recovered": "bool",
    "software_version": "str",
    "source": "str",
}
"""The index table's columns, in order, with their type (missing values: empty / null / NaN)."""


def _attempt(run: Run) -> int | None:
    try:
        extra = json.loads(run.metadata.get("extra_json") or "{}")
    except ValueError:
        extra = {}
    start = next((e for e in run.events if e.get("kind") == "run_start"), {})
    for value in (extra.get("attempt") if isinstance(extra, dict) else None, start.get("attempt")):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    return None


def index_row(run: Run, file: str, source: str | os.PathLike[str]) -> dict[str, Any]:
    """The index row of an exported run (:data:`INDEX_COLUMNS`, in order).

    ``file`` is the table's path relative to the output folder (``/`` separators); ``status`` and
    ``reason`` come from the ``run_end`` event ("" without one), ``rms_e_deg`` (deg, RMS of e over
    the measurement window) too (None without one), and ``quality``: the verdict (``ok``, ``below
    quality``, ``not judged`` for a recording older than the verdict; "" without ``run_end``);
    ``attempt`` from the run's info.
    """
    md, end = run.metadata, run.end_event or {}
    rms = end.get("rms_e_deg")
    index = md.get("run_index")
    row = {
        "file": file,
        **{key: str(md.get(key, "")) for key in ("plan_name", "plan_sha256", "subject", "condition", "run_id")},
        "run_kind": str(md.get("run_kind", "")),
        "run_index": index if isinstance(index, int) else None,
        "attempt": _attempt(run),
        "status": str(end.get("status", "")),
        "reason": str(end.get("reason", "")),
        "quality": run.quality if end else "",
        "rms_e_deg": float(rms) if isinstance(rms, (int, float)) and not isinstance(rms, bool) else None,
        "n_ticks": run.n_ticks,
        "tick_rate_hz": run.tick_rate_hz,
        "start_time_iso": str(md.get("start_time_iso", "")),
        "complete": bool(run.complete),
        "recovered": bool(run.recovered),
        "software_version": str(md.get("software_version", "")),
        "source": str(Path(source).absolute()),
    }
    return {name: row[name] for name in INDEX_COLUMNS}


def write_index(out_dir: Path, rows: list[dict[str, Any]], fmt: str) -> list[Path]:
    """Write ``index.csv`` and, for MAT and Parquet, ``index.mat`` / ``index.parquet`` too."""
    columns = {name: [row[name] for row in rows] for name in INDEX_COLUMNS}
    written = [write_csv(out_dir / "index.csv", columns, len(rows))]
    if fmt == "parquet":
        written.append(write_parquet(out_dir / "index.parquet", columns, {}, {"columns": INDEX_COLUMNS}, INDEX_COLUMNS))
    elif fmt == "mat":
        index = {}
        for name, kind in INDEX_COLUMNS.items():
            values = columns[name]
            if kind == "str":
                index[name] = matlab_cell(values)
            elif kind == "bool":
                index[name] = np.array(values, dtype=bool).reshape(-1, 1)
            else:  # numbers as double (exact for these), NaN where missing
                index[name] = np.array([np.nan if v is None else v for v in values], dtype=float).reshape(-1, 1)
        written.append(write_mat(out_dir / "index.mat", {"index": index}))
    return written
