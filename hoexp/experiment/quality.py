"""The quality verdict of a run: its timing and display figures against the plan's limits.

A run the loop ends as ``completed`` may still have been shown badly: ticks late, frames of the
participant's display dropped, the display or the platform lagging. :func:`judge` turns the
run's figures and the plan's :class:`~hoexp.plan.QualityLimits` into a verdict, ``ok`` or
``below quality``, with each figure that broke its limit; the ``run_end`` event carries it as
``quality: {verdict, failed, figures}`` (its ``status`` stays ``completed``), and so do the loop's
result line and ``recording/closed``. A figure that does not apply to a run is ``None`` and not
judged: tick lateness under the fast clock, display figures without the session display (or with
fewer than two frames), platform lag without motion or with the in-process platform model.
Recordings made before the verdict existed read as ``not judged``.

Pure functions except :class:`QualityWatch`, the per-tick counter :func:`~hoexp.experiment.run.execute_run`
feeds.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from hoexp.plan import Platform, QualityLimits

__all__ = [
    "BELOW",
    "NOT_JUDGED",
    "OK",
    "QualityWatch",
    "figures_of",
    "judge",
    "model_yaw",
    "platform_extra_lag_ms",
    "status_text",
    "verdict_of",
]

OK, BELOW, NOT_JUDGED = "ok", "below quality", "not judged"

MAX_LAG_TICKS = 50
"""Largest platform lag searched beyond the plan's model, ticks (0.5 s at 100 Hz)."""
MIN_LEAD_TICKS = 5
"""Largest lead of the recorded platform over the model searched, ticks (a state sampled early)."""


def _pct(value: float) -> str:
    return f"{value * 100:.3g} %"


def _ms(value: float) -> str:
    return f"{value:.3g} ms"


# (figure, limit field, words of a broken limit: value, limit, limits) in the order they are reported
CHECKS = (
    (
        "dropped_frame_fraction",
        "max_dropped_frame_fraction",
        lambda v, lim, q: f"dropped {_pct(v)} of display frames > {_pct(lim)}",
    ),
    (
        "display_lag_p95_ms",
        "max_display_lag_p95_ms",
        lambda v, lim, q: f"display lag p95 {_ms(v)} > {_ms(lim)}",
    ),
    ("overruns", "max_overruns", lambda v, lim, q: f"{v} tick overruns > {lim}"),
    (
        "late_tick_fraction",
        "max_late_tick_fraction",
        lambda v, lim, q: f"{_pct(v)} of ticks more than {_ms(q.late_tick_ms)} late > {_pct(lim)}",
    ),
    (
        "platform_extra_lag_ms",
        "max_platform_extra_lag_ms",
        lambda v, lim, q: f"platform {_ms(v)} behind the plan's platform model > {_ms(lim)}",
    ),
)
FIGURES = tuple(name for name, _, _ in CHECKS) + ("late_ticks", "display_frames")
"""Every figure of a verdict (``None`` where it does not apply)."""


