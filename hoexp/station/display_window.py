"""The session display's window settings: the plan's ``display.window``, overridden by the command line."""

from __future__ import annotations

import math
import re

from hoexp.errors import HoexpError
from hoexp.plan.window import MAX_SIZE_PX, MIN_SIZE_PX, WindowSettings

__all__ = ["parse_size", "resolve_window"]

_SIZE = re.compile(r"^\s*(\d{1,5})\s*[xX]\s*(\d{1,5})\s*$")


def parse_size(text: str) -> tuple[int, int]:
    """``"1920x1080"`` -> (1920, 1080), px; HoexpError naming the value and the allowed range."""
    m = _SIZE.match(text)
    allowed = f"WIDTHxHEIGHT in px, {MIN_SIZE_PX[0]}x{MIN_SIZE_PX[1]} to {MAX_SIZE_PX[0]}x{MAX_SIZE_PX[1]}"
    if not m:
        raise HoexpError(f"--size {text!r}: give {allowed}, e.g. 1920x1080")
    w, h = int(m.group(1)), int(m.group(2))
    if not (MIN_SIZE_PX[0] <= w <= MAX_SIZE_PX[0] and MIN_SIZE_PX[1] <= h <= MAX_SIZE_PX[1]):
        raise HoexpError(f"--size {text!r}: allowed {allowed}")
    return w, h


def resolve_window(
    plan_window: WindowSettings,
    fullscreen: bool | None = None,
    size: str | None = None,
    monitor: int | None = None,
    refresh_hz: float | None = None,
) -> WindowSettings:
    """The window to open: the plan's settings with every option given on the command line replacing its own.

    Parameters
    ----------
    plan_window : WindowSettings
        ``plan.display.window`` (defaults: windowed 800x600 on monitor 0, 60 Hz).
    fullscreen : bool, optional
        ``--fullscreen`` (True) / ``--windowed`` (False).
    size : str, optional
        ``--size WxH``, px.
    monitor : int, optional
        ``--monitor N``, 0-15.
    refresh_hz : float, optional
        ``--refresh-hz``, 10-360 Hz.
    """
    changes: dict = {}
    if fullscreen is not None:
        changes["fullscreen"] = bool(fullscreen)
    if size is not None:
        changes["size_px"] = parse_size(size)
    if monitor is not None:
        if not 0 <= monitor <= 15:
            raise HoexpError(f"--monitor {monitor}: allowed 0 to 15")
        changes["monitor"] = monitor
    if refresh_hz is not None:
        if not (math.isfinite(refresh_hz) and 10 <= refresh_hz <= 360):
            raise HoexpError(f"--refresh-hz {refresh_hz}: allowed 10 to 360 Hz")
        changes["refresh_hz"] = float(refresh_hz)
    return WindowSettings(**{**plan_window.model_dump(), **changes})
