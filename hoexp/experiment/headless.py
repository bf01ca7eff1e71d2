"""Headless sessions with the simulated pilot, as the CLI, the tests and the benchmarks run them.

:func:`headless_session` builds a :class:`~hoexp.experiment.session_runner.Session` from a plan
argument with the simulated pilot. The clock and the platform default to the fast clock and
the in-process platform model; the station layer hands in the real-time clock and the zenoh
platform link (:func:`hoexp.station.sessions.station_session`), the replay layer a live sink.
"""

from __future__ import annotations

import time
from pathlib import Path

from hoexp.errors import HoexpError, UsageError
from hoexp.plan import load_plan, plan_sha256, resolve_plan_path

__all__ = ["load_plan_arg", "headless_session"]


def load_plan_arg(plan_arg: str):
    """A plan argument (file or shipped name) -> ``(path, plan, text, sha256)``."""
    path = resolve_plan_path(plan_arg)
    plan = load_plan(path)
    return path, plan, path.read_text(encoding="utf-8"), plan_sha256(path)


def headless_session(
    plan_arg: str,
    subject: str,
    recordings: str,
    *,
    f_n=None,
    on_run_closed=None,
    log=print,
    make_clock=None,
    clock_name: str = "fast",
    make_platform=None,
    make_live=None,
):
    """Build and run a session of `plan_arg` for `subject` with the simulated pilot.

    Parameters
    ----------
    plan_arg : str
        Plan file or shipped plan name.
    subject : str
    recordings : str or Path
        Recordings root.
    f_n : float, optional
        Remnant intensity F_n in [0, 1) (default: the plan's).
    on_run_closed, log
        As for :class:`~hoexp.experiment.session_runner.Session`.
    make_clock : callable, optional
        ``() -> clock`` (default: :class:`~hoexp.sim.clock.FastClock`), named `clock_name`.
    make_platform : callable, optional
        ``condition -> PlatformPort`` (default: a new :class:`~hoexp.sim.platform.PlatformModel`).
    make_live : callable, optional
        ``RunSpec -> live sink`` per run (e.g. :func:`hoexp.replay.live.live_factory`).

    Returns
    -------
    (Session, float)
        The session and its wall time, s.
    """
    from hoexp.experiment.session_runner import Session
    from hoexp.sim.clock import FastClock
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.pilot import for_condition as pilot_for_condition
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource

    path, plan, text, sha = load_plan_arg(plan_arg)
    if plan.simulated_pilot is None:
        raise HoexpError(f"{path}: the plan has no simulated_pilot section, so --pilot model cannot fly it")
    f_n = plan.simulated_pilot.remnant.f_n if f_n is None else f_n
    if not 0 <= f_n < 1:
        raise UsageError(f"--f-n {f_n}: F_n must lie in [0, 1)")
    try:
        k_n = {c: remnant_gain(plan, c, f_n) for c in plan.conditions}
    except ValueError as exc:  # an F_n the loop cannot reach
        raise HoexpError(f"--f-n {f_n}: {exc}") from None
    # the parameters the pilot flies, per condition (a subject's own with a subject spread): the truth a fit checks
    pilot_parameters = {c: pilot_for_condition(plan, c, subject=subject).params.model_dump() for c in plan.conditions}
    if make_platform is None:

        def make_platform(c):
            return PlatformModel(plan.platform, plan.timing.dt_s)

    session = Session(
        plan,
        text,
        sha,
        subject,
        Path(recordings),
        make_source=lambda c: ModelPilotSource(plan, c, k_n=k_n[c], subject=subject),
        make_platform=make_platform,
        make_clock=make_clock or FastClock,
        clock_name=clock_name,
        on_run_closed=on_run_closed,
        log=log,
        make_live=make_live,
        extra={"pilot": "model", "f_n": f_n, "k_n": k_n, "pilot_parameters": pilot_parameters},
    )
    t0 = time.perf_counter()
    session.run()
    return session, time.perf_counter() - t0
