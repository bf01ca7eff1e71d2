"""Protobuf message types of a run recording, built at runtime.

No ``protoc`` is needed: the two hoexp messages are described with
:mod:`google.protobuf.descriptor_pb2`, added to a private descriptor pool and turned into
message classes. Events reuse Foxglove's well-known ``foxglove.Log`` schema from
:mod:`foxglove_schemas_protobuf`.

Each schema is embedded in the MCAP file as a serialized ``FileDescriptorSet`` that holds the
message's ``.proto`` file and every file it depends on (dependencies first), which is what
Foxglove, rerun and :class:`mcap_protobuf.decoder.DecoderFactory` need to decode the file
without any hoexp code.

Messages
--------
``hoexp.TickSample``
    One field per name in :data:`hoexp.sample.TICK_FIELDS`, in that order, field numbers 1..N:
    ``k`` is ``int64``, ``in_window`` is ``bool``, every other field is ``double``.
``hoexp.RunInfo``
    Who, what and how of the run (see :data:`RUN_INFO_FIELDS`).
``hoexp.DisplayFrame``
    One frame of the session display (``/display/frame``), see :data:`DISPLAY_FRAME_FIELDS`.
``foxglove.Log``
    One event: ``name`` is the event kind, ``message`` the JSON text of its details.

The module also turns run information and event details into message values
(:func:`build_run_info`, :func:`event_json`) and builds message classes back from schemas
embedded in a file (:func:`message_class`).
"""

from __future__ import annotations

import datetime as _dt
import json
import operator
from collections.abc import Mapping
from typing import Any

from foxglove_schemas_protobuf.Log_pb2 import Log
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FileDescriptor

from hoexp import __version__
from hoexp.errors import RecordingError
from hoexp.sim.signals import SIGNALS, TICK_FIELDS

__all__ = [
    "LEVELS",
    "DISPLAY_FRAME_FIELDS",
    "DISPLAY_FRAME_SCHEMA",
    "DisplayFrameMsg",
    "LOG_SCHEMA",
    "Log",
    "RUN_INFO_FIELDS",
    "RUN_INFO_SCHEMA",
    "RunInfo",
    "TICK_SCHEMA",
    "TICK_UNITS",
    "TickSampleMsg",
    "build_run_info",
    "event_json",
    "file_descriptor_set",
    "iso_utc",
    "message_class",
    "metadata_str",
    "tick_field_type",
]

TICK_SCHEMA = "hoexp.TickSample"
"""Full name of the per-tick message (schema name in the MCAP file)."""
RUN_INFO_SCHEMA = "hoexp.RunInfo"
"""Full name of the run-information message."""
DISPLAY_FRAME_SCHEMA = "hoexp.DisplayFrame"
"""Full name of the per-frame message of the session display (``/display/frame``)."""
LOG_SCHEMA = "foxglove.Log"
"""Full name of Foxglove's log message, used for events."""

_F = descriptor_pb2.FieldDescriptorProto

RUN_INFO_FIELDS: tuple[tuple[str, int], ...] = (
    ("plan_name", _F.TYPE_STRING),
    ("plan_sha256", _F.TYPE_STRING),
    ("plan_yaml", _F.TYPE_STRING),
    ("subject", _F.TYPE_STRING),
    ("condition", _F.TYPE_STRING),
    ("run_id", _F.TYPE_STRING),
    ("run_kind", _F.TYPE_STRING),
    ("run_index", _F.TYPE_INT32),
    ("seed", _F.TYPE_INT64),
    ("software_version", _F.TYPE_STRING),
    ("start_time_iso", _F.TYPE_STRING),
    ("clock", _F.TYPE_STRING),
    ("extra_json", _F.TYPE_STRING),
)
"""``hoexp.RunInfo`` fields as (name, protobuf type), field numbers 1..13 in this order."""

