"""Ticks buffered between flushes and encoded per chunk: the fast path of :class:`RunWriter`.

:meth:`TickBatch.add` packs one tick into a preallocated row buffer (one :func:`struct.pack_into`
call, no protobuf object); :meth:`TickBatch.drain` turns every buffered tick at once into the
MCAP ``Message`` records that ``mcap.writer.Writer.add_message`` would have built from
protobuf's ``SerializeToString`` — the same bytes, log times and sequence numbers — and appends
them to the writer's open chunk with the chunk index, message index and statistics the writer
keeps (:func:`append_records`), splitting chunks where the writer would (its ``chunk_size``).

The ``hoexp.TickSample`` encoding (proto3, :mod:`hoexp.recording.schema`): field 1 ``k`` is an
``int64`` varint (tag ``0x08``; negative values take ten bytes), field 3 ``in_window`` a
``bool`` (``0x18 0x01``), fields 2 and 4..19 are ``double`` (wire type 1: the tag, one byte up
to field 15 and two from 16, then the 8 bytes little-endian). Proto3 leaves a scalar out when
it equals its default: ``k == 0``, ``in_window`` false, a double whose bits are all zero (so
``-0.0`` and NaN are written, ``0.0`` is not) — exactly what protobuf's serializer does, which
``tests/integration/test_recording_bulk.py`` checks value by value.
"""

from __future__ import annotations

import struct

import numpy as np
from google.protobuf import descriptor_pb2
from mcap.opcode import Opcode
from mcap.records import MessageIndex

from hoexp.recording.schema import TickSampleMsg, tick_field_type
from hoexp.sim.signals import TICK_FIELDS

_F = descriptor_pb2.FieldDescriptorProto

__all__ = ["ROW", "TickBatch", "append_records", "bulk_capable", "encode_records"]

ROW = struct.Struct("<Qqd?16d")
"""One buffered tick: log time (ns), then the :data:`TICK_FIELDS` values (k, t, in_window, 16 doubles)."""
if len(TICK_FIELDS) != 19 or [tick_field_type(name) for name in TICK_FIELDS] != [
    _F.TYPE_INT64,
    _F.TYPE_DOUBLE,
    _F.TYPE_BOOL,
    *[_F.TYPE_DOUBLE] * 16,
]:  # pragma: no cover  (the encoder below is written for this schema)
    raise RuntimeError("hoexp.recording._tickbatch encodes k int64, t double, in_window bool and 16 doubles")

# One tick's Message record with every field present, column by column (W bytes); the bytes of
# fields left out (proto3 defaults) are masked away. Offsets into the record:
_HEADER = 31  # opcode 1, record length 8 @1, channel 2 @9, sequence 4 @11, log time 8 @15, publish time 8 @23
_K = 31  # 0x08, then the varint of k (up to 10 bytes)
_T = 42  # 0x11, then t (8 bytes)
_W = 51  # 0x18 0x01
_A = 53  # fields 4..15: 12 x (one-byte tag, 8 bytes)
_B = _A + 12 * 9  # fields 16..19: 4 x (two-byte tag, 8 bytes)
_WIDTH = _B + 4 * 10
MAX_RECORD = _WIDTH
"""Largest Message record of one tick, bytes (every field present, a ten-byte k)."""

_TEMPLATE = np.zeros(_WIDTH, np.uint8)
_TEMPLATE[[0, _K, _T, _W, _W + 1]] = [0x05, 0x08, (2 << 3) | 1, 3 << 3, 0x01]
_TEMPLATE[_A:_B:9] = [(number << 3) | 1 for number in range(4, 16)]
_TEMPLATE[_B::10] = [((number << 3) | 1) & 0x7F | 0x80 for number in range(16, 20)]
_TEMPLATE[_B + 1 :: 10] = [((number << 3) | 1) >> 7 for number in range(16, 20)]
_VARINT_STEPS = np.uint64(1) << (7 * np.arange(1, 10, dtype=np.uint64))  # k < these: 1, 2, .. 9 bytes
_SHIFTS = 7 * np.arange(10, dtype=np.uint64)
_GROUP = np.arange(10)
_PAIR = struct.Struct("<QQ")


def _view(array: np.ndarray, offset: int, shape: tuple, strides: tuple, dtype=None) -> np.ndarray:
    """A strided view into the first ``array`` (C-contiguous) or buffer, never a copy."""
    dtype = array.dtype if dtype is None and isinstance(array, np.ndarray) else dtype
    return np.ndarray(shape, dtype, buffer=array, offset=offset, strides=strides)


