"""Replay recorded runs in the Rerun viewer: a :class:`~hoexp.recording.Run` as rerun entities.

Every run becomes **one rerun recording** (application id ``"hoexp"``, so the runs of a session
group together in the viewer; recording id derived from the run, see :func:`recording_id_for`).
Everything is sent with the columnar API (``send_columns``), one call per entity, so a 90 s run
(9,000 ticks) converts in well under a second after reading. Timelines: ``run_time`` (the run's
own ``t``, s, as a duration) and ``tick`` (``k``).

Entity layout (see ``docs/replay.md``)::

    /signals/<field>      every TickSample field but k and t, one scalar per tick, units as recorded
    /display/...          the PFD as the participant saw it, in its 800 x 600 pixel frame:
                          background (static image of the scale), e/bar (compensatory),
                          f_t/bar, f_t/head, x/wings, x/bar, e/line (pursuit), */off_scale arrows
    /run/info             static markdown: subject, condition, run kind, plan, status ...
    /run/plan             static markdown: the recorded plan YAML
    /run/events           TextLog rows at the events' run times

The live sink (:mod:`hoexp.replay_live`) sends the same ``/signals`` and ``/display`` entities
from batches of ticks with :func:`send_signals` and :func:`send_display`.
"""

from __future__ import annotations

import json
import math
import os
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from hoexp.replay.display import DISPLAY_SIZE, DisplayGeometry, display_geometry, send_display, send_display_static
from hoexp.replay.timelines import TICK_TIMELINE, TIMELINE, time_columns
from hoexp.sim.signals import SIGNALS as SIGNAL_TABLE

__all__ = [
    "APPLICATION_ID",
    "DISPLAY_SIZE",
    "SIGNALS",
    "TICK_TIMELINE",
    "TIMELINE",
    "DisplayGeometry",
    "display_geometry",
    "log_run",
    "metadata_markdown",
    "new_recording",
    "recording_id_for",
    "recording_name",
    "send_display",
    "send_display_static",
    "send_events",
    "send_identity",
    "send_signal_styles",
    "send_signals",
]

APPLICATION_ID = "hoexp"
"""Application id of every hoexp recording (the viewer groups recordings by it)."""

SIGNALS: dict[str, tuple[str, tuple[int, int, int]]] = {
    name: (sig.name_with_unit, sig.colour) for name, sig in SIGNAL_TABLE.items() if sig.colour is not None
}
"""Field -> (series name with unit, colour) for every ``/signals/<field>`` entity (from
:data:`hoexp.sim.signals.SIGNALS`)."""
_LEVELS = {"WARNING": "WARN", "FATAL": "CRITICAL"}


def recording_id_for(metadata: dict[str, Any], start_time_ns: int | None, path: str | os.PathLike | None) -> str:
    """A stable recording id for a run: the same file always gives the same id.

    Parameters
    ----------
    metadata : dict
        ``Run.metadata`` (plan hash, subject, condition, run id).
    start_time_ns : int or None
        ``Run.start_time_ns``: tells apart two files of the same slot.
    path : path-like or None
        The file; only its name is used, so ``X.recovered.mcap`` differs from ``X.mcap``.

    Returns
    -------
    str
        A UUID (version 5) as text.
    """
    key = "/".join(str(metadata.get(k, "")) for k in ("plan_sha256", "subject", "condition", "run_id"))
    key += f"/{start_time_ns}/{Path(path).name if path else ''}"
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "hoexp:" + key))


def recording_name(metadata: dict[str, Any]) -> str:
    """Name shown in the viewer's recording list, e.g. ``smoke · subject 1 · C0 · measurement-01``."""
    md = metadata
    return (
        f"{md.get('plan_name') or '?'} · subject {md.get('subject') or '?'} · "
        f"{md.get('condition') or '?'} · {md.get('run_id') or '?'}"
    )


def new_recording(recording_id: str) -> rr.RecordingStream:
    """A recording stream of application :data:`APPLICATION_ID` (set its sink before logging).

    Parameters
    ----------
    recording_id : str
        From :func:`recording_id_for` (replay) or the live sink.

    Returns
    -------
    rerun.RecordingStream
    """
    return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)


def send_identity(rec: rr.RecordingStream, metadata: dict[str, Any], start_time_ns: int | None) -> None:
    """Recording name, start time and the ``run`` recording property (subject, condition, ...)."""
    rec.send_recording_name(recording_name(metadata))
    if start_time_ns:
        rec.send_recording_start_time_nanos(int(start_time_ns))
    props = {k: str(metadata.get(k, "")) for k in ("plan_name", "subject", "condition", "run_id", "run_kind")}
    rec.send_property("run", rr.AnyValues(**props))


def send_signal_styles(rec: rr.RecordingStream) -> None:
    """Static series names and colours of the ``/signals`` entities (once per recording)."""
    for name, (label, color) in SIGNALS.items():
        rec.log(f"signals/{name}", rr.SeriesLines(names=label, colors=color), static=True)


def send_signals(rec: rr.RecordingStream, signals: dict[str, np.ndarray], *, yield_gil: bool = False) -> None:
    """Send every tick field as a scalar column, one ``send_columns`` call per field.

    Parameters
    ----------
    rec : rerun.RecordingStream
    signals : dict of str to ndarray
        At least ``k`` and ``t`` and any of the :data:`SIGNALS` fields, all of equal length.
    yield_gil : bool
        Give up the GIL after every call (the live sink's thread, so the tick never waits long).
    """
    if len(signals["t"]) == 0:
        return
    indexes = time_columns(signals)
    for name in SIGNALS:
        if name in signals:
            values = np.asarray(signals[name], np.float64)
            rec.send_columns(f"signals/{name}", indexes=indexes, columns=rr.Scalars.columns(scalars=values))
            if yield_gil:
                time.sleep(0)  # a thread waiting for the GIL (the tick) gets it now, not after the switch interval


