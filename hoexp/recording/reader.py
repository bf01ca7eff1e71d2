"""Read a run recording back into numpy arrays, including files of killed writers.

:func:`read_run` always reads the file front to back as a record stream (the way a non-seeking
MCAP reader does). For a file that ends with a valid footer this reads everything; for a file
whose writer was killed (no footer, a chunk cut in half) it keeps every complete chunk before the
cut and returns a :class:`Run` with ``recovered=True``. Every chunk is checked against its CRC
before any of its messages is used, so a half-written chunk is never half-used.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel

from hoexp.errors import RecordingError
from hoexp.recording.scan import MAGIC, Scan, scan_file
from hoexp.recording.schema import (
    DISPLAY_FRAME_FIELDS,
    DISPLAY_FRAME_SCHEMA,
    LEVELS,
    LOG_SCHEMA,
    RUN_INFO_SCHEMA,
    TICK_SCHEMA,
    message_class,
)
from hoexp.sim.signals import TICK_FIELDS

__all__ = ["Run", "expand_paths", "iter_runs", "read_run"]

_LEVEL_NAMES = {number: name for name, number in LEVELS.items()}


class RunEnd:
    """What a run's events say about its end (for :class:`Run` and :class:`~hoexp.recording.status.RunStatus`)."""

    events: list[dict[str, Any]]

    @property
    def end_event(self) -> dict[str, Any] | None:
        """The last ``run_end`` event (status, reason, ticks, RMS e, ...), or None for a run cut short."""
        return next((e for e in reversed(self.events) if e.get("kind") == "run_end"), None)

    @property
    def quality(self) -> str:
        """The run's quality verdict from its ``run_end``: ``ok``, ``below quality``, or ``not judged``
        (a recording older than the verdict, or a run cut short)."""
        quality = (self.end_event or {}).get("quality")
        verdict = quality.get("verdict") if isinstance(quality, dict) else None
        return verdict if verdict in ("ok", "below quality") else "not judged"


@dataclass
class Run(RunEnd):
    """One recorded run.

    Attributes
    ----------
    path : Path
        The file read.
    signals : dict of str to numpy.ndarray
        One array per tick field (:data:`hoexp.sim.signals.TICK_FIELDS` and any other field in the
        file's schema): ``k`` int64, ``in_window`` bool, the rest float64, in tick order.
    metadata : dict
        The ``hoexp.RunInfo`` fields (``run_index`` and ``seed`` as int, the rest str).
    events : list of dict
        Events in time order: ``t`` (s), ``kind``, ``level`` and the decoded JSON details.
    complete : bool
        True if the file has a footer and a ``run_end`` event.
    recovered : bool
        True if the file had no valid footer and was read up to the break (recovery mode).
    tick_rate_hz : float or None
        From the ``/tick`` channel metadata.
    start_time_ns : int or None
        Wall time of run time 0, ns since the Unix epoch.
    notes : list of str
        What was wrong with the file, if anything (why recovery was needed, missing fields).
    frames : dict of str to numpy.ndarray
        The session display's frame reports (``/display/frame``), one array per field of
        :data:`~hoexp.recording.schema.DISPLAY_FRAME_FIELDS` (``draw_ms``, ``period_ms`` float64,
        the rest int64), in frame order; empty arrays for a run without the session display.
    """

    path: Path
    signals: dict[str, np.ndarray]
    metadata: dict[str, Any]
    events: list[dict[str, Any]]
    complete: bool
    recovered: bool
    tick_rate_hz: float | None = None
    start_time_ns: int | None = None
    notes: list[str] = field(default_factory=list)
    frames: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_ticks(self) -> int:
        """Number of ticks read."""
        return len(self.signals["k"])

    def window(self) -> dict[str, np.ndarray]:
        """Return the signals restricted to the measurement window (``in_window`` True)."""
        mask = self.signals["in_window"]
        return {name: values[mask] for name, values in self.signals.items()}


def tick_class(scan: Scan, tick_channel: Channel, notes: list[str]):
    """The message class of the ``/tick`` channel, checked; notes the tick fields its schema lacks.

    Raises
    ------
    RecordingError
        If the channel is not protobuf-encoded ``hoexp.TickSample`` with ``k``, ``t`` and ``in_window``.
    """
    schema = scan.schemas.get(tick_channel.schema_id)
    if schema is None or schema.encoding != "protobuf" or tick_channel.message_encoding != "protobuf":
        raise RecordingError(f"recording {scan.path}: the /tick channel is not protobuf-encoded")
    if schema.name != TICK_SCHEMA:
        raise RecordingError(f"recording {scan.path}: /tick carries {schema.name!r}, expected {TICK_SCHEMA!r}")
    cls = message_class(schema)
    names = [f.name for f in cls.DESCRIPTOR.fields]
    missing = [name for name in TICK_FIELDS if name not in names]
    for name in ("k", "t", "in_window"):
        if name in missing:
            raise RecordingError(f"recording {scan.path}: the /tick schema has no field {name!r}")
    if missing:
        notes.append(f"fields missing from the file's schema (filled with NaN): {missing}")
    return cls


