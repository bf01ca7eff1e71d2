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
from mcap.records import MessageIndex

from hoexp.recording.schema import TickSampleMsg
from hoexp.sim.signals import TICK_FIELDS

__all__ = ["ROW", "TickBatch", "append_records", "bulk_capable", "encode_records"]

ROW = struct.Struct("<Qqd?" + "d" * (len(TICK_FIELDS) - 3))
"""One buffered tick: log time (ns), then the :data:`TICK_FIELDS` values (k, t, in_window, 16 doubles)."""
_ROW_DTYPE = np.dtype([("ns", "<u8"), ("k", "<i8"), ("t", "<f8"), ("w", "u1"), ("v", "<f8", (len(TICK_FIELDS) - 3,))])
assert _ROW_DTYPE.itemsize == ROW.size
_N_DOUBLE = len(TICK_FIELDS) - 2  # t and the 16 after in_window
_OPCODE_MESSAGE = 0x05
_HEADER = 31  # opcode 1 + record length 8 + channel 2 + sequence 4 + log time 8 + publish time 8

# Per-row layout of the unmasked record: header, k (tag + 10 varint bytes), then the segments of
# t, in_window and fields 4..19 (tag + value), each written if present.
_DOUBLE_FIELDS = [2, *range(4, len(TICK_FIELDS) + 1)]  # field numbers of the doubles, in order
_SEGMENTS: list[tuple[int, bytes]] = []  # (field number, tag bytes) of t, in_window, 4..19
for _number in [2, 3, *range(4, len(TICK_FIELDS) + 1)]:
    _key = (_number << 3) | (0 if _number == 3 else 1)
    _SEGMENTS.append((_number, bytes([_key]) if _key < 0x80 else bytes([(_key & 0x7F) | 0x80, _key >> 7])))
_SEG_LEN = np.array([len(tag) + (1 if n == 3 else 8) for n, tag in _SEGMENTS])
_K_AT = _HEADER  # tag of k; its varint follows
_SEG_AT = _K_AT + 11
_WIDTH = _SEG_AT + int(_SEG_LEN.sum())
MAX_RECORD = _WIDTH
"""Largest Message record of one tick, bytes (every field present, a ten-byte k)."""

_TEMPLATE = np.zeros(_WIDTH, np.uint8)
_TEMPLATE[0] = _OPCODE_MESSAGE
_TEMPLATE[_K_AT] = 0x08
_VALUE_COLS: list[np.ndarray] = []  # columns of each double's 8 bytes
_at = _SEG_AT
for (_number, _tag), _length in zip(_SEGMENTS, _SEG_LEN):
    _TEMPLATE[_at : _at + len(_tag)] = list(_tag)
    if _number == 3:
        _TEMPLATE[_at + 1] = 0x01
    else:
        _VALUE_COLS.append(np.arange(_at + len(_tag), _at + len(_tag) + 8))
    _at += int(_length)
_VALUE_COLS_FLAT = np.concatenate(_VALUE_COLS)  # (17 * 8,)
_W_SEG = 1  # index of in_window among the segments
_VARINT_STEPS = (np.uint64(1) << (7 * np.arange(1, 10, dtype=np.uint64))).astype(np.uint64)
_SHIFTS = (7 * np.arange(10)).astype(np.uint64)


