"""What the console reads back from a subject's ``session.log.jsonl`` (bounded), the break
schedule, and the subject's details file ``subject.json`` (validated, written atomically).

Pure functions over files and lists of journal entries; no terminal, no zenoh.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from hoexp.errors import HoexpError

JOURNAL = "session.log.jsonl"
SUBJECT_FILE = "subject.json"
MAX_JOURNAL_READ_BYTES = 4 * 1024 * 1024
"""The console reads at most the last 4 MiB of a journal (about 20,000 entries)."""
MAX_FIELDS = 32
"""Key/value fields of a subject's details."""
MAX_VALUE_CHARS = 200
MAX_NOTES_CHARS = 4000
"""Free text of a subject's details, characters."""
MAX_NOTE_CHARS = 1000
"""One operator note, characters."""
FIELD_NAME = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
HANDEDNESS = ("left", "right", "ambidextrous")
BREAK_EVENTS = ("break_start",)
"""Journal events that restart the count of runs to the next break."""
RUN_EVENTS = ("run_end", "operator_skip")
"""Journal events that count as a run toward the next break."""


def read_journal(session_dir: Path, limit_bytes: int = MAX_JOURNAL_READ_BYTES) -> list[dict]:
    """The journal's entries (the last `limit_bytes` of the file); lines that are not JSON objects are left out."""
    path = Path(session_dir) / JOURNAL
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            fh.seek(max(0, size - limit_bytes))
            data = fh.read()
    except FileNotFoundError:
        return []
    lines = data.decode("utf-8", "replace").splitlines()
    if len(data) >= limit_bytes and lines:
        lines = lines[1:]  # the first line may be cut
    out = []
    for line in lines:
        try:
            entry = json.loads(line)
        except (ValueError, RecursionError):  # a damaged or hostile line: not an event
            continue
        if isinstance(entry, dict) and isinstance(entry.get("event"), str):
            out.append(entry)
    return out


def runs_since_break(events: list[dict]) -> int:
    """Runs ended (or skipped) since the last break started (or since the journal began)."""
    n = 0
    for e in events:
        if e["event"] in BREAK_EVENTS:
            n = 0
        elif e["event"] in RUN_EVENTS:
            n += 1
    return n


def break_due(runs_since: int, every: int) -> bool:
    """A scheduled break is due after `every` runs (never with ``every = 0``)."""
    return every > 0 and runs_since >= every


def notes_of(events: list[dict], last: int = 50) -> list[tuple[str, str]]:
    """(time, text) of the last `last` operator notes."""
    notes = [
        (str(e.get("time", ""))[:40], str(e.get("text", ""))[:MAX_NOTE_CHARS])
        for e in events
        if e["event"] == "operator_note"
    ]
    return notes[-last:]


def check_note(text) -> str:
    """An operator note, whitespace folded; HoexpError if empty, not text or too long."""
    if not isinstance(text, str):
        raise HoexpError(f"a note is text, got {type(text).__name__}")
    text = " ".join(text.split())
    if not text:
        raise HoexpError("a note is empty; type some text")
    if len(text) > MAX_NOTE_CHARS:
        raise HoexpError(f"note of {len(text)} characters is too long (at most {MAX_NOTE_CHARS})")
    return text


def check_details(fields: dict, notes: str = "") -> dict:
    """A subject's details, validated: ``{"fields": {name: text}, "notes": text}``.

    Field names are lower-case identifiers (at most 32 characters, at most :data:`MAX_FIELDS`
    fields); values are text of at most :data:`MAX_VALUE_CHARS` characters (empty values are
    left out). Two fields are checked when given: ``age`` (whole years, 1-120) and
    ``handedness`` (left, right or ambidextrous). Raises HoexpError naming the value.
    """
    if not isinstance(fields, dict):
        raise HoexpError(f"subject details are key/value pairs, got {type(fields).__name__}")
    if len(fields) > MAX_FIELDS:
        raise HoexpError(f"{len(fields)} subject fields are too many (at most {MAX_FIELDS})")
    out = {}
    for name, value in fields.items():
        if not isinstance(name, str) or not FIELD_NAME.match(name):
            raise HoexpError(f"subject field name {name!r} is not allowed (lower-case letters, digits, _; at most 32)")
        if not isinstance(value, str | int):
            raise HoexpError(f"subject field {name} = {value!r} is not text")
        value = " ".join(str(value).split())
        if not value:
            continue
        if len(value) > MAX_VALUE_CHARS:
            raise HoexpError(f"subject field {name} has {len(value)} characters (at most {MAX_VALUE_CHARS})")
        if name == "age" and not (value.isdigit() and 1 <= int(value) <= 120):
            raise HoexpError(f"age = {value!r} is not allowed (whole years, 1-120)")
        if name == "handedness" and value.lower() not in HANDEDNESS:
            raise HoexpError(f"handedness = {value!r} is not allowed (allowed: {', '.join(HANDEDNESS)})")
        out[name] = value.lower() if name == "handedness" else value
    if not isinstance(notes, str):
        raise HoexpError(f"subject notes are text, got {type(notes).__name__}")
    notes = notes.strip()
    if len(notes) > MAX_NOTES_CHARS:
        raise HoexpError(f"subject notes of {len(notes)} characters are too long (at most {MAX_NOTES_CHARS})")
    return {"fields": out, "notes": notes}


def save_details(session_dir: Path, subject: str, details: dict) -> Path:
    """Write ``<session>/subject.json`` atomically (temporary file, fsync, rename); returns its path."""
    details = check_details(details.get("fields", {}), details.get("notes", ""))
    session_dir = Path(session_dir)
    session_dir.mkdir(parents=True, exist_ok=True)
    path = session_dir / SUBJECT_FILE
    tmp = path.with_name(f".{SUBJECT_FILE}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump({"subject": subject, **details}, fh, indent=1, sort_keys=True)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise HoexpError(f"cannot write {path}: {err.strerror or err}") from None
    return path


def load_details(session_dir: Path) -> dict:
    """The saved details (``{"fields": {}, "notes": ""}`` if none); HoexpError if the file is bad."""
    path = Path(session_dir) / SUBJECT_FILE
    if not path.is_file():
        return {"fields": {}, "notes": ""}
    if path.stat().st_size > 256 * 1024:
        raise HoexpError(f"{path} is {path.stat().st_size} bytes (at most 262144)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError) as exc:
        raise HoexpError(f"{path} is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise HoexpError(f"{path} is not a JSON object")
    return check_details(data.get("fields", {}), data.get("notes", ""))
