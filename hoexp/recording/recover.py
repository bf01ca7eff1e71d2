"""Read MCAP files record by record, and rebuild valid files from those of killed writers.

A writer killed mid-run leaves a file without summary and footer, often ending inside a chunk.
Tools that seek (Foxglove, the seeking ``mcap`` reader) refuse it.

:func:`scan_file` reads any MCAP file front to back as a record stream (this is how
:func:`hoexp.recording.read_run` reads every file). It checks each chunk's CRC before using any of
its messages and stops at the first record that does not parse, keeping everything before it.

:func:`recover` writes everything a scan found to a new, indexed file with the same schemas,
channels and metadata, plus one ``recovered`` event that says where the data came from. The
source file is never modified and no file is ever overwritten.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hoexp import __version__
from hoexp.errors import RecordingError
from hoexp.recording.schema import (
    LEVELS,
    LOG_SCHEMA,
    TICK_SCHEMA,
    Log,
    event_json,
    file_descriptor_set,
    message_class,
)

__all__ = ["RecoveryReport", "Scan", "default_destination", "recover", "scan_file"]

_MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


@dataclass
class Scan:
    """Raw records of one MCAP file, as far as it could be read.

    Attributes
    ----------
    path : Path
        The file.
    header : Header
        The MCAP header record.
    schemas, channels : dict
        Schema and channel records by id.
    metadata : list of Metadata
        Metadata records in file order.
    messages : list of Message
        Every message of every complete chunk (and outside chunks), in file order.
    footer : bool
        True if the stream ended with a footer record and the closing magic.
    good_bytes : int
        Offset just past the last record that was read completely.
    size : int
        File size in bytes.
    problem : str
        Why the stream stopped early ("" if it reached the footer).
    """

    path: Path
    header: Header
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    messages: list[Message] = field(default_factory=list)
    footer: bool = False
    good_bytes: int = 0
    size: int = 0
    problem: str = ""

    def channel(self, topic: str) -> Channel | None:
        """Return the first channel with this topic, or None."""
        for channel in self.channels.values():
            if channel.topic == topic:
                return channel
        return None


def _chunk_records(chunk: Chunk, scan: Scan) -> list[Message]:
    """Check a chunk's CRC, register its schemas/channels and return its messages."""
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk is shorter than its declared size")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    view = memoryview(data)
    pos, end = 0, len(data)
    schemas: list[Schema] = []
    channels: list[Channel] = []
    messages: list[Message] = []
    unpack_head = _MSG_HEAD.unpack_from
    while pos < end:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == 0x05:  # message
            cid, seq, log_time, pub_time = unpack_head(data, body)
            messages.append(Message(cid, log_time, bytes(view[body + 22 : pos]), pub_time, seq))
        elif opcode == 0x03:  # schema and channel records: parsed by the mcap library
            schemas.append(Schema.read(ReadDataStream(BytesIO(data[body:pos]))))
        elif opcode == 0x04:
            channels.append(Channel.read(ReadDataStream(BytesIO(data[body:pos]))))
    for schema in schemas:
        scan.schemas[schema.id] = schema
    for channel in channels:
        scan.channels[channel.id] = channel
    return messages


