"""Write one run to one MCAP file, crash-safely.

A :class:`RunWriter` owns the file from the first tick to the footer. Everything it writes is
plain MCAP with protobuf schemas embedded, so any MCAP tool can read it:

========================  ====================  ==============================================
topic                     schema                content
========================  ====================  ==============================================
``/tick``                 ``hoexp.TickSample``  one message per tick
``/run/info``             ``hoexp.RunInfo``     one message, at run time 0
``/run/events``           ``foxglove.Log``      events (``run_start``, ``fault``, ``run_end``...)
========================  ====================  ==============================================

plus a metadata record ``hoexp.run`` holding the info dict with all values as strings.

Every message's log time is ``start_time_ns + round(t * 1e9)``, ``start_time_ns`` being the wall
clock (Unix epoch, ns) when the writer opened the file.

Crash safety: messages collect in an in-memory chunk (ticks are buffered and encoded into it all at
once, :mod:`hoexp.recording._tickbatch`, before any other message, flush or footer); whenever the
run time has advanced by ``flush_interval_s`` since the last flush (and after every event of level WARNING or above), the
chunk is closed, compressed and handed to the operating system. A process killed with SIGKILL
therefore loses at most the last ``flush_interval_s`` of run time; the rest can be read with
:func:`hoexp.recording.read_run` (recovery mode) or rebuilt by :func:`hoexp.recording.recover`.

Disk full: the first failed write stops the run (:meth:`RunWriter.write_tick` raises the
:class:`RecordingError` from then on) while events are still accepted; :meth:`RunWriter.close`
then seals the file (:mod:`hoexp.recording.salvage`): whole chunks kept, the events since the
last flush (``fault``, ``run_end``) appended in the room of a small reserve file.
"""

from __future__ import annotations

import json
import os
import struct
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mcap.records import Message
from mcap.writer import CompressionType, Writer

from hoexp import __version__
from hoexp.errors import RecordingError, RecordingFault
from hoexp.recording._tickbatch import ROW, TickBatch
from hoexp.recording.salvage import Reserve, SalvagingClose
from hoexp.recording.schema import (
    DISPLAY_FRAME_SCHEMA,
    LEVELS,
    LOG_SCHEMA,
    RUN_INFO_SCHEMA,
    TICK_SCHEMA,
    TICK_UNITS,
    DisplayFrameMsg,
    Log,
    RunInfo,
    TickSampleMsg,
    build_run_info,
    event_json,
    file_descriptor_set,
    metadata_str,
)
from hoexp.sim.signals import TICK_FIELDS, TickSample

__all__ = ["RunWriter"]

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


FLUSH_INTERVAL_S = 1.0
"""Default run time between two flushes, s (what a real-time run uses)."""


