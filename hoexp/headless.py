"""Headless sessions with the simulated pilot, as the CLI, the tests and the benchmarks run them.

:func:`headless_session` builds a :class:`~hoexp.session.Session` from a plan argument with the
simulated pilot, a clock and a platform (the in-process model, or the ``hoexp platform``
process over zenoh), optionally announcing each closed recording and streaming it to Rerun.
"""

from __future__ import annotations

import time
from pathlib import Path

from .errors import HoexpError
from .plan import load_plan, plan_sha256, resolve_plan_path

__all__ = ["load_plan_arg", "live_factory", "announcer", "headless_session"]


def load_plan_arg(plan_arg: str):
    """A plan argument (file or shipped name) -> ``(path, plan, text, sha256)``."""
    path = resolve_plan_path(plan_arg)
    plan = load_plan(path)
    return path, plan, path.read_text(encoding="utf-8"), plan_sha256(path)


def live_factory(target: str | None):
    """``--rerun`` target -> a per-run factory of live rerun sinks (None: no live view).

    ``spawn`` starts a viewer on 127.0.0.1; an address (``rerun+http://...``) connects to one;
    anything else is a folder to save one ``<run-id>.rrd`` per run into.
    """
    if not target:
        return None
    from .replay_live import RerunLiveSink

    def make(spec):
        if target == "spawn":
            return RerunLiveSink.for_spec(spec, spawn=True)
        if target.startswith(("rerun", "http")):
            return RerunLiveSink.for_spec(spec, connect=target)
        folder = Path(target)
        folder.mkdir(parents=True, exist_ok=True)
        return RerunLiveSink.for_spec(spec, save=folder / f"{spec.subject}_{spec.condition}_{spec.run_id}.rrd")

    return make


def announcer(station: str, endpoint: str | None = None, config_file: str | None = None):
    """A session's ``on_run_closed`` callback that announces each closed file on zenoh."""
    from .transport import key, open_session, publish_json

    session = open_session(endpoint, config_file)
    topic = key(station, "recording", "closed")

    def announce(result, spec):
        publish_json(session, topic, dict(path=str(Path(result.path).resolve()), plan=spec.plan.name,
                                          subject=spec.subject, condition=spec.condition, run_id=spec.run_id,
                                          run_kind=spec.kind, status=result.status))

    announce.session = session
    return announce


def headless_session(plan_arg: str, subject: str, recordings: str, *, clock: str = "fast", f_n=None,
                     speed: float = 1.0, on_run_closed=None, log=print, platform: str = "model",
                     zenoh_session=None, station: str = "lab", rerun: str | None = None):
    """Build and run a session with the simulated pilot and the in-process platform model."""
    from .closed_loop import remnant_gain
    from .inputs import ModelPilotSource
    from .platform import PlatformModel
    from .clock import FastClock
    from .session import Session

    path, plan, text, sha = load_plan_arg(plan_arg)
    if plan.simulated_pilot is None:
        raise HoexpError(f"{path}: the plan has no simulated_pilot section, so --pilot model cannot fly it")
    f_n = plan.simulated_pilot.remnant.f_n if f_n is None else f_n
    if not 0 <= f_n < 1:
        raise HoexpError(f"--f-n {f_n}: F_n must lie in [0, 1)")
    k_n = {c: remnant_gain(plan, c, f_n) for c in plan.conditions}
    if clock == "realtime":
        from .realtime import RealTimeClock

        def make_clock():
            return RealTimeClock(plan.timing.tick_rate_hz, speed=speed)
    else:
        make_clock = FastClock
    if platform == "zenoh":
        if zenoh_session is None:
            raise HoexpError("platform 'zenoh' needs a zenoh session")
        from .platform_link import PlatformLink

        link = PlatformLink(zenoh_session, station, plan.timing.dt_s,
                            silence_timeout_s=plan.platform.silence_timeout_s)

        def make_platform(c):
            if plan.conditions[c].motion.gain > 0:
                link.require_alive()
            return link
    else:
        def make_platform(c):
            return PlatformModel(plan.platform, plan.timing.dt_s)
    session = Session(plan, text, sha, subject, Path(recordings),
                      make_source=lambda c: ModelPilotSource(plan, c, k_n=k_n[c]),
                      make_platform=make_platform,
                      make_clock=make_clock, clock_name=clock, on_run_closed=on_run_closed, log=log,
                      make_live=live_factory(rerun),
                      extra={"pilot": "model", "f_n": f_n, "k_n": k_n})
    t0 = time.perf_counter()
    session.run()
    return session, time.perf_counter() - t0