def _decode_ticks(scan: Scan, tick_channel: Channel, notes: list[str]) -> dict[str, np.ndarray]:
    cls = tick_class(scan, tick_channel, notes)
    names = [f.name for f in cls.DESCRIPTOR.fields]
    missing = [name for name in TICK_FIELDS if name not in names]
    parse, get = cls.FromString, attrgetter(*names)
    cid = tick_channel.id
    try:
        rows = [get(parse(m.data)) for m in scan.messages if m.channel_id == cid]
    except Exception as err:  # noqa: BLE001 - protobuf DecodeError or similar
        raise RecordingError(f"recording {scan.path}: a /tick message does not decode ({err})") from None
    columns = list(zip(*rows)) if rows else [()] * len(names)
    signals: dict[str, np.ndarray] = {}
    floats = {f.name for f in cls.DESCRIPTOR.fields if f.type in (f.TYPE_DOUBLE, f.TYPE_FLOAT)}
    for name, column in zip(names, columns):
        dtype = np.int64 if name == "k" else bool if name == "in_window" else None
        signals[name] = np.array(column, dtype=np.float64 if name in floats else dtype)
    for name in missing:
        signals[name] = np.full(len(rows), np.nan)
    k = signals["k"]
    if len(k) > 1 and not np.all(k[1:] > k[:-1]):
        order = np.argsort(k, kind="stable")
        signals = {name: values[order] for name, values in signals.items()}
    ordered = {name: signals[name] for name in TICK_FIELDS}
    ordered.update((name, values) for name, values in signals.items() if name not in ordered)
    return ordered


def decode_run_info(scan: Scan) -> tuple[dict[str, Any], int | None]:
    channel = scan.channel("/run/info")
    schema = scan.schemas.get(channel.schema_id) if channel else None
    if channel is not None and schema is not None and schema.name == RUN_INFO_SCHEMA:
        for message in scan.messages:
            if message.channel_id == channel.id:
                msg = message_class(schema).FromString(message.data)
                values = {f.name: getattr(msg, f.name) for f in msg.DESCRIPTOR.fields}
                return values, message.log_time
    for record in scan.metadata:  # fall back to the metadata record
        if record.name == "hoexp.run":
            values = dict(record.metadata)
            for key in ("run_index", "seed"):
                try:
                    values[key] = int(values[key])
                except (KeyError, ValueError):
                    pass
            start = values.get("start_time_ns")
            return values, int(start) if start and start.isdigit() else None
    return {}, None


def _decode_frames(scan: Scan) -> dict[str, np.ndarray]:
    names = [name for name, _ in DISPLAY_FRAME_FIELDS]
    channel = scan.channel("/display/frame")
    schema = scan.schemas.get(channel.schema_id) if channel else None
    rows = []
    if channel is not None and schema is not None and schema.name == DISPLAY_FRAME_SCHEMA:
        cls = message_class(schema)
        known = [n for n in names if n in cls.DESCRIPTOR.fields_by_name]
        parse = cls.FromString
        for message in scan.messages:
            if message.channel_id == channel.id:
                msg = parse(message.data)
                rows.append([getattr(msg, n) if n in known else 0 for n in names])
    columns = list(zip(*rows)) if rows else [()] * len(names)
    frames = {
        n: np.array(c, dtype=np.float64 if n in ("draw_ms", "period_ms") else np.int64) for n, c in zip(names, columns)
    }
    if len(frames["frame"]) > 1:
        order = np.argsort(frames["frame"], kind="stable")
        frames = {n: v[order] for n, v in frames.items()}
    return frames


def decode_events(scan: Scan, start_ns: int) -> list[dict[str, Any]]:
    channel = scan.channel("/run/events")
    schema = scan.schemas.get(channel.schema_id) if channel else None
    if channel is None or schema is None or schema.name != LOG_SCHEMA:
        return []
    parse = message_class(schema).FromString
    events = []
    for message in scan.messages:
        if message.channel_id != channel.id:
            continue
        log = parse(message.data)
        try:
            details = json.loads(log.message) if log.message else {}
        except ValueError:
            details = {"message": log.message}
        if not isinstance(details, dict):
            details = {"message": details}
        event = dict(details)
        event.pop("kind", None)  # the writer repeats the kind in the text for rerun's sake
        event.update(
            t=(message.log_time - start_ns) / 1e9,
            kind=log.name,
            level=_LEVEL_NAMES.get(log.level, str(log.level)),
        )
        events.append(event)
    events.sort(key=lambda e: e["t"])
    return events


