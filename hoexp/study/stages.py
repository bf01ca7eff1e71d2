"""Stage records of ``hoexp study``: what a finished stage depended on and what it wrote.

Each stage writes its outputs into its own folder and, last, ``stage.json``::

    {"stage": "analyze", "key": {...what the outputs depend on...}, "outputs": {"runs.csv": "<sha256>", ...},
     "seconds": 12.3, "finished": "2026-12-20T15:40:00+00:00", "info": {...}}

A stage is *finished and valid* when its ``stage.json`` exists, its ``key`` equals the key of
this call (the recordings' fingerprint, the settings, the hoexp version, the upstream stage's
outputs) and every listed output still exists with the same SHA-256. An interrupted stage has no
``stage.json`` (it is written after the outputs, atomically), so it is run again.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import shutil
from pathlib import Path

from hoexp.errors import HoexpError

__all__ = ["recordings_fingerprint", "file_sha256", "valid_record", "write_record", "clear_stage", "STAGE_FILE"]

STAGE_FILE = "stage.json"


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def recordings_fingerprint(root: Path) -> dict:
    """SHA-256 over every ``*.mcap`` under `root` (relative path, size, modification time), and the count.

    Cheap (no file is opened): a recording added, removed, rewritten or touched changes it."""
    items = []
    for p in sorted(root.rglob("*.mcap")):
        st = p.stat()
        items.append(f"{p.relative_to(root).as_posix()}\t{st.st_size}\t{st.st_mtime_ns}")
    return dict(sha256=hashlib.sha256("\n".join(items).encode()).hexdigest(), files=len(items))


def _outputs(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): file_sha256(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != STAGE_FILE and not p.name.endswith(".tmp")
    }


def valid_record(folder: Path, key: dict) -> dict | None:
    """The stage record of `folder` if it is finished and valid for `key`, else None."""
    path = folder / STAGE_FILE
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != json.loads(json.dumps(key)):
        return None
    outputs = rec.get("outputs")
    if not isinstance(outputs, dict) or not outputs:
        return None
    for name, digest in outputs.items():
        p = folder / name
        if not p.is_file() or file_sha256(p) != digest:
            return None
    return rec


def write_record(folder: Path, stage: str, key: dict, seconds: float, info: dict | None = None) -> dict:
    """Hash the stage's outputs and write ``stage.json`` last (atomically)."""
    rec = dict(
        stage=stage,
        key=key,
        outputs=_outputs(folder),
        seconds=round(float(seconds), 3),
        finished=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        info=info or {},
    )
    tmp = folder / f"{STAGE_FILE}.tmp"
    tmp.write_text(json.dumps(rec, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, folder / STAGE_FILE)
    return rec


def clear_stage(folder: Path) -> None:
    """Before a stage runs again: remove its folder if a finished earlier call made it (it holds a
    ``stage.json``, now outdated); an interrupted call's partial outputs stay (they are
    overwritten, and a Monte Carlo study resumes from its stored realizations)."""
    if not folder.exists():
        return
    if (folder / STAGE_FILE).is_file():
        shutil.rmtree(folder)
        return


def check_folder(folder: Path, what: str) -> None:
    if folder.exists() and not folder.is_dir():
        raise HoexpError(f"{folder}: not a folder (the {what} stage writes there)")