DISPLAY_FRAME_FIELDS: tuple[tuple[str, int], ...] = (
    ("frame", _F.TYPE_INT64),
    ("k", _F.TYPE_INT64),
    ("flip_ns", _F.TYPE_INT64),
    ("published_ns", _F.TYPE_INT64),
    ("draw_ms", _F.TYPE_DOUBLE),
    ("period_ms", _F.TYPE_DOUBLE),
    ("received_ns", _F.TYPE_INT64),
)
"""``hoexp.DisplayFrame`` fields, numbers 1..7: the display's report (``hoexp.DisplayFrame/1`` on
zenoh: frame number, tick k shown, flip wall time ns, publication wall time ns of the values shown,
draw time ms, nominal frame period ms) and the loop's receipt wall time, ns."""

TICK_UNITS: dict[str, str] = {name: sig.unit for name, sig in SIGNALS.items()}
"""Unit of each tick field (from :data:`hoexp.sim.signals.SIGNALS`); written to the ``/tick`` channel metadata."""


def tick_field_type(name: str) -> int:
    """Return the protobuf field type of a tick field.

    Parameters
    ----------
    name : str
        A name from :data:`hoexp.sample.TICK_FIELDS`.

    Returns
    -------
    int
        ``TYPE_INT64`` for ``k``, ``TYPE_BOOL`` for ``in_window``, ``TYPE_DOUBLE`` otherwise.
    """
    if name == "k":
        return _F.TYPE_INT64
    if name == "in_window":
        return _F.TYPE_BOOL
    return _F.TYPE_DOUBLE


def _file_proto(file_name: str, message: str, fields: tuple[tuple[str, int], ...]):
    fdp = descriptor_pb2.FileDescriptorProto(name=file_name, package="hoexp", syntax="proto3")
    msg = fdp.message_type.add(name=message)
    for number, (name, ftype) in enumerate(fields, start=1):
        msg.field.add(name=name, number=number, type=ftype, label=_F.LABEL_OPTIONAL)
    return fdp


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(
    _file_proto(
        "hoexp/tick_sample.proto",
        "TickSample",
        tuple((name, tick_field_type(name)) for name in TICK_FIELDS),
    )
)
_POOL.Add(_file_proto("hoexp/run_info.proto", "RunInfo", RUN_INFO_FIELDS))
_POOL.Add(_file_proto("hoexp/display_frame.proto", "DisplayFrame", DISPLAY_FRAME_FIELDS))

TickSampleMsg: Any = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(TICK_SCHEMA))
"""Message class of ``hoexp.TickSample``."""
RunInfo: Any = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(RUN_INFO_SCHEMA))
"""Message class of ``hoexp.RunInfo``."""
DisplayFrameMsg: Any = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(DISPLAY_FRAME_SCHEMA))
"""Message class of ``hoexp.DisplayFrame``."""


