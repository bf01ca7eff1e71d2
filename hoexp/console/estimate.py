"""Session and run progress for the operator console: runs done and to go, time estimates,
and the text of the progress bars, RMS trends and the live error trace (pure functions, no
terminal, no zenoh).

The estimate of the time left is ``runs_left * (run_duration_s / speed + overhead_s)`` plus the
breaks still due: `overhead_s` is the mean measured wall time of a run beyond its duration
(process start, the countdown and feedback on the display, closing the file), or
:data:`DEFAULT_OVERHEAD_S` before the first run has been measured. How many training runs a
condition still needs is not known in advance: the estimate counts the fewest the training
rule allows (``runs_left_min``) and also gives the most (``runs_left_max``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_OVERHEAD_S = 8.0
"""Wall time of a run beyond its duration before one is measured, s (process start ~2 s, the
display's 3 s countdown and 3 s feedback)."""
SPARK = "▁▂▃▄▅▆▇█"


def loop_speed(loop_args) -> float:
    """Real-time factor of the loop processes from their arguments (``inf`` for the fast clock)."""
    args = list(loop_args)
    if "--clock" in args and args[args.index("--clock") + 1] == "fast":
        return math.inf
    if "--speed" in args:
        return float(args[args.index("--speed") + 1])
    return 1.0


def run_duration_s(plan) -> float:
    """Run time of one run (run-in, measurement window, fade-out), s of run time."""
    return plan.timing.n_ticks * plan.timing.dt_s


def runs_left(progress, rule) -> tuple[int, int]:
    """(fewest, most) runs still to record over all conditions under the training rule."""
    fewest = most = 0
    for p in progress:
        if not p.training_done:
            n = len(p.training_rms)
            fewest += min(max(rule.min_runs, rule.consistency_runs, n + 1), rule.max_runs) - n
            most += rule.max_runs - n
            fewest += rule.measurement_runs
            most += rule.measurement_runs
        else:
            left = rule.measurement_runs - len(p.measurement_rms) - sum(s.startswith("measurement") for s in p.skipped)
            fewest += max(left, 0)
            most += max(left, 0)
    return fewest, most


def runs_done(progress) -> int:
    """Completed runs (training and measurement) over all conditions."""
    return sum(len(p.training_rms) + len(p.measurement_rms) for p in progress)


@dataclass(frozen=True)
class SessionEstimate:
    """Where a session stands, with its time estimate."""

    runs_done: int
    runs_left_min: int
    runs_left_max: int
    elapsed_s: float
    """Wall time since the console opened the session, s."""
    eta_s: float
    """Estimated wall time left (fewest runs, breaks included), s; 0 when nothing is left."""
    eta_max_s: float
    """The same with the most training runs the rule allows, s."""
    overhead_s: float
    """Wall time of a run beyond its duration used in the estimate, s."""
    measured: bool
    """The overhead is measured (False: :data:`DEFAULT_OVERHEAD_S`)."""


def mean_overhead_s(overheads_s) -> tuple[float, bool]:
    """Mean of the measured per-run overheads, s (and True), or the default (and False)."""
    vals = [v for v in overheads_s if math.isfinite(v)]
    if not vals:
        return DEFAULT_OVERHEAD_S, False
    return max(0.0, sum(vals) / len(vals)), True


def breaks_left(done: int, left: int, every: int) -> int:
    """Scheduled breaks between the runs still to record (none after the last run)."""
    if every <= 0 or left <= 0:
        return 0
    return (done + left - 1) // every - done // every


def estimate(progress, plan, *, speed: float, elapsed_s: float, overheads_s=(), runs_since_break: int = 0):
    """The session's :class:`SessionEstimate`.

    Parameters
    ----------
    progress : list of ConditionProgress
    plan : Plan
    speed : float
        Real-time factor of the loop processes' clock (``inf`` for the fast clock).
    elapsed_s : float
        Wall time since the session was opened, s.
    overheads_s : sequence of float
        Measured wall time of each run beyond ``run_duration_s / speed``, s.
    runs_since_break : int
        Runs since the last break (for the breaks still due).
    """
    if not speed > 0:
        raise ValueError(f"speed = {speed} must be > 0")
    fewest, most = runs_left(progress, plan.training)
    overhead, measured = mean_overhead_s(overheads_s)
    per_run = run_duration_s(plan) / speed + overhead
    every, brk = plan.session.break_every_runs, plan.session.break_s
    return SessionEstimate(
        runs_done(progress),
        fewest,
        most,
        elapsed_s,
        fewest * per_run + breaks_left(runs_since_break, fewest, every) * brk,
        most * per_run + breaks_left(runs_since_break, most, every) * brk,
        overhead,
        measured,
    )


def format_duration(seconds: float) -> str:
    """``m:ss`` or ``h:mm:ss`` of a duration in s; ``-`` if not finite."""
    if not math.isfinite(seconds):
        return "-"
    s = max(0, round(seconds))
    h, rest = divmod(s, 3600)
    m, sec = divmod(rest, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


def bar(fraction: float, width: int = 30) -> str:
    """A text progress bar of `width` cells for `fraction` in [0, 1]."""
    f = min(max(fraction if math.isfinite(fraction) else 0.0, 0.0), 1.0)
    full = round(f * width)
    return "█" * full + "░" * (width - full)


def session_line(est: SessionEstimate) -> str:
    """One line: runs done / to go, time so far, estimated time left."""
    total_min, total_max = est.runs_done + est.runs_left_min, est.runs_done + est.runs_left_max
    total = str(total_min) if total_min == total_max else f"{total_min}-{total_max}"
    togo = (
        str(est.runs_left_min) if est.runs_left_min == est.runs_left_max else f"{est.runs_left_min}-{est.runs_left_max}"
    )
    eta = format_duration(est.eta_s)
    if est.eta_max_s > est.eta_s + 1:
        eta += f" (at most {format_duration(est.eta_max_s)})"
    return (
        f"runs {est.runs_done}/{total} done, {togo} to go | time {format_duration(est.elapsed_s)} | left ~{eta}"
        f" | overhead {est.overhead_s:.1f} s/run{'' if est.measured else ' (assumed)'}"
    )


def run_line(t_s: float, duration_s: float, speed: float, width: int = 30) -> str:
    """The running run: bar, t / duration (run time, s) and the wall time left."""
    frac = t_s / duration_s if duration_s > 0 else 1.0
    left_s = max(duration_s - t_s, 0.0) / speed if speed > 0 and math.isfinite(speed) else 0.0
    return f"{bar(frac, width)} t {t_s:5.1f}/{duration_s:.1f} s, {format_duration(left_s)} left"


def trend_text(p) -> str:
    """A condition's RMS errors in order (T training, M measurement, deg) and what was skipped;
    ``!`` after a run completed below quality."""

    def values(rms, below) -> str:
        return " ".join(f"{r:.2f}" + ("!" if i < len(below) and below[i] else "") for i, r in enumerate(rms))

    parts = []
    if p.training_rms:
        parts.append("T " + values(p.training_rms, getattr(p, "training_below", ())))
    if p.measurement_rms:
        parts.append("M " + values(p.measurement_rms, getattr(p, "measurement_below", ())))
    if p.skipped:
        parts.append("skipped " + ", ".join(p.skipped))
    return " | ".join(parts) or "-"


def sparkline(values, width: int = 50, scale: float | None = None) -> str:
    """Block characters for `values` (the last `width`), bottom at -scale, top at +scale
    (default: the largest magnitude); a missing value (None, NaN) is a blank."""
    vals = list(values)[-width:]
    finite = [abs(v) for v in vals if v is not None and math.isfinite(v)]
    top = scale if scale and scale > 0 else (max(finite) if finite and max(finite) > 0 else 1.0)
    out = []
    for v in vals:
        if v is None or not math.isfinite(v):
            out.append(" ")
            continue
        level = (min(max(v / top, -1.0), 1.0) + 1.0) / 2.0
        out.append(SPARK[min(int(level * len(SPARK)), len(SPARK) - 1)])
    return "".join(out)