def read_run(path: str | os.PathLike[str]) -> Run:
    """Read one recording.

    Parameters
    ----------
    path : str or os.PathLike
        An MCAP file written by :class:`~hoexp.recording.RunWriter` (or recovered from one).

    Returns
    -------
    Run
        Signals, metadata and events. A file without a valid footer (killed writer) is read up to
        the last complete chunk and returned with ``recovered=True``.

    Raises
    ------
    RecordingError
        If the file is missing, empty, not MCAP, cut inside its header, has no ``/tick`` channel
        or holds undecodable ticks. The message names the file and the problem.
    """
    return decoded(scan_file(path), _decode)


def decoded(scan: Scan, decode):
    """``decode(scan)``, with anything but a RecordingError turned into one that names the file."""
    try:
        return decode(scan)
    except RecordingError:
        raise
    except Exception as err:  # noqa: BLE001 - a foreign or damaged schema/message; never a traceback
        raise RecordingError(
            f"recording {scan.path} holds data that does not decode ({type(err).__name__}: {err})"
        ) from None


def tick_channel_of(scan: Scan) -> Channel:
    """The ``/tick`` channel; RecordingError if the file has none."""
    tick_channel = scan.channel("/tick")
    if tick_channel is None:
        hint = "" if scan.footer else f"; {scan.problem} before any chunk was complete"
        raise RecordingError(f"recording {scan.path} has no /tick channel{hint}")
    return tick_channel


def _decode(scan: Scan) -> Run:
    notes = [] if scan.footer else [f"recovery mode: {scan.problem}"]
    tick_channel = tick_channel_of(scan)
    signals = _decode_ticks(scan, tick_channel, notes)
    metadata, info_time = decode_run_info(scan)
    tick_rate = tick_channel.metadata.get("tick_rate_hz")
    start_ns = info_time
    if start_ns is None and scan.messages:
        first_tick = next((m for m in scan.messages if m.channel_id == tick_channel.id), None)
        if first_tick is not None:
            start_ns = first_tick.log_time - round(float(signals["t"][0]) * 1e9)
    events = decode_events(scan, start_ns or 0)
    has_end = any(event["kind"] == "run_end" for event in events)
    return Run(
        path=scan.path,
        signals=signals,
        metadata=metadata,
        events=events,
        complete=scan.footer and has_end,
        recovered=not scan.footer,
        tick_rate_hz=float(tick_rate) if tick_rate else None,
        start_time_ns=start_ns,
        notes=notes,
        frames=_decode_frames(scan),
    )


def _has_footer(path: Path) -> bool:
    """Whether a file ends with the MCAP closing magic (a writer that finished)."""
    magic = MAGIC
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < 2 * len(magic):
                return False
            fh.seek(-len(magic), os.SEEK_END)
            return fh.read() == magic
    except OSError:
        return False


def expand_paths(paths: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand files and folders into a list of recordings.

    Parameters
    ----------
    paths : path or iterable of paths
        Files are taken as given; folders are searched recursively for ``*.mcap`` in sorted
        order. In a folder, an interrupted ``X.mcap`` (no MCAP footer) is skipped when
        ``X.recovered.mcap`` sits next to it (the recovered copy holds the same data, indexed);
        a complete ``X.mcap`` is always kept and a ``X.recovered.mcap`` beside it skipped, and so is
        a plot copy ``X.plot.mcap`` (``hoexp plot-mcap``) beside its ``X.mcap``. Duplicates are dropped.

    Returns
    -------
    list of Path

    Raises
    ------
    RecordingError
        If a path does not exist.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out: list[Path] = []
    for item in paths:
        item = Path(item)
        if item.is_dir():
            found = sorted(p for p in item.rglob("*.mcap") if p.is_file())
            present = set(found)
            for p in found:
                copy = p.with_name(p.stem + ".recovered.mcap")
                original = p.with_name(p.name.removesuffix(".recovered.mcap") + ".mcap")
                if copy in present and not _has_footer(p):
                    continue  # the interrupted original: its recovered copy stands for it
                if p.name.endswith(".recovered.mcap") and original in present and _has_footer(original):
                    continue  # a complete original is never hidden by a copy made of it
                if (
                    p.name.endswith(".plot.mcap")
                    and p.with_name(p.name.removesuffix(".plot.mcap") + ".mcap") in present
                ):
                    continue  # a `hoexp plot-mcap` copy beside its recording: the same run
                out.append(p)
        elif item.exists():
            out.append(item)
        else:
            raise RecordingError(f"recording path {item} does not exist")
    return list(dict.fromkeys(out))


def iter_runs(paths: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> Iterator[Run]:
    """Read recordings one by one.

    Parameters
    ----------
    paths : path or iterable of paths
        Files and folders, expanded by :func:`expand_paths`.

    Yields
    ------
    Run
        One per recording, in the order of :func:`expand_paths`.
    """
    for path in expand_paths(paths):
        yield read_run(path)
