"""A recording's status without its ticks: is it complete, was it cut short, how did it end.

A session decides what to run next from the files it has (:mod:`hoexp.experiment.session`): for
every run it needs only whether the file is complete or was interrupted, its run id and its
``run_end`` event. :func:`read_run` decodes every tick for that (about two thirds of its time);
:func:`read_status` scans the file the same way — every record read, every chunk's size and CRC
checked, so it stops exactly where :func:`read_run` stops — but only counts the ``/tick`` and
``/display/frame`` messages instead of keeping and decoding them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hoexp.recording.reader import (
    RunEnd,
    decode_events,
    decode_run_info,
    decoded,
    read_run,
    tick_channel_of,
    tick_class,
)
from hoexp.recording.scan import Scan, scan_file

__all__ = ["RunStatus", "read_status"]

_DROPPED = ("/tick", "/display/frame")


@dataclass
class RunStatus(RunEnd):
    """What :func:`read_status` tells of a recording: the fields of :class:`~hoexp.recording.Run`
    without ``signals`` and ``frames``, and the number of ticks.

    Attributes
    ----------
    path : Path
        The file read.
    metadata : dict
        The ``hoexp.RunInfo`` fields, as in ``Run.metadata``.
    events : list of dict
        Events in time order, as in ``Run.events`` (``t`` in s).
    complete : bool
        True if the file has a footer and a ``run_end`` event (``Run.complete``).
    recovered : bool
        True if the file had no valid footer and was read up to the break (``Run.recovered``).
    n_ticks : int
        Number of ``/tick`` messages read (``Run.n_ticks``).
    tick_rate_hz : float or None
        From the ``/tick`` channel metadata.
    start_time_ns : int or None
        Wall time of run time 0, ns since the Unix epoch.
    notes : list of str
        What was wrong with the file, if anything (``Run.notes``).
    """

    path: Path
    metadata: dict[str, Any]
    events: list[dict[str, Any]]
    complete: bool
    recovered: bool
    n_ticks: int
    tick_rate_hz: float | None = None
    start_time_ns: int | None = None
    notes: list[str] = field(default_factory=list)


def read_status(path: str | os.PathLike[str]) -> RunStatus:
    """Read a recording's status: :func:`~hoexp.recording.read_run` without decoding a tick.

    Parameters
    ----------
    path : str or os.PathLike
        An MCAP file written by :class:`~hoexp.recording.RunWriter` (or recovered from one).

    Returns
    -------
    RunStatus
        Every field equal to the same field of ``read_run(path)``.

    Raises
    ------
    RecordingError
        Where :func:`~hoexp.recording.read_run` raises, with the same message — except for
        ``/tick`` or ``/display/frame`` messages that do not decode, which only decoding them
        would show (a file whose chunks pass their CRC but whose message bytes do not fit its
        schema: never a file a hoexp writer made).
    """
    scan = scan_file(path, drop_topics=_DROPPED)
    status = decoded(scan, _status)
    return status if status is not None else _from_run(path)


def _status(scan: Scan) -> RunStatus | None:
    notes = [] if scan.footer else [f"recovery mode: {scan.problem}"]
    tick_channel = tick_channel_of(scan)
    tick_class(scan, tick_channel, notes)
    tid = tick_channel.id
    n_ticks = scan.dropped.get(tid, 0) + sum(1 for m in scan.messages if m.channel_id == tid)
    metadata, start_ns = decode_run_info(scan)
    if start_ns is None and n_ticks:
        return None  # run time 0 from the first tick's t: only decoding the ticks tells (no /run/info)
    tick_rate = tick_channel.metadata.get("tick_rate_hz")
    events = decode_events(scan, start_ns or 0)
    return RunStatus(
        path=scan.path,
        metadata=metadata,
        events=events,
        complete=scan.footer and any(event["kind"] == "run_end" for event in events),
        recovered=not scan.footer,
        n_ticks=n_ticks,
        tick_rate_hz=float(tick_rate) if tick_rate else None,
        start_time_ns=start_ns,
        notes=notes,
    )


def _from_run(path: str | os.PathLike[str]) -> RunStatus:
    run = read_run(path)
    return RunStatus(
        path=run.path,
        metadata=run.metadata,
        events=run.events,
        complete=run.complete,
        recovered=run.recovered,
        n_ticks=run.n_ticks,
        tick_rate_hz=run.tick_rate_hz,
        start_time_ns=run.start_time_ns,
        notes=run.notes,
    )