def metadata_markdown(
    metadata: dict[str, Any],
    *,
    n_ticks: int | None = None,
    t_last: float | None = None,
    status: str = "",
    path: str | os.PathLike | None = None,
    notes=(),
) -> str:
    """The run's metadata as a markdown document (shown by the blueprint's *run* panel)."""
    md = dict(metadata)
    try:
        extra = json.loads(md.get("extra_json") or "{}")
    except ValueError:
        extra = {"extra_json": md.get("extra_json")}
    cond = extra.pop("condition", None) if isinstance(extra, dict) else None
    sha = str(md.get("plan_sha256") or "")
    rows = [
        ("plan", f"{md.get('plan_name', '')} (sha256 {sha[:12]})" if sha else md.get("plan_name", "")),
        ("subject", md.get("subject")),
        ("condition", md.get("condition")),
        ("run", f"{md.get('run_id', '')} ({md.get('run_kind', '')} run {md.get('run_index', '')})"),
        ("seed", md.get("seed")),
        ("clock", md.get("clock")),
        ("started", md.get("start_time_iso")),
        ("software", md.get("software_version")),
    ]
    if isinstance(cond, dict):
        motion = cond.get("motion") or {}
        brk = motion.get("break_frequency_rad_s")
        rows.insert(
            3,
            (
                "display / motion",
                f"{cond.get('display', '')} / K_mf {motion.get('k_mf', motion.get('gain', ''))}"
                + (f", washout break frequency {brk} rad/s" if brk is not None else "")
                + (f" ({cond['description']})" if cond.get("description") else ""),
            ),
        )
    if n_ticks is not None:
        rows.append(("ticks", f"{n_ticks}" + (f" (t = 0 … {t_last:.2f} s)" if t_last is not None else "")))
    if status:
        rows.append(("status", status))
    if path:
        rows.append(("file", f"`{path}`"))
    if isinstance(extra, dict):
        rows += [(k, json.dumps(v) if isinstance(v, (dict, list)) else v) for k, v in sorted(extra.items())]
    rows += [("note", n) for n in notes]
    text = f"# {md.get('run_id', 'run')}: subject {md.get('subject', '?')}, {md.get('condition', '?')}\n\n"
    text += "| | |\n|---|---|\n" + "".join(f"| {k} | {str(v).replace('|', '/')} |\n" for k, v in rows)
    return text


def send_events(rec: rr.RecordingStream, events: list[dict[str, Any]]) -> None:
    """Send the run's events as ``/run/events`` TextLog rows at their run times."""
    if not events:
        return
    texts, levels = [], []
    for ev in events:
        details = {k: v for k, v in ev.items() if k not in ("t", "kind", "level")}
        texts.append(f"{ev.get('kind')}: " + ", ".join(f"{k}={v}" for k, v in details.items()))
        levels.append(_LEVELS.get(ev.get("level", "INFO"), ev.get("level", "INFO")))
    rec.send_columns(
        "run/events",
        indexes=[rr.TimeColumn(TIMELINE, duration=[float(ev["t"]) for ev in events])],
        columns=rr.TextLog.columns(text=texts, level=levels),
    )


def display_of(run) -> tuple[str, float]:
    """(display kind, full scale) from the recorded plan, else from the recorded condition."""
    from hoexp.errors import HoexpError
    from hoexp.plan import parse_plan

    md = run.metadata
    try:
        plan = parse_plan(md.get("plan_yaml") or "", source=f"{run.path} (recorded plan)")
        return plan.conditions[md.get("condition")].display, plan.display.full_scale_deg
    except (HoexpError, KeyError, TypeError, ValueError):
        try:
            display = json.loads(md.get("extra_json") or "{}")["condition"]["display"]
        except (ValueError, KeyError, TypeError):
            display = "compensatory"
        return display, 10.0


def log_run(rec: rr.RecordingStream, run, *, display: str | None = None) -> None:
    """Send one recorded run to `rec`: identity, metadata, signals, display and events.

    Parameters
    ----------
    rec : rerun.RecordingStream
        With its sink set (file, viewer); see :func:`new_recording`.
    run : hoexp.recording.Run
        From :func:`hoexp.recording.read_run`.
    display : {'compensatory', 'pursuit'}, optional
        Override the recorded condition's display (default: from the recorded plan).
    """
    kind, full_scale = display_of(run)
    geom = display_geometry(display or kind, full_scale)
    send_identity(rec, run.metadata, run.start_time_ns)
    end = run.end_event or {}
    status = ("complete" if run.complete else "incomplete") + (", recovered" if run.recovered else "")
    if end:
        status += f"; {end.get('status', '')}, RMS e {float(end.get('rms_e_deg', math.nan)):.3f} deg"
    t_last = float(run.signals["t"][-1]) if run.n_ticks else None
    rec.log(
        "run/info",
        rr.TextDocument(
            metadata_markdown(
                run.metadata, n_ticks=run.n_ticks, t_last=t_last, status=status, path=run.path, notes=run.notes
            ),
            media_type="text/markdown",
        ),
        static=True,
    )
    plan_yaml = run.metadata.get("plan_yaml") or "(no plan recorded)"
    rec.log(
        "run/plan",
        rr.TextDocument(
            f"# plan {run.metadata.get('plan_name', '')}\n\n```yaml\n{plan_yaml}\n```\n", media_type="text/markdown"
        ),
        static=True,
    )
    send_signal_styles(rec)
    send_display_static(rec, geom)
    send_signals(rec, run.signals)
    send_display(rec, run.signals, geom)
    send_events(rec, run.events)
