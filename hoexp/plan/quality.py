"""The limits of a run's quality verdict: the plan's optional ``quality`` section.

Every run ends with a verdict (:mod:`hoexp.experiment.quality`): ``ok`` or ``below quality``,
with the figures that broke one of these limits. A figure that does not apply to a run is not
judged: tick lateness under the fast clock, display figures without the session display,
platform lag without motion or with the in-process platform model. The defaults here are the
one source of truth; a plan without the section gets them.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["QualityLimits"]

Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
Milliseconds = Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)]


class QualityLimits(BaseModel):
    """Limits of a run's quality verdict; a figure above its limit makes the run ``below quality``.

    Attributes
    ----------
    max_overruns : int
        Tick overruns (a tick that started after its successor's deadline), 0-1,000,000.
    late_tick_ms : float
        A tick that starts more than this after its deadline is late, ms (0-10,000, > 0).
    max_late_tick_fraction : float
        Fraction of the run's ticks that may be late, 0-1.
    max_dropped_frame_fraction : float
        Dropped frames of the participant's display (intervals longer than 1.5 frame periods)
        per frame shown, 0-1.
    max_display_lag_p95_ms : float
        95th percentile of the display lag (tick values published to the frame's flip), ms
        (0-10,000, > 0).
    max_platform_extra_lag_ms : float
        How far the recorded platform state may lag behind the plan's own platform model
        (``platform``: delay and actuator, simulated from the recorded setpoints), ms
        (0-10,000, > 0). The platform process adds its transport, about one tick.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_overruns: Annotated[int, Field(ge=0, le=1_000_000, strict=True)] = 5
    late_tick_ms: Milliseconds = 2.0
    max_late_tick_fraction: Fraction = 0.01
    max_dropped_frame_fraction: Fraction = 0.05
    max_display_lag_p95_ms: Milliseconds = 35.0
    max_platform_extra_lag_ms: Milliseconds = 20.0
