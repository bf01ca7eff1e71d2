"""Headless sessions on the station: the real-time clock, the platform process over zenoh, and
announcing each closed recording for the analysis service."""

from __future__ import annotations

from pathlib import Path

from hoexp.errors import HoexpError
from hoexp.experiment.headless import headless_session, load_plan_arg

__all__ = ["station_session", "announcer"]


def station_session(
    plan_arg: str,
    subject: str,
    recordings: str,
    *,
    clock: str = "fast",
    speed: float = 1.0,
    platform: str = "model",
    zenoh_session=None,
    station: str = "lab",
    **kwargs,
):
    """:func:`~hoexp.experiment.headless.headless_session` with the station's clock and platform.

    Parameters
    ----------
    clock : {"fast", "realtime"}
        ``realtime``: the 100 Hz wall clock, `speed` times faster (demos, tests).
    platform : {"model", "zenoh"}
        ``zenoh``: the ``hoexp platform`` process on `station`, through `zenoh_session`.
    **kwargs
        Passed on (``f_n``, ``on_run_closed``, ``log``, ``make_live``).
    """
    _, plan, _, _ = load_plan_arg(plan_arg)
    make_clock = None
    if clock == "realtime":
        from hoexp.station.realtime import RealTimeClock

        def make_clock():
            return RealTimeClock(plan.timing.tick_rate_hz, speed=speed)

    make_platform = None
    if platform == "zenoh":
        if zenoh_session is None:
            raise HoexpError("platform 'zenoh' needs a zenoh session")
        from hoexp.station.platform_link import PlatformLink

        link = PlatformLink(
            zenoh_session,
            station,
            plan.timing.dt_s,
            silence_timeout_s=plan.platform.silence_timeout_s,
            follow_tolerance_deg=None if plan.platform.actuator else 0.01,
        )

        def make_platform(c):
            if plan.conditions[c].has_motion:
                link.require_alive()
            return link

    try:
        return headless_session(
            plan_arg,
            subject,
            recordings,
            make_clock=make_clock,
            clock_name=clock,
            make_platform=make_platform,
            **kwargs,
        )
    finally:
        if make_platform is not None:
            link.close()  # its subscribers and liveliness watch


def announcer(station: str, endpoint: str | None = None, config_file: str | None = None):
    """A session's ``on_run_closed`` callback that announces each closed file on zenoh."""
    from hoexp.station.transport import key, open_session, publish_json

    session = open_session(endpoint, config_file)
    topic = key(station, "recording", "closed")

    def announce(result, spec):
        publish_json(
            session,
            topic,
            dict(
                path=str(Path(result.path).resolve()),
                plan=spec.plan.name,
                subject=spec.subject,
                condition=spec.condition,
                run_id=spec.run_id,
                run_kind=spec.kind,
                status=result.status,
                reason=result.reason,
                rms_e_deg=result.rms_e_deg,
                **({"recording_error": result.recording_error} if result.recording_error else {}),
            ),
        )

    announce.session = session
    return announce
