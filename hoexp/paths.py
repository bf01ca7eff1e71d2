"""Recording paths that cannot escape their folder.

Every component of a recording path (plan name, subject id, condition, run id) must match
:data:`hoexp.plan.SAFE_NAME` (letters, digits, ``_`` and ``-``, not starting with a
separator or dot), and the resolved path is checked to lie inside the recordings root.
"""

from __future__ import annotations

from pathlib import Path

from .errors import HoexpError
from .plan import SAFE_NAME


def check_name(kind: str, value: str) -> str:
    """Return `value` if it is a safe folder/file name component, else raise HoexpError."""
    if not isinstance(value, str) or not SAFE_NAME.match(value):
        raise HoexpError(f"{kind} {value!r} is not allowed: use 1-64 letters, digits, '_' or '-', "
                         "starting with a letter or digit (it becomes a folder name)")
    return value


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