class RunWriter(SalvagingClose):
    """Record one run to a new MCAP file.

    Parameters
    ----------
    path : str or os.PathLike
        File to create. Parent folders are created; an existing file is never overwritten.
    info : mapping
        Run information (see :func:`hoexp.recording.schema.build_run_info`), e.g. ``plan_name``, ``subject``,
        ``condition``, ``run_id``, ``run_kind``, ``run_index``, ``seed``, ``clock``.
    tick_rate_hz : float
        Tick rate of the loop (100 Hz for experiments); stored in the ``/tick`` channel metadata
        and in the ``hoexp.run`` metadata record.
    flush_interval_s : float, optional
        Run time between two flushes of the current chunk to the operating system (default
        :data:`FLUSH_INTERVAL_S`, 1 s):
        the most a killed process can lose.
    compression : {"zstd", "lz4", "none"}, optional
        Chunk compression (default ``"lz4"``: about 10 % smaller files than none, at half the
        flush cost of zstd; both codecs ship with the ``mcap`` package).

    Raises
    ------
    RecordingError
        If the file exists, the folder cannot be created or written, or ``info`` is invalid.

    Notes
    -----
    Use it as a context manager. On a normal end the caller writes a ``run_end`` event and the
    ``with`` block closes the file; if the block raises, a ``fault`` event (level ERROR) is
    written at the last tick time before the file is closed, so the recording stays readable
    and is marked incomplete. The writer is not thread-safe: call it from one thread.

    Examples
    --------
    >>> with RunWriter(path, {"run_id": "r1"}, tick_rate_hz=100.0) as rec:  # doctest: +SKIP
    ...     rec.write_event(0.0, "run_start")
    ...     for sample in samples:
    ...         rec.write_tick(sample)
    ...     rec.write_event(samples[-1].t, "run_end", ticks=len(samples))
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        info: Mapping[str, Any],
        *,
        tick_rate_hz: float,
        flush_interval_s: float = FLUSH_INTERVAL_S,
        compression: str = "lz4",
    ) -> None:
        if not tick_rate_hz > 0:
            raise ValueError(f"tick_rate_hz must be > 0, got {tick_rate_hz!r}")
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        self.path = Path(path)
        self.tick_rate_hz = float(tick_rate_hz)
        self.flush_interval_s = float(flush_interval_s)
        self.start_time_ns = time.time_ns()
        """Wall time at open, ns since the Unix epoch: the log time of run time 0."""
        run_info = build_run_info(info, self.start_time_ns)
        self.ticks_written = 0
        self.events_written = 0
        self.flushes = 0
        self.last_t: float | None = None
        self._closed = True
        self.failure: RecordingError | None = None
        """The write error that stopped the recording (None while the disk takes everything)."""
        self.salvage = ""
        """What :meth:`close` did after a failure (a sentence; "" if none)."""
        self._good_bytes = 0
        self.ticks_kept = 0
        """Ticks in the file's whole chunks (all of them unless a write failed)."""
        self._since_flush: list[Message] = []  # events since the last good flush, kept for sealing
        self._end: dict | None = None  # details of the last run_end event written
        self._file = self._open_exclusive()
        try:
            self._reserve = Reserve(self.path)
        except RecordingError:
            self._file.close()
            self.path.unlink(missing_ok=True)
            raise
        try:
            self._writer = Writer(self._file, compression=_COMPRESSION[compression])
            self._start(info, run_info)
        except BaseException as err:
            self._file.close()
            self._reserve.release()
            self.path.unlink(missing_ok=True)  # our own, unusable file: do not block a retry
            if isinstance(err, OSError):
                raise RecordingFault(f"cannot write recording {self.path}: {err.strerror or err}") from None
            raise
        self._closed = False
        self._add = self._writer.add_message
        self._pack, self._rows = ROW.pack_into, self._ticks.buffer  # pre-bound for the hot path
        self._next_flush_t = self.flush_interval_s

    # -- opening ---------------------------------------------------------------------------
    def _open_exclusive(self):
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RecordingFault(
                f"cannot create the folder {self.path.parent} for recording {self.path}: {err.strerror or err}"
            ) from None
        try:
            return open(self.path, "xb")
        except FileExistsError:
            raise RecordingError(
                f"recording {self.path} already exists; hoexp never overwrites a recording "
                f"(choose another run id or move the old file)"
            ) from None
        except OSError as err:
            raise RecordingFault(f"cannot create recording {self.path}: {err.strerror or err}") from None

    def _start(self, info: Mapping[str, Any], run_info: dict[str, Any]) -> None:
        w = self._writer
        w.start(profile="", library=f"hoexp/{__version__}")
        tick_schema = w.register_schema(TICK_SCHEMA, "protobuf", file_descriptor_set(TickSampleMsg))
        info_schema = w.register_schema(RUN_INFO_SCHEMA, "protobuf", file_descriptor_set(RunInfo))
        log_schema = w.register_schema(LOG_SCHEMA, "protobuf", file_descriptor_set(Log))
        frame_schema = w.register_schema(DISPLAY_FRAME_SCHEMA, "protobuf", file_descriptor_set(DisplayFrameMsg))
        units = {name: TICK_UNITS.get(name, "") for name in TICK_FIELDS}
        self._tick_cid = w.register_channel(
            "/tick",
            "protobuf",
            tick_schema,
            {"tick_rate_hz": repr(self.tick_rate_hz), "units": json.dumps(units)},
        )
        self._info_cid = w.register_channel("/run/info", "protobuf", info_schema)
        self._event_cid = w.register_channel("/run/events", "protobuf", log_schema)
        self._frame_cid = w.register_channel("/display/frame", "protobuf", frame_schema)
        self._ticks = TickBatch(w, self._tick_cid)
        self.frames_written = 0
        meta = {str(key): metadata_str(value) for key, value in info.items()}
        meta.update(
            start_time_ns=str(self.start_time_ns),
            start_time_iso=run_info["start_time_iso"],
            tick_rate_hz=repr(self.tick_rate_hz),
            software_version=run_info["software_version"],
        )
        w.add_metadata("hoexp.run", meta)
        data = RunInfo(**run_info).SerializeToString()
        w.add_message(self._info_cid, self.start_time_ns, data, self.start_time_ns, 0)
        self._flush_now()

    # -- writing ---------------------------------------------------------------------------
    def write_tick(self, sample: TickSample) -> None:
        """Append one tick to the ``/tick`` channel (buffered; encoded with the ticks around it).

        Parameters
        ----------
        sample : TickSample
            The tick's values, in :data:`hoexp.sample.TICK_FIELDS` order; ``sample.t`` (s) sets
            the log time and drives the periodic flush.

        Raises
        ------
        RecordingError
            If the writer is closed or the disk write fails.
        ValueError, TypeError, OverflowError
            If a value does not fit its field (``k`` not an int64, ``t`` not finite); nothing is
            recorded for the tick.
        """
        if self.failure is not None:
            raise self.failure
        if self._closed:
            raise RecordingFault(f"recording {self.path} is closed; cannot write a tick")
        t = sample[1]
        ns = self.start_time_ns + round(t * 1e9)
        batch = self._ticks
        n = batch.n
        if n == 0:
            batch.first_sequence = self.ticks_written
        try:
            self._pack(self._rows, n * ROW.size, ns, *sample)
        except struct.error as err:  # k not an int64, log time out of range, not 19 values
            raise ValueError(f"cannot record tick {sample!r}: {err}") from None
        batch.n = n + 1
        if n + 1 >= batch.room:  # the buffer is full, or this tick may fill the chunk (1 MiB):
            self._drain()  # a failed write of it raises here, the tick not counted (as in add_message)
        self.ticks_written += 1
        self.last_t = t
        if t >= self._next_flush_t:
            self._flush_now()
            self._next_flush_t = t + self.flush_interval_s

    def _drain(self) -> None:
        try:  # a full chunk is written to the file here
            self._ticks.drain()
        except OSError as err:
            raise self._failed(err) from None

    def _add_other(self, channel_id: int, ns: int, data: bytes, sequence: int) -> None:
        """Add a message that is not a tick, after the ticks before it (OSError on a failed write)."""
        self._ticks.drain()
        self._add(channel_id, ns, data, ns, sequence)
        self._ticks.refresh()

    def write_frame(self, frame: Mapping[str, Any]) -> None:
        """Append one session-display frame report (the :data:`~hoexp.recording.schema.DISPLAY_FRAME_FIELDS`
        values) to ``/display/frame``, logged at its ``flip_ns`` (Unix ns); RecordingError if closed or failed."""
        if self.failure is not None:
            raise self.failure
        if self._closed:
            raise RecordingFault(f"recording {self.path} is closed; cannot write a display frame")
        ns = int(frame["flip_ns"])
        data = DisplayFrameMsg(**frame).SerializeToString()
        try:
            self._add_other(self._frame_cid, ns, data, self.frames_written & 0xFFFFFFFF)
        except OSError as err:
            raise self._failed(err) from None
        self.frames_written += 1

    def write_event(self, t_s: float, kind: str, *, level: str = "INFO", **details: Any) -> None:
        """Append one event to the ``/run/events`` channel as a ``foxglove.Log``.

        Parameters
        ----------
        t_s : float
            Run time of the event, s.
        kind : str
            Event kind, e.g. ``run_start``, ``run_end``, ``fault``, ``recovered``; stored as the
            log's ``name``.
        level : str, optional
            ``DEBUG``, ``INFO`` (default), ``WARNING``, ``ERROR`` or ``FATAL``. Events of level
            WARNING and above, and ``run_end``, are flushed to disk at once.
        **details
            JSON-serialisable details, stored as the JSON text of the log's ``message``
            together with ``"kind"`` (listed first, because rerun shows the message text but not
            the log's ``name``). The keys ``t`` and ``kind`` are reserved.

        Raises
        ------
        RecordingError
            If the writer is closed. After a failed disk write the event is kept for
            :meth:`close` (which seals the file with it) and nothing is raised.
        ValueError
            If ``level`` is unknown or ``details`` holds the key ``t``.
        TypeError
            If ``details`` is not JSON-serialisable.
        """
        if self._closed:
            raise RecordingFault(f"recording {self.path} is closed; cannot write event {kind!r}")
        level_number = LEVELS.get(level)
        if level_number is None:
            raise ValueError(f"event level must be one of {list(LEVELS)}, got {level!r}")
        if "t" in details:
            raise ValueError("event detail key 't' is reserved for the event time")
        try:
            text = event_json(kind, details)
        except TypeError as err:
            raise TypeError(f"details of event {kind!r} are not JSON-serialisable: {err}") from None
        if kind == "run_end":
            self._end = dict(details, t_s=t_s)
        ns = self.start_time_ns + round(t_s * 1e9)
        log = Log(level=level_number, message=text, name=str(kind))
        log.timestamp.seconds, log.timestamp.nanos = divmod(ns, 1_000_000_000)
        message = Message(self._event_cid, ns, log.SerializeToString(), ns, self.events_written)
        self._since_flush.append(message)
        self.events_written += 1
        if self.failure is not None:
            return
        try:
            self._add_other(message.channel_id, ns, message.data, message.sequence)
        except OSError as err:
            self._failed(err)  # the event is kept in _since_flush; close() seals the file with it
            return
        if level_number >= LEVELS["WARNING"] or kind == "run_end":
            try:
                self._flush_now()
            except RecordingError:
                pass  # the same: kept, sealed by close()

    def flush(self) -> None:
        """Close the current chunk and hand everything written so far to the operating system.

        Raises
        ------
        RecordingError
            If the writer is closed or the disk write fails.
        """
        if self._closed:
            raise RecordingFault(f"recording {self.path} is closed; cannot flush")
        self._flush_now()

    def _flush_now(self) -> None:
        if self.failure is not None:
            raise self.failure
        self._drain()
        try:
            self._writer.flush()
            self._file.flush()
        except OSError as err:
            raise self._failed(err) from None
        finally:
            self._ticks.refresh()
        self.flushes += 1
        self._good_bytes = self._file.tell()
        self.ticks_kept = self.ticks_written
        self._since_flush.clear()

    # -- closing: close(), closed and _failed() come from SalvagingClose (hoexp.recording.salvage)
    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and not self._closed:
            try:
                self.write_event(
                    self.last_t or 0.0,
                    "fault",
                    level="ERROR",
                    error=exc_type.__name__,
                    message=str(exc),
                )
            except (RecordingError, OSError):
                pass
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"RunWriter({str(self.path)!r}, {state}, ticks={self.ticks_written})"