def encode_records(buffer, n: int, channel_id: int, first_sequence: int) -> tuple[bytes, np.ndarray, np.ndarray]:
    """Encode buffered ticks as consecutive MCAP ``Message`` records.

    Parameters
    ----------
    buffer : bytearray
        At least ``n`` rows of :data:`ROW` (log time ns, then the tick values), n >= 1.
    n : int
        Rows to encode.
    channel_id : int
        MCAP channel id of ``/tick``.
    first_sequence : int
        Sequence number of the first row (the run's tick count before it); row i gets
        ``(first_sequence + i) & 0xFFFFFFFF``.

    Returns
    -------
    blob : bytes
        The n records back to back (opcode, length, channel, sequence, log time, publish time =
        log time, protobuf data), as ``mcap.records.Message.write`` writes them.
    offsets : numpy.ndarray
        Offset of each record in ``blob``, bytes (int64).
    ends : numpy.ndarray
        Offset just after each record in ``blob``, bytes (int64).
    """
    size, u8, u64 = ROW.size, np.uint8, np.dtype("<u8")
    ns = _view(buffer, 0, (n,), (size,), u64)
    k = _view(buffer, 8, (n,), (size,), u64)  # two's complement: a negative k is a ten-byte varint
    t_bits = _view(buffer, 16, (n,), (size,), u64)
    w = _view(buffer, 24, (n,), (size,), u8)
    v_bits = _view(buffer, 25, (n, 16), (size, 8), u64)
    mat = np.empty((n, _WIDTH), u8)
    mat[:] = _TEMPLATE
    mask = np.ones((n, _WIDTH), bool)
    # k: left out when 0
    n_k = np.where(k == 0, 0, np.searchsorted(_VARINT_STEPS, k, side="right") + 1)
    groups = ((k[:, None] >> _SHIFTS) & np.uint64(0x7F)).astype(u8)
    groups |= ((n_k - 1)[:, None] > _GROUP).view(u8) << 7  # continuation bits
    mat[:, _K + 1 : _T] = groups
    mask[:, _K] = n_k > 0
    mask[:, _K + 1 : _T] = n_k[:, None] > _GROUP
    # the doubles and in_window: the raw bytes, left out when all their bits are 0 (so -0.0 and NaN stay)
    mat[:, _T + 1 : _W] = _view(buffer, 16, (n, 8), (size, 1), u8)
    _view(mat, _A + 1, (n, 12, 8), (_WIDTH, 9, 1))[:] = _view(buffer, 25, (n, 12, 8), (size, 8, 1), u8)
    _view(mat, _B + 2, (n, 4, 8), (_WIDTH, 10, 1))[:] = _view(buffer, 25 + 96, (n, 4, 8), (size, 8, 1), u8)
    v_present = v_bits != 0
    mask[:, _T:_W] = (t_bits != 0)[:, None]
    mask[:, _W:_A] = (w != 0)[:, None]
    _view(mask, _A, (n, 12, 9), (_WIDTH, 9, 1))[:] = v_present[:, :12, None]
    _view(mask, _B, (n, 4, 10), (_WIDTH, 10, 1))[:] = v_present[:, 12:, None]
    # the record header (all present)
    length = np.count_nonzero(mask, axis=1)
    _view(mat, 1, (n,), (_WIDTH,), u64)[:] = length - 9
    _view(mat, 9, (n,), (_WIDTH,), np.dtype("<u2"))[:] = channel_id
    seq = (np.arange(first_sequence, first_sequence + n, dtype=np.uint64)) & np.uint64(0xFFFFFFFF)
    _view(mat, 11, (n,), (_WIDTH,), np.dtype("<u4"))[:] = seq
    _view(mat, 15, (n,), (_WIDTH,), u64)[:] = ns
    _view(mat, 23, (n,), (_WIDTH,), u64)[:] = ns
    blob = mat[mask].tobytes()
    ends = np.cumsum(length)
    return blob, ends - length, ends


def bulk_capable(writer) -> bool:
    """True if ``writer`` (an ``mcap.writer.Writer``) has the chunk state :func:`append_records` updates."""
    names = ("chunk_builder", "statistics", "chunk_size", "maybe_finalize_chunk")
    if not all(hasattr(writer, f"_Writer__{name}") for name in names):
        return False
    builder = writer._Writer__chunk_builder
    return builder is not None and all(
        hasattr(builder, a) for a in ("record_writer", "message_indices", "num_messages", "message_start_time")
    )


