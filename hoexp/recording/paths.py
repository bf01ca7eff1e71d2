"""Recording paths that cannot escape their folder.

Every component of a recording path (plan name, subject id, condition, run id) must match
:data:`hoexp.plan.names.SAFE_NAME` (letters, digits, ``_`` and ``-``, not starting with a
separator or dot), and the resolved path is checked to lie inside the recordings root.
"""

from __future__ import annotations

from pathlib import Path

from hoexp.errors import HoexpError
from hoexp.plan.names import check_name


def safe_join(root: str | Path, *parts: tuple[str, str]) -> Path:
    """Join checked ``(kind, name)`` components below `root`; the result stays inside `root`."""
    base = Path(root).resolve()
    path = base
    for kind, name in parts:
        path = path / check_name(kind, name)
    resolved = path.resolve()
    if not resolved.is_relative_to(base):  # a symlink inside root pointing outside
        raise HoexpError(f"{path} resolves to {resolved}, outside the recordings folder {base}")
    return resolved


def run_folder(root: str | Path, plan: str, subject: str, condition: str) -> Path:
    """``<root>/<plan>/<subject>/<condition>``, checked."""
    return safe_join(root, ("plan name", plan), ("subject id", subject), ("condition", condition))


def check_recordings_folder(root: str | Path, min_free_bytes: int = 200 * 2**20) -> Path:
    """Fail early, before a run starts, if the recordings folder cannot take a run.

    Creates the folder if needed, writes and removes a probe file, and checks the free space
    (default 200 MiB: a 90 s run takes about 1.5 MB, a session well under 100 MB).
    """
    import os
    import shutil
    import tempfile

    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=root)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise HoexpError(
            f"recordings folder {root} is not writable ({exc.strerror or exc}); choose another with --recordings"
        ) from None
    free = shutil.disk_usage(root).free
    if free < min_free_bytes:
        raise HoexpError(
            f"recordings folder {root} has {free / 2**20:.1f} MiB free, at least "
            f"{min_free_bytes / 2**20:.0f} MiB are needed before a run starts"
        )
    return root
