"""Read MCAP files record by record, bounded, whatever state their writer left them in.

A writer killed mid-run leaves a file without summary and footer, often ending inside a chunk.
Tools that seek (Foxglove, the seeking ``mcap`` reader) refuse it.

:func:`scan_file` reads any MCAP file front to back as a record stream (this is how
:func:`hoexp.recording.read_run` reads every file). It checks each chunk's declared size against
:class:`ScanLimits` and its CRC before using any of its messages, and stops at the first record
that does not parse, keeping everything before it. Message index records are skipped unparsed
(:class:`_Records`): the scan never uses them, and they cost more than the messages to parse.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Collection
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC

from hoexp.errors import RecordingError

__all__ = ["RecordingTooLarge", "Scan", "ScanLimits", "scan_file"]

MAGIC = MCAP0_MAGIC
"""The bytes an MCAP file starts and ends with (``mcap.writer.MCAP0_MAGIC``)."""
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
        Every message of every complete chunk (and outside chunks), in file order, except those
        on channels whose topic the scan was asked to drop.
    dropped : dict of int to int
        Per channel id, how many messages were dropped (not kept in `messages`).
    first_dropped : dict of int to Message
        Per channel id, the first dropped message in file order.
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
    dropped: dict[int, int] = field(default_factory=dict)
    first_dropped: dict[int, Message] = field(default_factory=dict)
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


@dataclass(frozen=True)
class ScanLimits:
    """What reading one file may cost, whatever its records claim.

    A chunk declares its uncompressed size, and compressed data can inflate 30,000-fold (a 35 kB
    file can hold a 1 GiB chunk). A hoexp writer's chunks hold about 20 kB (a second of ticks),
    and its files compress 3-6 fold; the defaults leave room for files written by other tools.

    Attributes
    ----------
    max_chunk_bytes : int
        Largest uncompressed chunk, bytes (default 64 MiB).
    max_ratio : float
        Uncompressed bytes allowed per byte of file (default 64) ...
    min_budget_bytes : int
        ... plus this many (default 16 MiB), for all chunks of the file together.
    """

    max_chunk_bytes: int = 64 * 2**20
    max_ratio: float = 64.0
    min_budget_bytes: int = 16 * 2**20

    def budget(self, file_bytes: int) -> int:
        return int(self.min_budget_bytes + self.max_ratio * file_bytes)


class RecordingTooLarge(RecordingError):
    """A file whose records would inflate beyond :class:`ScanLimits` (a damaged file or a decompression bomb)."""


def _inflate(chunk: Chunk, limit: int) -> bytes:
    """Decompress a chunk's records, never producing more than `limit` + 1 bytes."""
    if chunk.compression == "zstd":
        reader = zstandard.ZstdDecompressor().stream_reader(chunk.data, read_across_frames=True)
        return reader.read(limit + 1)
    if chunk.compression == "lz4":
        return lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
    if chunk.compression == "":
        return chunk.data
    raise ValueError(f"unsupported chunk compression {chunk.compression!r}")


def _chunk_records(
    chunk: Chunk, scan: Scan, limits: ScanLimits, budget_left: int, drop: _Drop | None = None
) -> list[Message]:
    """Check a chunk's size and CRC, register its schemas/channels and return its messages.

    With `drop`, messages on its channels are counted into ``scan.dropped`` instead (and the first
    one of each channel kept in ``scan.first_dropped``); nothing of a chunk that fails is kept."""
    limit = min(limits.max_chunk_bytes, budget_left)
    if chunk.uncompressed_size > limit:
        which = (
            f"the {limits.max_chunk_bytes / 2**20:.0f} MiB allowed per chunk"
            if limit == limits.max_chunk_bytes
            else f"what is left of the {limits.budget(scan.size) / 2**20:.0f} MiB allowed for this "
            f"{scan.size / 1e3:.1f} kB file"
        )
        raise RecordingTooLarge(
            f"recording {scan.path}: a chunk at byte {scan.good_bytes} declares {chunk.uncompressed_size / 2**20:.1f} MiB "
            f"uncompressed, more than {which}; not a hoexp recording (damaged, or a decompression bomb)"
        )
    data = _inflate(chunk, limit)
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk data does not match its declared size")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    view = memoryview(data)
    pos, end = 0, len(data)
    schemas: list[Schema] = []
    channels: list[Channel] = []
    messages: list[Message] = []
    unpack_head = _MSG_HEAD.unpack_from
    dropped: dict[int, int] = {}
    first: dict[int, Message] = {}
    drop_ids = drop.ids.copy() if drop else set()
    while pos < end:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == 0x05:  # message
            cid, seq, log_time, pub_time = unpack_head(data, body)
            if cid in drop_ids:
                count = dropped.get(cid, 0)
                dropped[cid] = count + 1
                if count or cid in scan.first_dropped:
                    continue
                first[cid] = Message(cid, log_time, bytes(view[body + 22 : pos]), pub_time, seq)
            else:
                messages.append(Message(cid, log_time, bytes(view[body + 22 : pos]), pub_time, seq))
        elif opcode == 0x03:  # schema and channel records: parsed by the mcap library
            schemas.append(Schema.read(ReadDataStream(BytesIO(data[body:pos]))))
        elif opcode == 0x04:
            channels.append(Channel.read(ReadDataStream(BytesIO(data[body:pos]))))
            if drop:
                drop.see(channels[-1], drop_ids)
    for schema in schemas:
        scan.schemas[schema.id] = schema
    for channel in channels:
        scan.channels[channel.id] = channel
    if drop:
        drop.ids = drop_ids
        for cid, count in dropped.items():
            scan.dropped[cid] = scan.dropped.get(cid, 0) + count
        for cid, message in first.items():
            scan.first_dropped.setdefault(cid, message)
    return messages