def append_records(writer, channel_id: int, blob: bytes, offsets: np.ndarray, ends: np.ndarray, log_times) -> None:
    """Append encoded Message records of one channel to ``writer``'s open chunk, in order.

    Keeps what ``Writer.add_message`` keeps per message — the statistics (message count, per-channel
    count, start and end time), the chunk's start and end time, its message index (log time,
    offset in the chunk) — and closes the chunk after the first record that takes it beyond the
    writer's ``chunk_size``, as ``add_message`` does; a closed chunk is written to the stream
    (an ``OSError`` of that write propagates).
    """
    stats = writer._Writer__statistics
    chunk_size = writer._Writer__chunk_size
    builder = writer._Writer__chunk_builder
    start, n = 0, len(log_times)
    while start < n:
        base = builder.count - int(offsets[start])  # chunk offset of blob offset 0
        over = np.flatnonzero(ends[start:] + base > chunk_size)
        stop = start + int(over[0]) + 1 if len(over) else n
        part = log_times[start:stop]
        first, last = int(part.min()), int(part.max())
        if stats.message_count == 0:
            stats.message_start_time = first
        else:
            stats.message_start_time = min(first, stats.message_start_time)
        stats.message_end_time = max(last, stats.message_end_time)
        stats.channel_message_counts[channel_id] += stop - start
        stats.message_count += stop - start
        if builder.num_messages == 0:
            builder.message_start_time = first
        else:
            builder.message_start_time = min(builder.message_start_time, first)
        builder.message_end_time = max(builder.message_end_time, last)
        index = builder.message_indices.get(channel_id)
        if type(index) is not _PackedIndex:  # new in this chunk, or made by add_message: same place in the dict
            records = index.records if index else []
            index = builder.message_indices[channel_id] = _PackedIndex(channel_id=channel_id, records=records)
        pairs = np.empty((stop - start, 2), "<u8")
        pairs[:, 0] = part
        pairs[:, 1] = offsets[start:stop] + base
        index.records.append(pairs)
        builder.num_messages += stop - start
        builder.record_writer._buffer.write(blob[int(offsets[start]) : int(ends[stop - 1])])
        writer._Writer__maybe_finalize_chunk()
        start = stop


class _PackedIndex(MessageIndex):
    """A chunk's MessageIndex whose ``records`` hold (log time, offset) pairs, as ``add_message``
    appends them, and blocks of pairs (``<u8`` arrays of shape (m, 2)) appended at once; written
    as the same bytes as ``MessageIndex.write`` (all pairs in order)."""

    def write(self, stream) -> None:
        parts, count = [], 0
        for item in self.records:
            if type(item) is tuple:
                parts.append(_PAIR.pack(*item))
                count += 1
            else:
                parts.append(item.tobytes())
                count += len(item)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(count * 16)
        stream.write(b"".join(parts))
        stream.finish_record()


class TickBatch:
    """Ticks packed since the last drain (at most ``capacity``), encoded and appended in bulk.

    Parameters
    ----------
    writer : mcap.writer.Writer
        The open writer (chunked, as :class:`RunWriter` makes it).
    channel_id : int
        Channel id of ``/tick``.
    capacity : int
        Rows in the buffer; :meth:`room` tells the caller when to drain.
    small : int
        Batches of fewer ticks are written one ``add_message`` each, protobuf-encoded (the
        vectorised encoder's fixed cost is higher there: the writer thread of a real-time run
        drains at every display frame).
    """

    def __init__(self, writer, channel_id: int, capacity: int = 1024, small: int = 14) -> None:
        self.writer = writer
        self.channel_id = channel_id
        self.capacity = capacity
        self.small = small
        self.buffer = bytearray(ROW.size * capacity)
        self.n = 0
        """Ticks buffered."""
        self.first_sequence = 0
        """Sequence number (run tick count) of the first buffered tick."""
        self.bulk = bulk_capable(writer)
        self.room = capacity
        """Ticks that may be buffered before the next drain (see :meth:`refresh`)."""
        self.refresh()

    def refresh(self) -> None:
        """Set :attr:`room` after the writer's open chunk changed: the buffer's size, and few enough
        ticks that the chunk cannot pass the writer's ``chunk_size`` before a drain (so a full chunk is
        written at the tick that fills it, as with one ``add_message`` per tick)."""
        if self.bulk:
            left = self.writer._Writer__chunk_size - self.writer._Writer__chunk_builder.count
            self.room = max(1, min(self.capacity, left // MAX_RECORD + 1))

    def drain(self) -> None:
        """Write every buffered tick to the writer's chunk (an ``OSError`` of a chunk write
        propagates; the buffer is empty afterwards either way)."""
        n, self.n = self.n, 0
        if n == 0:
            return
        try:
            if n < self.small or not self.bulk:
                _add_each(self.writer, self.channel_id, self.buffer, n, self.first_sequence)
                return
            blob, offsets, ends = encode_records(self.buffer, n, self.channel_id, self.first_sequence)
            log_times = _view(self.buffer, 0, (n,), (ROW.size,), np.dtype("<u8"))
            append_records(self.writer, self.channel_id, blob, offsets, ends, log_times)
        finally:
            self.refresh()


def _add_each(writer, channel_id: int, buffer: bytearray, n: int, first_sequence: int) -> None:
    add = writer.add_message
    for i, row in enumerate(ROW.iter_unpack(memoryview(buffer)[: n * ROW.size])):
        ns = row[0]
        data = TickSampleMsg(**dict(zip(TICK_FIELDS, row[1:]))).SerializeToString()
        add(channel_id, ns, data, ns, (first_sequence + i) & 0xFFFFFFFF)
