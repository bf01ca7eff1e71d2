"""Paths that arrive from outside (announcements on zenoh, a client's request) confined to a root.

:func:`recording_inside` accepts only a regular ``.mcap`` file that resolves (symlinks
followed) inside the recordings root, and its errors never tell whether something exists
outside the root.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from hoexp.errors import RecordingError

__all__ = ["MAX_PATH_CHARS", "recording_inside"]

MAX_PATH_CHARS = 4096
"""Longest path accepted from outside."""


def _shown(path: str) -> str:
    return path if len(path) <= 200 else path[:200] + "..."


def recording_inside(root: str | Path, path) -> Path:
    """The announced `path` as a recording file inside `root`.

    Parameters
    ----------
    root : path
        The recordings root; `path` may be absolute or relative to it.
    path : str
        As announced (untrusted).

    Returns
    -------
    Path
        The resolved file.

    Raises
    ------
    RecordingError
        If `path` is not a string, too long, outside `root` (``..``, an absolute path elsewhere, a
        symlink out), not a regular ``.mcap`` file, or missing. The message names `path` as given
        and the rule, nothing found outside `root`.
    """
    if not isinstance(path, str) or not path or "\0" in path or len(path) > MAX_PATH_CHARS:
        raise RecordingError(
            f"announced path {path!r:.200}: not a file path (a string of 1-{MAX_PATH_CHARS} characters)"
        )
    base = Path(root).resolve()
    candidate = Path(path) if os.path.isabs(path) else base / path
    resolved = candidate.resolve()  # follows symlinks as far as they exist
    if not resolved.is_relative_to(base):
        raise RecordingError(f"announced path {_shown(path)}: outside the recordings folder {base}; refused")
    if resolved.suffix != ".mcap":
        raise RecordingError(f"announced path {_shown(path)}: not an .mcap recording; refused")
    try:
        mode = os.stat(resolved).st_mode
    except OSError:
        raise RecordingError(f"announced path {_shown(path)}: no such recording in {base}") from None
    if not stat.S_ISREG(mode):
        raise RecordingError(f"announced path {_shown(path)}: not a regular file; refused")
    return resolved