def _descriptor_set(file: FileDescriptor) -> bytes:
    """Serialize ``file`` and its transitive dependencies, dependencies first, each once."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(file)
    return fds.SerializeToString()


def file_descriptor_set(message_class: Any) -> bytes:
    """Return the serialized ``FileDescriptorSet`` that describes ``message_class``.

    Parameters
    ----------
    message_class : type
        A generated protobuf message class, e.g. :data:`TickSampleMsg`, :data:`RunInfo` or
        :class:`Log`.

    Returns
    -------
    bytes
        The descriptor set (message file plus all dependencies, e.g.
        ``google/protobuf/timestamp.proto`` for ``foxglove.Log``), ready to be the data of an MCAP
        schema record with encoding ``protobuf``.
    """
    return _descriptor_set(message_class.DESCRIPTOR.file)


def message_class(schema: Any) -> Any:
    """Build the protobuf message class of an embedded ``protobuf`` schema.

    Parameters
    ----------
    schema : mcap.records.Schema
        A schema record whose data is a serialized ``FileDescriptorSet``.

    Returns
    -------
    type
        The message class named ``schema.name``, from a private descriptor pool.
    """
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    pending = {fd.name: fd for fd in fds.file}

    def add(fd: descriptor_pb2.FileDescriptorProto) -> None:
        for dep in fd.dependency:
            if dep in pending:
                add(pending.pop(dep))
        pool.Add(fd)

    while pending:
        add(pending.popitem()[1])
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


# -- values of the messages ------------------------------------------------------------------
LEVELS: dict[str, int] = {name: number for name, number in Log.Level.items()}
"""``foxglove.Log`` level names and numbers (UNKNOWN, DEBUG, INFO, WARNING, ERROR, FATAL)."""

_INT_RANGES = {"run_index": 2**31, "seed": 2**63}  # int32, int64
_RUN_INFO_NAMES = tuple(name for name, _ in RUN_INFO_FIELDS)


def _as_int(key: str, value: Any) -> int:
    try:
        if isinstance(value, bool):
            raise TypeError
        number = int(value) if isinstance(value, str) else operator.index(value)
    except (TypeError, ValueError):
        raise RecordingError(f"run info {key} must be an integer, got {value!r}") from None
    limit = _INT_RANGES[key]
    if not -limit <= number < limit:
        raise RecordingError(f"run info {key} = {number} is out of range (-{limit} .. {limit - 1})")
    return number


def iso_utc(time_ns: int) -> str:
    """Format a Unix time in ns as an ISO 8601 UTC string with microseconds.

    Parameters
    ----------
    time_ns : int
        Nanoseconds since the Unix epoch.

    Returns
    -------
    str
        For example ``"2025-01-31T12:00:00.123456+00:00"``.
    """
    seconds, rest = divmod(time_ns, 1_000_000_000)
    stamp = _dt.datetime.fromtimestamp(seconds, tz=_dt.UTC)
    return stamp.replace(microsecond=rest // 1000).isoformat()


def metadata_str(value: Any) -> str:
    """Format a value for an MCAP metadata record: str as is, numbers by ``str``, else JSON."""
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    return json.dumps(value, default=str)


def event_json(kind: str, details: Mapping[str, Any]) -> str:
    """JSON text of an event: ``kind`` first (rerun shows only this text), then sorted details."""
    body = json.dumps(dict(details), sort_keys=True)
    head = json.dumps({"kind": str(kind)})
    return head[:-1] + (", " + body[1:] if len(body) > 2 else "}")


def build_run_info(info: Mapping[str, Any], start_time_ns: int) -> dict[str, Any]:
    """Turn a caller's info dict into the values of a ``hoexp.RunInfo`` message.

    Parameters
    ----------
    info : mapping
        Run information. Keys named like a ``RunInfo`` field fill that field (``run_index``
        must fit int32 and ``seed`` int64, given as integers or integer strings; ``None`` gives
        ``""`` for string fields); ``extra_json`` may be a JSON object text or a dict; every
        other key is added to ``extra_json`` (values that are not JSON types as their str).
    start_time_ns : int
        Wall time of the start of the run, ns since the Unix epoch; sets ``start_time_iso``
        (a value in ``info`` is ignored).

    Returns
    -------
    dict
        Keyword arguments for :data:`hoexp.recording.schema.RunInfo`.

    Raises
    ------
    RecordingError
        If ``run_index``/``seed`` is not an integer in range or ``extra_json`` is not a JSON
        object.
    """
    values: dict[str, Any] = {"software_version": __version__}
    extra: dict[str, Any] = {}
    raw_extra = info.get("extra_json")
    if isinstance(raw_extra, str) and raw_extra.strip():
        try:
            extra = json.loads(raw_extra)
        except ValueError as err:
            raise RecordingError(f"run info extra_json is not valid JSON: {err}") from None
        if not isinstance(extra, dict):
            raise RecordingError(f"run info extra_json must be a JSON object, got {raw_extra!r}")
    elif isinstance(raw_extra, Mapping):
        extra = dict(raw_extra)
    for key, value in info.items():
        if key in ("extra_json", "start_time_iso"):
            continue
        if key in _INT_RANGES:
            values[key] = _as_int(key, value)
        elif key in _RUN_INFO_NAMES:
            values[key] = "" if value is None else str(value)
        else:
            extra[str(key)] = value
    try:  # other objects (paths, enums) are written as their str
        values["extra_json"] = json.dumps(extra, sort_keys=True, default=str) if extra else ""
    except (TypeError, ValueError) as err:
        raise RecordingError(f"run info values cannot be written as JSON: {err}") from None
    values["start_time_iso"] = iso_utc(start_time_ns)
    return values
