"""User-facing errors and the exit statuses of the ``hoexp`` command.

Every error a user can cause or meet (a bad plan, a bad path, a corrupt recording, a full
disk) is raised as a :class:`HoexpError` whose message names the file, field or value and
what is allowed. The command-line entry point prints that message in one line, without a
traceback, and exits with the error's :attr:`HoexpError.exit_status`:

* :class:`UsageError` -- the command line itself is wrong (:attr:`ExitStatus.USAGE`);
* :class:`HoexpError`, :class:`PlanError`, :class:`RecordingError` -- a check refused the
  input or the state before the work was done (:attr:`ExitStatus.REFUSED`);
* :class:`FaultError`, :class:`RecordingFault` -- the work started and failed at run time
  (:attr:`ExitStatus.FAULT`).

:class:`ExitStatus` is the one table of exit statuses; the README's table lists the same
values (a test checks it).
"""

from __future__ import annotations

from enum import IntEnum

__all__ = [
    "ExitStatus",
    "HoexpError",
    "UsageError",
    "FaultError",
    "PlanError",
    "RecordingError",
    "RecordingFault",
    "DEBUG_ENV",
]

DEBUG_ENV = "HOEXP_DEBUG"
"""Set this environment variable to 1 to see the traceback of an unexpected error."""


class ExitStatus(IntEnum):
    """The exit statuses of ``hoexp <command>`` (the README's "Exit statuses" table).

    Each member is an ``int`` with a one-line :attr:`summary` (shown by ``hoexp --help``);
    the text below each member explains it.
    """

    def __new__(cls, value: int, summary: str):
        member = int.__new__(cls, value)
        member._value_ = value
        member.summary = summary
        return member

    OK = 0, "success"
    """Success: everything asked for was done."""

    PARTIAL = 1, "partly done: some inputs failed (named on stderr), the others were processed"
    """Partly done: some inputs failed and are named on stderr, the others were processed
    (``hoexp export`` or ``hoexp analyze`` with unreadable files, ``hoexp montecarlo`` with
    failed identifications)."""

    USAGE = 2, "usage error: the command line is wrong"
    """Usage error: the command line is wrong, found without reading any file (an unknown
    option, a missing argument, a value of the wrong form or range, options that exclude or
    need each other). argparse's own errors exit with this status."""

    INVALID_RUN = 3, "hoexp run: the run was recorded but is invalid"
    """``hoexp run`` only: the run was recorded to the end but is invalid (a fault during the
    run, e.g. the platform fell silent or the disk filled up; its recording says why)."""

    REFUSED = 4, "refused: a check of the inputs or of the station refused the work"
    """Refused: a check of the inputs or of the station refused to start the work, and nothing
    was changed (an invalid plan, a missing or corrupt file, a file that would be overwritten,
    a locked session, no platform alive, an unreachable router or scheduler, a missing
    optional part). Fix what the message names and run the same command again."""

    FAULT = 5, "fault: the work started and failed at run time"
    """Fault: the work started and failed at run time (a recording or the journal could not be
    written, a process it started died, repeated failed runs, an unexpected error). The message
    says where the details are; what was recorded before stays on disk."""

    INTERRUPTED = 130, "interrupted (Ctrl-C, SIGTERM) or the run aborted; what was recorded is kept"
    """Interrupted: Ctrl-C or SIGTERM (128 + SIGINT), or ``hoexp run``'s run was aborted by the
    operator. Everything recorded so far is kept; the same command resumes."""


class HoexpError(Exception):
    """An error the user can fix or act on; ``str(err)`` is the complete message.

    Raised as such it means a check *refused* the input or the state
    (:attr:`ExitStatus.REFUSED`); subclasses set another :attr:`exit_status`."""

    exit_status: ExitStatus = ExitStatus.REFUSED
    """The exit status of ``hoexp`` when this error ends a command."""


class UsageError(HoexpError):
    """The command line is wrong (options that exclude each other, a value of the wrong form)."""

    exit_status = ExitStatus.USAGE


class FaultError(HoexpError):
    """Something failed at run time, after the work started (a process died, a write failed)."""

    exit_status = ExitStatus.FAULT


class PlanError(HoexpError):
    """An experiment plan that does not validate."""


class RecordingError(HoexpError):
    """A recording that cannot be written or read (missing, truncated, corrupt, wrong path)."""


class RecordingFault(RecordingError, FaultError):
    """A recording, a copy of one or the session journal that could not be written (disk full,
    I/O error): a :class:`RecordingError` that is a fault, not a refusal."""
