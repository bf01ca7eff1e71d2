"""Names that become folder names, file names and zenoh key segments.

Plan names, subject ids, condition names, run ids and station names all match
:data:`SAFE_NAME`: 1-64 letters, digits, ``_`` or ``-``, starting with a letter or digit.
"""

from __future__ import annotations

import re

from hoexp.errors import HoexpError

__all__ = ["SAFE_NAME", "check_name"]

SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def check_name(kind: str, value: str) -> str:
    """Return `value` if it is a safe folder/file name component, else raise HoexpError."""
    if not isinstance(value, str) or not SAFE_NAME.match(value):
        raise HoexpError(
            f"{kind} {value!r} is not allowed: use 1-64 letters, digits, '_' or '-', "
            "starting with a letter or digit (it becomes a folder name)"
        )
    return value
