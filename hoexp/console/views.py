"""The console's status lines from a :class:`~hoexp.console.controller.ConsoleController`
(the running run, the station's health, the break timer): text shared by the TUI and ``--auto``."""

from __future__ import annotations

import math

from hoexp.console import estimate as est
from hoexp.experiment.quality import status_text


def run_text(ctl) -> str:
    """The running run's line, or idle with the last run."""
    st = ctl.status
    if st.get("state") in ("starting", "running"):
        head = f"{st['state']} {st.get('condition', '')} {st.get('run_id', '')}"
        return f"{head}  {est.run_line(st.get('t') or 0.0, ctl.duration_s, ctl.speed)}"
    last = ctl.last
    if last is None:
        return "idle"
    rms = last.get("rms_e_deg")
    rms_txt = f" RMS {rms:.3f} deg" if isinstance(rms, float) and math.isfinite(rms) else ""
    status = status_text(last["status"], last.get("quality"))
    return f"idle | last {last['condition']} {last['run_id']}{rms_txt} [{status}] {last.get('reason') or ''}"


def health_text(ctl) -> str:
    """The health panel: the connection to the station first (a lost one is not a dead process:
    every token is gone with it, so no process is named), then each process by its token."""
    from hoexp.console.keeper import link_state

    st, h = ctl.status, ctl.health
    link = link_state(ctl)
    given_up = ctl.keeper.given_up
    if link == "lost":
        ours = ctl.router.proc is not None and "router" not in given_up and not ctl.router.stopped
        parts = [
            f"connection to the station LOST (no router on {ctl.endpoint}): "
            + ("the console restarts its router" if ours else "press p to start a router"),
            "platform, display, analysis: unknown while the connection is lost",
        ]
    else:
        parts = [
            "router alive"
            if link == "ok"
            else "router: not `hoexp router` (a process started before the console holds the endpoint: "
            "if it stops, the station's connection is lost)",
            f"platform {'alive' if h.platform_alive else 'NOT alive (p starts it)'}",
            f"analysis {'alive' if h.analysis_alive else 'not running'}",
        ]
        if ctl.display_session:
            parts.insert(2, f"display {'alive' if h.display_alive else 'NOT alive (p starts it)'}")
    parts += [f"{name}: restarts given up (p)" for name in given_up]
    if st.get("state") == "running":
        late = st.get("max_lateness_ms")
        parts.append(f"tick lateness {late:.2f} ms" if late is not None else "tick lateness -")
        parts.append(f"overruns {st.get('overruns') if st.get('overruns') is not None else '-'}")
    if h.dropped:
        parts.append(f"{h.dropped} bad messages dropped")
    return " | ".join(parts)


def break_text(ctl) -> str:
    left = ctl.break_left_s()
    if left is not None:
        return f"BREAK {est.format_duration(left)} left" + (" (over: start when ready)" if left <= 0 else "")
    every = ctl.plan.session.break_every_runs
    if ctl.session_complete:
        return "session complete: no more breaks"
    if ctl.break_due:
        return (
            f"break due ({ctl.runs_since_break} runs since the last; {est.format_duration(ctl.plan.session.break_s)})"
        )
    return f"next break after {every - ctl.runs_since_break} more run(s)" if every else "no scheduled breaks"
