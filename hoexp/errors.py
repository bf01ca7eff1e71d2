"""User-facing errors.

Every error a user can cause (a bad plan, a bad path, a corrupt recording) is raised as a
:class:`HoexpError` whose message names the file, field or value and what is allowed. The
command-line entry point prints that message and exits with status 2; it never shows a
traceback for these.
"""


class HoexpError(Exception):
    """An error caused by input the user can fix; ``str(err)`` is the complete message."""


class PlanError(HoexpError):
    """An experiment plan that does not validate."""


class RecordingError(HoexpError):
    """A recording that cannot be written or read (missing, truncated, corrupt, wrong path)."""
