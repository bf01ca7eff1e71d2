"""Writing a new MCAP file from a scanned one (recovery, plot copies): the shared parts.

* :func:`write_new_file` creates the file exclusively (never overwrites), hands it to a writer
  function, syncs it, and removes it again if anything fails, so a half-written file never stays.
* :func:`start_copy` starts an MCAP writer on it with the scanned file's header, schemas,
  channels and metadata records, and returns the old-to-new channel ids.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO, TypeVar

from mcap.writer import CompressionType, Writer

from hoexp.errors import RecordingError, RecordingFault
from hoexp.recording.scan import Scan

__all__ = ["start_copy", "write_new_file"]

T = TypeVar("T")


def write_new_file(dst: Path, write: Callable[[BinaryIO], T], what: str = "") -> T:
    """Create `dst` (never overwritten), let `write` fill it, fsync; on failure remove it.

    Parameters
    ----------
    dst : Path
        The new file.
    write : callable(file) -> T
        Writes the content; its return value is returned.
    what : str
        Why the file is written, for messages (e.g. ``"to recover run.mcap"``).

    Raises
    ------
    RecordingError
        If `dst` exists or cannot be created or written.
    """
    why = f" {what}" if what else ""
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
        fh = open(dst, "xb")  # noqa: SIM115  (closed below, also on error)
    except FileExistsError:
        raise RecordingError(f"cannot write {dst}{why}: it already exists and is never overwritten") from None
    except OSError as err:
        raise RecordingFault(f"cannot create {dst}{why}: {err.strerror or err}") from None
    try:
        with fh:
            out = write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as err:
        dst.unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise RecordingFault(f"cannot write {dst}{why}: {err.strerror or err}") from None
        raise
    return out


def start_copy(fh: BinaryIO, scan: Scan, library_note: str) -> tuple[Writer, dict[int, int]]:
    """An MCAP writer on `fh` with `scan`'s profile, schemas, channels and metadata records.

    Returns the writer (started) and the map from the scanned file's channel ids to the new ones.
    """
    w = Writer(fh, compression=CompressionType.LZ4)
    w.start(profile=scan.header.profile, library=f"{scan.header.library}; {library_note}".lstrip("; "))
    sids = {old: w.register_schema(s.name, s.encoding, s.data) for old, s in sorted(scan.schemas.items())}
    cids = {
        old: w.register_channel(c.topic, c.message_encoding, sids.get(c.schema_id, 0), dict(c.metadata))
        for old, c in sorted(scan.channels.items())
    }
    for record in scan.metadata:
        w.add_metadata(record.name, dict(record.metadata))
    return w, cids
