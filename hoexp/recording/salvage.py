"""What a writer does when the disk fails under it: keep what is on disk, close the file properly.

A full disk (``ENOSPC``) or an I/O error can hit any write of a run. :class:`RunWriter` then stops
writing ticks, and :func:`seal` turns the file into a complete, readable MCAP file:

1. the file is cut back to the end of the last chunk that was flushed whole (a clean record
   boundary; at most ``flush_interval_s`` of ticks are lost),
2. the :class:`Reserve` — a small file allocated beside the recording when it was opened — is
   deleted, which frees the room for step 3 even on a full disk,
3. the run's events since that flush (``fault``, ``run_end``; the reason names the error) are
   appended as messages outside chunks, then a data-end record, a footer without summary and the
   closing magic, and the file is synced.

The result reads with :func:`hoexp.recording.read_run` as a finished run with the events that say
why it stopped; seeking readers fall back to reading it front to back (it has no summary). If even
that fails, the file is left cut at the clean boundary: :func:`hoexp.recording.recover` rebuilds it.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer, Message

from hoexp.errors import RecordingFault
from hoexp.recording.scan import MAGIC

__all__ = ["RESERVE_BYTES", "Reserve", "seal"]

RESERVE_BYTES = 256 * 1024
"""Room kept free beside each recording for closing it after a disk-full error."""


class Reserve:
    """A preallocated file beside a recording (``.<name>.reserve``), deleted to make room.

    Raises
    ------
    RecordingError
        If the space cannot be allocated (the disk is already full).
    """

    def __init__(self, recording: Path, size: int = RESERVE_BYTES):
        self.path = recording.with_name(f".{recording.name}.reserve")
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o600)
            try:
                os.posix_fallocate(fd, 0, size)
            finally:
                os.close(fd)
        except OSError as err:
            self.path.unlink(missing_ok=True)
            raise RecordingFault(
                f"cannot keep {size // 1024} KiB free beside {recording}: {err.strerror or err}"
            ) from None

    def release(self) -> None:
        with contextlib.suppress(OSError):
            self.path.unlink(missing_ok=True)


def seal(path: Path, good_bytes: int, tail: list[Message]) -> str:
    """Cut `path` back to `good_bytes`, append `tail` and a footer; return what was done (a sentence)."""
    try:
        with open(path, "r+b") as fh:
            fh.truncate(good_bytes)
            fh.seek(good_bytes)
            out = RecordBuilder()
            for message in tail:
                message.write(out)
            DataEnd(data_section_crc=0).write(out)
            Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(out)
            fh.write(out.end() + MAGIC)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        return (
            f"kept the first {good_bytes} bytes (whole chunks); closing the file failed too "
            f"({err.strerror or err}): `hoexp recover {path}` rebuilds it"
        )
    return f"kept the first {good_bytes} bytes (whole chunks) and closed the file with {len(tail)} event(s)"
