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

:class:`SalvagingClose`, the base class of :class:`~hoexp.recording.RunWriter`, is that path: the first
failed write remembered, ``close()`` (footer, or :func:`seal`) and the ``run_end`` corrected.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer, Message

from hoexp.errors import RecordingError, RecordingFault
from hoexp.recording.scan import MAGIC

__all__ = ["RESERVE_BYTES", "Reserve", "SalvagingClose", "seal"]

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


class SalvagingClose:
    """The failure and closing half of :class:`~hoexp.recording.RunWriter` (its base class).

    The writer sets up what these methods use: ``path``, ``failure``, ``salvage``, ``last_t``,
    ``ticks_kept``, ``write_event``, and ``_closed``, ``_file``, ``_writer`` (the mcap writer),
    ``_ticks`` (its tick batch), ``_reserve`` (a :class:`Reserve`), ``_good_bytes`` (the file's
    length at the last good flush), ``_since_flush`` (the event messages since) and ``_end`` (the
    last ``run_end``'s details with its ``t_s``).
    """

    path: Path
    failure: RecordingError | None
    salvage: str

    def _failed(self, err: OSError) -> RecordingError:
        """Remember the first failed write: from now on no tick is written, events wait for close()."""
        if self.failure is None:
            at = "before the first tick" if self.last_t is None else f"after t = {self.last_t:.2f} s"
            self.failure = RecordingFault(
                f"cannot write recording {self.path}: {err.strerror or err} (the recording stopped {at})"
            )
        return self.failure

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._closed

    def close(self) -> None:
        """Write the summary and footer, sync the file to disk and close it (idempotent).

        After a failed write the file is sealed instead (:func:`seal`) and :attr:`salvage` says how;
        nothing is raised (the failure was raised by the write).
        """
        if self._closed:
            return
        self._closed = True
        if self.failure is None:
            try:
                self._ticks.drain()
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            except OSError as err:
                self._failed(err)
        try:
            self._file.close()
        except OSError as err:
            self._failed(err)
        self._reserve.release()
        if self.failure is not None:
            self._correct_run_end()
            self.salvage = seal(self.path, self._good_bytes, self._since_flush)

    def _correct_run_end(self) -> None:
        """A write that failed after the run ended (its ``run_end`` flush, the footer, the writer
        thread's last ticks) must not leave a run recorded as completed with ticks missing:
        append a ``fault`` and a ``run_end`` that say so (the reader takes the last ``run_end``)."""
        end = self._end
        if end is None or str(end.get("reason", "")).startswith("recording failed"):
            return  # no end written (the file reads as cut short), or the run already says why
        self._closed = False  # the two events only join the sealed tail
        try:
            reason = f"recording failed: {self.failure}"
            if end.get("status") not in (None, "completed") and end.get("reason"):
                reason = f"{end['reason']}; {reason}"
            t_s = end.pop("t_s")
            status = "aborted" if end.get("status") == "aborted" else "invalid"
            self.write_event(t_s, "fault", level="ERROR", reason=reason, ticks_kept=self.ticks_kept)
            self.write_event(t_s, "run_end", **{**end, "status": status, "reason": reason, "ticks": self.ticks_kept})
        finally:
            self._closed = True