def scan_file(path: str | os.PathLike[str]) -> Scan:
    """Read every complete record of an MCAP file front to back.

    Parameters
    ----------
    path : str or os.PathLike
        The MCAP file.

    Returns
    -------
    Scan
        The records; ``footer`` tells whether the file was read to its end.

    Raises
    ------
    RecordingError
        If the file is missing, empty, not MCAP or cut inside its header.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"recording {path} does not exist")
    if not path.is_file():
        raise RecordingError(f"recording {path} is not a file")
    size = path.stat().st_size
    if size == 0:
        raise RecordingError(f"recording {path} is empty (0 bytes): nothing reached the disk before the writer stopped")
    try:
        fh = open(path, "rb")  # noqa: SIM115  (closed by the caller's finally)
    except OSError as err:
        raise RecordingError(f"cannot open recording {path}: {err.strerror or err}") from None
    with fh:
        start = fh.read(len(_MAGIC))
        if start != _MAGIC[: len(start)]:
            raise RecordingError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
        if len(start) < len(_MAGIC):
            raise RecordingError(f"recording {path} is truncated inside the MCAP magic ({size} bytes)")
        fh.seek(0)
        records = StreamReader(fh, emit_chunks=True, record_size_limit=size).records
        try:
            header = next(records)
        except Exception:
            header = None
        if not isinstance(header, Header):
            raise RecordingError(f"recording {path} is truncated or corrupt inside the MCAP header ({size} bytes)")
        scan = Scan(path=path, header=header, size=size, good_bytes=fh.tell())
        seen_footer = False
        try:
            for record in records:
                if isinstance(record, Chunk):
                    scan.messages.extend(_chunk_records(record, scan))
                elif isinstance(record, Message):
                    scan.messages.append(record)
                elif isinstance(record, Schema):
                    scan.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    scan.channels.setdefault(record.id, record)
                elif isinstance(record, Metadata):
                    scan.metadata.append(record)
                elif isinstance(record, Footer):
                    seen_footer = True
                scan.good_bytes = fh.tell()
            scan.footer = seen_footer
        except Exception as err:  # noqa: BLE001 - any parse failure is the end of the good data
            if scan.good_bytes >= size:
                scan.problem = "the file ends after its last complete record, without a footer"
            else:
                what = str(err) or type(err).__name__
                scan.problem = f"the record stream breaks at byte {scan.good_bytes} of {size} ({what})"
    if not scan.footer and not scan.problem:
        scan.problem = "the file ends without a footer"
    return scan


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` did.

    Attributes
    ----------
    src, dst : Path
        The damaged file (left untouched) and the new file.
    messages : int
        Messages recovered (all channels, not counting the added ``recovered`` event).
    ticks : int
        ``/tick`` messages among them.
    last_t : float or None
        Run time of the last recovered tick, s (None if no tick was recovered).
    bytes_recovered, source_bytes : int
        Offset of the end of the last complete record, and the size of ``src``.
    problem : str
        Why ``src`` needed recovery (where its record stream breaks).
    """

    src: Path
    dst: Path
    messages: int
    ticks: int
    last_t: float | None
    bytes_recovered: int
    source_bytes: int
    problem: str

    def __str__(self) -> str:
        last = "no ticks" if self.last_t is None else f"last tick at t = {self.last_t:.3f} s"
        return (
            f"recovered {self.messages} messages ({self.ticks} ticks, {last}) from {self.src} "
            f"({self.bytes_recovered} of {self.source_bytes} bytes usable; {self.problem}) "
            f"into {self.dst}"
        )


def default_destination(src: str | os.PathLike[str]) -> Path:
    """Return the default output of :func:`recover`: ``<stem>.recovered.mcap`` next to ``src``."""
    src = Path(src)
    return src.with_name(f"{src.stem}.recovered.mcap")


def _last_tick(scan: Scan) -> tuple[int, float | None, int | None]:
    """Return (tick count, last tick t, start time ns) of a scan."""
    channel = scan.channel("/tick")
    if channel is None:
        hint = f"; {scan.problem} before any chunk was complete" if scan.problem else ""
        raise RecordingError(f"recording {scan.path} has no /tick channel, nothing to recover{hint}")
    schema = scan.schemas.get(channel.schema_id)
    if schema is None or schema.name != TICK_SCHEMA:
        raise RecordingError(f"recording {scan.path}: the /tick channel has no {TICK_SCHEMA} schema")
    ticks = [m for m in scan.messages if m.channel_id == channel.id]
    info = scan.channel("/run/info")
    start_ns = next((m.log_time for m in scan.messages if info is not None and m.channel_id == info.id), None)
    if not ticks:
        return 0, None, start_ns
    try:
        cls = message_class(schema)
        first, last = cls.FromString(ticks[0].data), cls.FromString(ticks[-1].data)
        float(first.t), float(last.t)
    except Exception as err:  # noqa: BLE001 - a damaged schema or message; never a traceback
        raise RecordingError(
            f"recording {scan.path}: the /tick data does not decode ({type(err).__name__}: {err})"
        ) from None
    if start_ns is None:
        start_ns = ticks[0].log_time - round(first.t * 1e9)
    return len(ticks), float(last.t), start_ns