class _Drop:
    """The channel ids whose messages a scan counts instead of keeping (by topic)."""

    def __init__(self, topics: Collection[str]):
        self.topics = frozenset(topics)
        self.ids: set[int] = set()

    def see(self, channel: Channel, ids: set[int]) -> None:
        """Note a channel record: its id is dropped from now on if its topic is, else kept."""
        if channel.topic in self.topics:
            ids.add(channel.id)
        else:
            ids.discard(channel.id)


class _Records(StreamReader):
    """mcap's record stream, with message index records skipped instead of parsed.

    A message index (16 bytes per message, after every chunk) is what mcap's reader parses most
    slowly, and a scan never uses one. This reads the same bytes mcap 1.6's ``MessageIndex.read``
    reads (the channel id, the length, then 16 bytes at a time up to that length) and fails where
    it fails (``EndOfFile`` at the end of the file on an 8-byte boundary, ``struct.error`` inside
    a value), so a file is read to exactly the same point; the record returned has no entries.
    """

    def _read_record(self, opcode: int, length: int):
        if opcode != Opcode.MESSAGE_INDEX:
            return super()._read_record(opcode, length)
        stream = self._stream
        channel_id = stream.read2()
        entries_bytes = stream.read4()
        want = -(-entries_bytes // 16) * 16
        data = stream.read(want)
        if len(data) < want:
            tail = len(data) % 8
            if not tail:
                raise EndOfFile()
            struct.unpack("<Q", data[-tail:])  # raises struct.error, as the 8-byte read there would
        return MessageIndex(channel_id, [])


def scan_file(
    path: str | os.PathLike[str], limits: ScanLimits | None = None, drop_topics: Collection[str] = ()
) -> Scan:
    """Read every complete record of an MCAP file front to back.

    Parameters
    ----------
    path : str or os.PathLike
        The MCAP file.
    limits : ScanLimits, optional
        Bounds on decompressed chunk sizes (default :class:`ScanLimits()`).
    drop_topics : collection of str, optional
        Topics whose messages are only counted (``Scan.dropped``, ``Scan.first_dropped``), not
        kept: every record is still read and every chunk still checked, so the scan ends exactly
        where a full one does.

    Returns
    -------
    Scan
        The records; ``footer`` tells whether the file was read to its end.

    Raises
    ------
    RecordingError
        If the file is missing, empty, not MCAP or cut inside its header.
    RecordingTooLarge
        If its chunks would inflate beyond `limits`.
    """
    limits = limits or ScanLimits()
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
        start = fh.read(len(MAGIC))
        if start != MAGIC[: len(start)]:
            raise RecordingError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
        if len(start) < len(MAGIC):
            raise RecordingError(f"recording {path} is truncated inside the MCAP magic ({size} bytes)")
        fh.seek(0)
        records = _Records(fh, emit_chunks=True, record_size_limit=size).records
        try:
            header = next(records)
        except Exception:
            header = None
        if not isinstance(header, Header):
            raise RecordingError(f"recording {path} is truncated or corrupt inside the MCAP header ({size} bytes)")
        scan = Scan(path=path, header=header, size=size, good_bytes=fh.tell())
        seen_footer = False
        budget = limits.budget(size)
        drop = _Drop(drop_topics) if drop_topics else None
        try:
            for record in records:
                if isinstance(record, Chunk):
                    scan.messages.extend(_chunk_records(record, scan, limits, budget, drop))
                    budget -= record.uncompressed_size
                elif isinstance(record, Message):
                    cid = record.channel_id
                    if drop and cid in drop.ids:
                        scan.dropped[cid] = scan.dropped.get(cid, 0) + 1
                        scan.first_dropped.setdefault(cid, record)
                    else:
                        scan.messages.append(record)
                elif isinstance(record, Schema):
                    scan.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    if drop and record.id not in scan.channels:
                        drop.see(record, drop.ids)
                    scan.channels.setdefault(record.id, record)
                elif isinstance(record, Metadata):
                    scan.metadata.append(record)
                elif isinstance(record, Footer):
                    seen_footer = True
                scan.good_bytes = fh.tell()
            scan.footer = seen_footer
        except RecordingTooLarge:
            raise
        except Exception as err:  # noqa: BLE001 - any parse failure is the end of the good data
            if scan.good_bytes >= size:
                scan.problem = "the file ends after its last complete record, without a footer"
            else:
                what = str(err) or type(err).__name__
                scan.problem = f"the record stream breaks at byte {scan.good_bytes} of {size} ({what})"
    if not scan.footer and not scan.problem:
        scan.problem = "the file ends without a footer"
    return scan
