"""The two timelines of every hoexp rerun recording."""

from __future__ import annotations

import numpy as np
import rerun as rr

__all__ = ["TIMELINE", "TICK_TIMELINE", "time_columns"]

TIMELINE = "run_time"
"""Duration timeline: the run's own time ``t`` (0 at the start of the run-in)."""
TICK_TIMELINE = "tick"
"""Sequence timeline: the tick index ``k``."""


def time_columns(signals: dict[str, np.ndarray]) -> list[rr.TimeColumn]:
    """Both timelines for a batch of ticks (``t`` and ``k`` of `signals`)."""
    return [
        rr.TimeColumn(TIMELINE, duration=np.asarray(signals["t"], np.float64)),
        rr.TimeColumn(TICK_TIMELINE, sequence=np.asarray(signals["k"], np.int64)),
    ]
