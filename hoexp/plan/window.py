"""The participant's window: the plan's optional ``display.window`` section.

``hoexp display PLAN`` opens the window once for a session; its size, mode and monitor come
from here unless the command line overrides them (``--fullscreen/--windowed``, ``--size``,
``--monitor``).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["MAX_SIZE_PX", "MIN_SIZE_PX", "WindowSettings"]

MIN_SIZE_PX = (320, 240)
"""Smallest window, px (width, height): the PFD's texts stay legible."""
MAX_SIZE_PX = (7680, 4320)
"""Largest window, px (8K)."""


class WindowSettings(BaseModel):
    """The display process's window.

    Attributes
    ----------
    fullscreen : bool
        Fill the monitor (its own resolution; `size_px` is then ignored).
    size_px : (int, int)
        Window size, px, when not full screen; 320x240 to 7680x4320.
    monitor : int
        Monitor index (pygame 2 ``set_mode(..., display=N)``), 0-15.
    refresh_hz : float
        The display's frame rate, Hz (the monitor's refresh rate), 10-360; frames more than 1.5
        periods apart count as dropped.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    fullscreen: bool = False
    size_px: tuple[
        Annotated[int, Field(ge=MIN_SIZE_PX[0], le=MAX_SIZE_PX[0], strict=True)],
        Annotated[int, Field(ge=MIN_SIZE_PX[1], le=MAX_SIZE_PX[1], strict=True)],
    ] = (800, 600)
    monitor: Annotated[int, Field(ge=0, le=15, strict=True)] = 0
    refresh_hz: Annotated[float, Field(ge=10, le=360, allow_inf_nan=False)] = 60.0