def _number(value) -> float | None:
    """A finite number as float (int kept), else None (a figure that does not apply)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, int):
        return value
    return value if math.isfinite(value) else None


def figures_of(
    *,
    ticks: int,
    overruns: int | None = None,
    late_ticks: int | None = None,
    display_frames: dict | None = None,
    platform_extra_lag_ms: float | None = None,
) -> dict:
    """The figures of a run, as :func:`judge` reads them.

    Parameters
    ----------
    ticks : int
        Ticks recorded.
    overruns, late_ticks : int or None
        Tick overruns and late ticks (None: the fast clock, lateness does not apply).
    display_frames : dict or None
        :func:`hoexp.station.display_figures.frame_figures` of the session display (None: none).
    platform_extra_lag_ms : float or None
        :func:`platform_extra_lag_ms` (None: does not apply).
    """
    frames = (display_frames or {}).get("frames")
    frames = frames if isinstance(frames, int) and not isinstance(frames, bool) else None
    dropped = (display_frames or {}).get("dropped_frames")
    judged_display = frames is not None and frames >= 2 and isinstance(dropped, int)
    return dict(
        dropped_frame_fraction=dropped / frames if judged_display else None,
        display_lag_p95_ms=_number((display_frames or {}).get("lag_p95_ms")) if judged_display else None,
        overruns=overruns,
        late_tick_fraction=late_ticks / ticks if late_ticks is not None and ticks > 0 else None,
        platform_extra_lag_ms=_number(platform_extra_lag_ms),
        late_ticks=late_ticks,
        display_frames=frames,
    )


def judge(figures: dict, limits: QualityLimits) -> dict:
    """The verdict on a run's `figures` (:func:`figures_of`) under `limits`.

    A figure breaks its limit when it is above it (a figure equal to its limit passes); a figure
    that is None is not judged.

    Returns
    -------
    dict
        ``verdict`` (``ok`` or ``below quality``), ``failed`` (one dict per broken limit:
        ``figure``, ``value``, ``limit``, ``text``, in the order of :data:`CHECKS`) and
        ``figures`` (all of them, JSON-ready: None where not applicable).
    """
    failed = []
    for name, limit_name, words in CHECKS:
        value = _number(figures.get(name))
        limit = getattr(limits, limit_name)
        if value is not None and value > limit:
            failed.append(dict(figure=name, value=value, limit=limit, text=words(value, limit, limits)))
    return dict(
        verdict=BELOW if failed else OK,
        failed=failed,
        figures={name: _number(figures.get(name)) for name in FIGURES},
    )


def verdict_of(quality) -> str:
    """``ok``, ``below quality`` or ``not judged`` (no verdict: a recording older than the verdict)."""
    verdict = quality.get("verdict") if isinstance(quality, dict) else None
    return verdict if verdict in (OK, BELOW) else NOT_JUDGED


def failed_text(quality) -> str:
    """The broken limits in words, ``;``-separated ("" if none)."""
    failed = quality.get("failed") if isinstance(quality, dict) else None
    if not isinstance(failed, list):
        return ""
    return "; ".join(str(f.get("text", f.get("figure", "?"))) for f in failed if isinstance(f, dict))


def status_text(status: str, quality=None) -> str:
    """The status shown to people: ``completed, below quality (dropped 38 % of display frames > 5 %)``."""
    if status == "completed" and verdict_of(quality) == BELOW:
        why = failed_text(quality)
        return f"completed, {BELOW}" + (f" ({why})" if why else "")
    return status


def model_yaw(setpoint_yaw, platform: Platform, dt_s: float) -> np.ndarray:
    """The yaw the plan's platform model reports at each tick for these setpoints, deg.

    The same arithmetic as :class:`~hoexp.sim.platform.PlatformModel` fed the setpoint of tick
    k - 1 (the state recorded with tick k): its delay, the actuator's yaw and the yaw limit, on a
    whole array at once (the rate and acceleration limits do not touch the yaw)."""
    from hoexp.sim.lti import FractionalDelay
    from hoexp.sim.platform import PlatformDynamics

    sp = np.nan_to_num(np.asarray(setpoint_yaw, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    n = len(sp)
    delay = FractionalDelay(platform.delay_s - dt_s, dt_s)
    padded = np.concatenate((np.zeros(delay.whole + 1), sp))
    out = padded[1 : n + 1] * (1.0 - delay.frac) + padded[:n] * delay.frac  # sp[k - whole] and sp[k - whole - 1]
    actuator = PlatformDynamics(platform, dt_s).actuator
    if actuator is not None:  # yaw(k) = C0 x(k+1), x(k+1) = A x(k) + B u(k): a two-state loop on floats
        (a00, a01), (a10, a11) = actuator.ad.tolist()
        b0, b1 = actuator.bd[:, 0].tolist()
        c0, c1 = actuator.cd[0].tolist()
        x0 = x1 = 0.0
        values = out.tolist()
        for k, u in enumerate(values):
            x0, x1 = a00 * x0 + a01 * x1 + b0 * u, a10 * x0 + a11 * x1 + b1 * u
            values[k] = c0 * x0 + c1 * x1
        out = np.array(values)
    if platform.yaw_limit_deg is not None:
        out = np.clip(out, -platform.yaw_limit_deg, platform.yaw_limit_deg)
    return np.concatenate(([0.0], out[:-1]))


def platform_extra_lag_ms(setpoint_yaw, platform_yaw, platform: Platform, dt_s: float) -> float | None:
    """How far the recorded platform yaw lags the plan's platform model fed the recorded setpoints, ms.

    The model (:func:`model_yaw`: the plan's delay, actuator and limits) is run on the setpoints;
    the lag is the shift, in whole ticks from -:data:`MIN_LEAD_TICKS` to :data:`MAX_LAG_TICKS`,
    that brings the model's yaw closest (least squares) to the recorded one; 0 for a platform that
    is exactly the model (the fast clock). None if the setpoints do not move or the run is too
    short to tell.
    """
    rec = np.asarray(platform_yaw, dtype=np.float64)
    n = min(len(setpoint_yaw), len(rec))
    start = MAX_LAG_TICKS
    if n < start + MIN_LEAD_TICKS + 10:
        return None
    expected = model_yaw(np.asarray(setpoint_yaw, dtype=np.float64)[:n], platform, dt_s)
    rec = rec[:n]
    if not np.ptp(expected[start:]) > 1e-9:
        return None
    target = rec[start : n - MIN_LEAD_TICKS]
    best, best_err = None, math.inf
    for lag in range(-MIN_LEAD_TICKS, MAX_LAG_TICKS + 1):
        diff = target - expected[start - lag : n - MIN_LEAD_TICKS - lag]
        diff = diff[np.isfinite(diff)]
        if len(diff) < 10:
            continue
        err = float(np.mean(diff * diff))
        if err < best_err - 1e-15:
            best, best_err = lag, err
    return None if best is None else best * dt_s * 1e3


class QualityWatch:
    """Counts a run's late ticks and keeps its yaw setpoints and platform states for the verdict.

    Parameters
    ----------
    limits : QualityLimits
    realtime : bool
        Tick lateness applies (not the fast clock).
    platform : Platform or None
        The plan's platform, when the platform lag applies (a motion condition with a platform
        other than the in-process model); None otherwise.
    dt_s : float
        Tick period of the plan, s.
    """

    def __init__(self, limits: QualityLimits, *, realtime: bool, platform: Platform | None, dt_s: float):
        self.limits, self.realtime, self.platform, self.dt_s = limits, realtime, platform, dt_s
        self.late_s = limits.late_tick_ms / 1e3
        self.late_ticks = 0
        self.setpoint_yaw = array("d")
        self.platform_yaw = array("d")
        self.per_tick = realtime or platform is not None
        """Whether :meth:`tick` needs to see the ticks."""

    def tick(self, s) -> None:
        """Called with each scalar TickSample."""
        if s.tick_lateness > self.late_s:
            self.late_ticks += 1
        if self.platform is not None:
            self.setpoint_yaw.append(s.setpoint_yaw)
            self.platform_yaw.append(s.platform_yaw)

    def verdict(self, ticks: int, overruns: int, display_frames: dict | None) -> dict:
        """The run's quality (:func:`judge`) from what was counted and the display's figures."""
        lag = None
        if self.platform is not None:
            lag = platform_extra_lag_ms(self.setpoint_yaw, self.platform_yaw, self.platform, self.dt_s)
        figures = figures_of(
            ticks=ticks,
            overruns=overruns if self.realtime else None,
            late_ticks=self.late_ticks if self.realtime else None,
            display_frames=display_frames,
            platform_extra_lag_ms=lag,
        )
        return judge(figures, self.limits)