def encode_records(rows: np.ndarray, channel_id: int, first_sequence: int) -> tuple[bytes, np.ndarray, np.ndarray]:
    """Encode buffered ticks as consecutive MCAP ``Message`` records.

    Parameters
    ----------
    rows : numpy.ndarray
        Structured rows of :data:`ROW` (log time ns, then the tick values), N >= 1.
    channel_id : int
        MCAP channel id of ``/tick``.
    first_sequence : int
        Sequence number of the first row (the run's tick count before it); row i gets
        ``(first_sequence + i) & 0xFFFFFFFF``.

    Returns
    -------
    blob : bytes
        The N records back to back (opcode, length, channel, sequence, log time, publish time =
        log time, protobuf data).
    offsets : numpy.ndarray
        Offset of each record in ``blob``, bytes (int64).
    ends : numpy.ndarray
        Offset just after each record in ``blob``, bytes (int64).
    """
    n = len(rows)
    mat = np.empty((n, _WIDTH), np.uint8)
    mat[:] = _TEMPLATE
    mask = np.empty((n, _WIDTH), bool)
    # k: a varint of the two's complement (ten bytes when negative), left out when 0
    k = rows["k"].view(np.uint64)
    n_k = np.where(k == 0, 0, 1 + (k[:, None] >= _VARINT_STEPS).sum(axis=1))
    groups = ((k[:, None] >> _SHIFTS) & np.uint64(0x7F)).astype(np.uint8)
    groups[np.arange(10)[None, :] < (n_k - 1)[:, None]] |= 0x80
    mat[:, _K_AT + 1 : _SEG_AT] = groups
    mask[:, _K_AT] = n_k > 0
    mask[:, _K_AT + 1 : _SEG_AT] = np.arange(10)[None, :] < n_k[:, None]
    # the doubles (t, fields 4..19) and in_window
    doubles = np.empty((n, _N_DOUBLE), "<f8")
    doubles[:, 0] = rows["t"]
    doubles[:, 1:] = rows["v"]
    mat[:, _VALUE_COLS_FLAT] = doubles.view(np.uint8).reshape(n, _N_DOUBLE * 8)
    present = np.empty((n, len(_SEGMENTS)), bool)
    bits_nonzero = doubles.view(np.uint64) != 0
    present[:, 0] = bits_nonzero[:, 0]
    present[:, _W_SEG] = rows["w"] != 0
    present[:, 2:] = bits_nonzero[:, 1:]
    mask[:, _SEG_AT:] = np.repeat(present, _SEG_LEN, axis=1)
    data_len = np.where(n_k > 0, 1 + n_k, 0) + present @ _SEG_LEN
    # the record header
    mask[:, :_HEADER] = True
    header = np.empty(n, np.dtype([("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"), ("log", "<u8"), ("pub", "<u8")]))
    header["len"] = 22 + data_len
    header["cid"] = channel_id
    header["seq"] = (np.arange(n, dtype=np.uint64) + np.uint64(first_sequence)) & np.uint64(0xFFFFFFFF)
    header["log"] = rows["ns"]
    header["pub"] = rows["ns"]
    mat[:, 1:_HEADER] = header.view(np.uint8).reshape(n, _HEADER - 1)
    blob = mat[mask].tobytes()
    ends = np.cumsum(_HEADER + data_len)
    return blob, ends - (_HEADER + data_len), ends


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
    times = log_times.tolist()
    start, n = 0, len(times)
    while start < n:
        base = builder.count - int(offsets[start])  # chunk offset of blob offset 0
        over = np.flatnonzero(ends[start:] + base > chunk_size)
        stop = start + int(over[0]) + 1 if len(over) else n
        part = times[start:stop]
        first, last = min(part), max(part)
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
        if not index:
            index = builder.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
        index.records.extend(zip(part, (offsets[start:stop] + base).tolist()))
        builder.num_messages += stop - start
        builder.record_writer._buffer.write(blob[int(offsets[start]) : int(ends[stop - 1])])
        writer._Writer__maybe_finalize_chunk()
        start = stop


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

    def __init__(self, writer, channel_id: int, capacity: int = 1024, small: int = 8) -> None:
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

    def room(self) -> int:
        """Ticks that may be buffered before the next drain: the buffer's size, and few enough that
        the open chunk cannot pass the writer's ``chunk_size`` before a drain (a full chunk is
        written when it fills, as with one ``add_message`` per tick)."""
        if not self.bulk:
            return self.capacity
        builder = self.writer._Writer__chunk_builder
        return max(1, min(self.capacity, (self.writer._Writer__chunk_size - builder.count) // MAX_RECORD + 1))

    def drain(self) -> None:
        """Write every buffered tick to the writer's chunk (an ``OSError`` of a chunk write
        propagates; the buffer is empty afterwards either way)."""
        n, self.n = self.n, 0
        if n == 0:
            return
        rows = np.frombuffer(self.buffer, _ROW_DTYPE, count=n)
        if n < self.small or not self.bulk:
            _add_each(self.writer, self.channel_id, self.buffer, n, self.first_sequence)
            return
        blob, offsets, ends = encode_records(rows, self.channel_id, self.first_sequence)
        append_records(self.writer, self.channel_id, blob, offsets, ends, rows["ns"])


def _add_each(writer, channel_id: int, buffer: bytearray, n: int, first_sequence: int) -> None:
    add = writer.add_message
    for i, row in enumerate(ROW.iter_unpack(memoryview(buffer)[: n * ROW.size])):
        ns = row[0]
        data = TickSampleMsg(**dict(zip(TICK_FIELDS, row[1:]))).SerializeToString()
        add(channel_id, ns, data, ns, (first_sequence + i) & 0xFFFFFFFF)