def _write(scan: Scan, fh, report: RecoveryReport, start_ns: int | None) -> None:
    writer = Writer(fh, compression=CompressionType.LZ4)
    library = f"{scan.header.library}; recovered by hoexp/{__version__}".lstrip("; ")
    writer.start(profile=scan.header.profile, library=library)
    schema_ids = {old: writer.register_schema(s.name, s.encoding, s.data) for old, s in sorted(scan.schemas.items())}
    channel_ids = {
        old: writer.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata))
        for old, c in sorted(scan.channels.items())
    }
    for record in scan.metadata:
        writer.add_metadata(record.name, dict(record.metadata))
    last_ns = 0
    events = scan.channel("/run/events")
    n_events = 0
    for m in scan.messages:
        cid = channel_ids.get(m.channel_id)
        if cid is None:
            continue
        writer.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
        last_ns = max(last_ns, m.log_time)
        if events is not None and m.channel_id == events.id:
            n_events += 1
    if (
        events is None
        or scan.schemas.get(events.schema_id) is None
        or (scan.schemas[events.schema_id].name != LOG_SCHEMA)
    ):
        log_schema = writer.register_schema(LOG_SCHEMA, "protobuf", file_descriptor_set(Log))
        event_cid = writer.register_channel("/run/events", "protobuf", log_schema)
        n_events = 0
    else:
        event_cid = channel_ids[events.id]
    details = {
        "source": str(scan.path),
        "source_bytes": report.source_bytes,
        "bytes_recovered": report.bytes_recovered,
        "messages_recovered": report.messages,
        "ticks_recovered": report.ticks,
        "last_t": report.last_t,
        "reason": report.problem,
    }
    if start_ns is not None and report.last_t is not None:
        ns = start_ns + round(report.last_t * 1e9)
    else:
        ns = last_ns
    log = Log(level=LEVELS["WARNING"], message=event_json("recovered", details), name="recovered")
    log.timestamp.seconds, log.timestamp.nanos = divmod(ns, 1_000_000_000)
    writer.add_message(event_cid, ns, log.SerializeToString(), ns, n_events)
    writer.finish()


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str] | None = None) -> RecoveryReport:
    """Rebuild a valid, indexed MCAP file from a recording whose writer was killed.

    Parameters
    ----------
    src : str or os.PathLike
        The damaged recording (no footer, or a record stream that breaks). Not modified.
    dst : str or os.PathLike, optional
        Output file; default ``<stem>.recovered.mcap`` next to ``src``. Never overwritten.

    Returns
    -------
    RecoveryReport
        Messages and ticks recovered, last tick time, and why recovery was needed.

    Raises
    ------
    RecordingError
        If ``src`` cannot be read at all (see :func:`~hoexp.recording.read_run`), is intact
        (nothing to recover), has no ``/tick`` channel, or ``dst`` exists or cannot be written.
    """
    src = Path(src)
    dst = default_destination(src) if dst is None else Path(dst)
    scan = scan_file(src)
    if scan.footer:
        raise RecordingError(f"recording {src} is intact (it ends with a valid footer); nothing to recover")
    ticks, last_t, start_ns = _last_tick(scan)
    report = RecoveryReport(
        src=src,
        dst=dst,
        messages=len(scan.messages),
        ticks=ticks,
        last_t=last_t,
        bytes_recovered=scan.good_bytes,
        source_bytes=scan.size,
        problem=scan.problem,
    )
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
        fh = open(dst, "xb")  # noqa: SIM115  (closed below, also on error)
    except FileExistsError:
        raise RecordingError(f"cannot recover {src}: {dst} already exists and is never overwritten") from None
    except OSError as err:
        raise RecordingError(f"cannot create {dst} to recover {src}: {err.strerror or err}") from None
    try:
        with fh:
            _write(scan, fh, report, start_ns)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as err:
        dst.unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise RecordingError(f"cannot write {dst} to recover {src}: {err.strerror or err}") from None
        raise
    return report
