"""Recognise the files ``hoexp export`` writes, so that ``hoexp analyze`` does not take them for
another lab's tables: an export holds the whole run (run-in and fades included) and every run of a
session (training, invalid, aborted), so identifying it as a foreign table would average the wrong
data. Only small parts of a file are read (the CSV sidecar or header, the MAT variable list, the
Parquet schema).
"""

from __future__ import annotations

import json
from pathlib import Path

from hoexp.exchange.index import INDEX_COLUMNS

__all__ = ["export_source"]

_SIDECAR_MAX_BYTES = 64 * 2**20
_INDEX_HEADER = ",".join(INDEX_COLUMNS)


def _sidecar_source(path: Path) -> str | None:
    sidecar = path.with_name(path.stem + ".meta.json")
    try:
        if not sidecar.is_file() or sidecar.stat().st_size > _SIDECAR_MAX_BYTES:
            return None
        desc = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(desc, dict) and desc.get("format") == "hoexp-export":
        return str(desc.get("source") or sidecar)
    return None


def _csv_index(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline(4096).strip() == _INDEX_HEADER
    except OSError:
        return False


def _mat_export(path: Path) -> str | None:
    from scipy.io import whosmat

    try:
        names = {name for name, _, _ in whosmat(str(path))}
    except Exception:  # noqa: BLE001  (not a MAT v5 file: the table reader says why)
        return None
    if {"signals", "recording", "units"} <= names:
        return f"the recording named in {path.name}'s `recording.source`"
    if names == {"index"} and path.stem == "index":
        return "the recordings it lists"
    return None


def _parquet_export(path: Path) -> str | None:
    try:
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
    except Exception:  # noqa: BLE001  (not Parquet, or pyarrow missing: the table reader says why)
        return None
    text = meta.get(b"hoexp")
    if text is None:
        return None
    try:
        desc = json.loads(text)
    except ValueError:
        return None
    if isinstance(desc, dict) and "columns" in desc and desc.get("columns") == INDEX_COLUMNS:
        return "the recordings it lists"
    return str(desc.get("source") or "its source recording") if isinstance(desc, dict) else None


def export_source(path) -> str | None:
    """What `path` is an export of (a recording, or "the recordings it lists" for an index), or None.

    Parameters
    ----------
    path : path-like
        A table file (``.csv``, ``.tsv``, ``.mat``, ``.parquet``, ``.pq``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".csv", ".tsv"):
        source = _sidecar_source(path)
        if source is None and _csv_index(path):
            source = "the recordings it lists"
        return source
    if suffix == ".mat":
        return _mat_export(path)
    if suffix in (".parquet", ".pq"):
        return _parquet_export(path)
    return None
