"""The chunk-at-once tick encoding (hoexp.recording._tickbatch) writes what one add_message per tick wrote.

The reference is the writer's former per-message path, ``PerMessageWriter`` of
``benchmarks/bench_recorder.py`` (which times the two writers): protobuf's own ``SerializeToString``
of every tick, handed to the mcap package's ``Writer.add_message``. Both writers get the same wall
clock, so their files must be equal byte for byte (records, chunk and message indexes, statistics,
summary), and equal on disk after every single call (crash safety).
"""

from __future__ import annotations

import errno
import io
import math
import struct
import sys

import numpy as np
import pytest
from conftest import ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.data_stream import RecordBuilder
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Message
from mcap.writer import CompressionType, Writer

import hoexp.recording._tickbatch as _tickbatch
import hoexp.recording.writer as writer_module
from hoexp.errors import RecordingError
from hoexp.recording import RunWriter, read_run
from hoexp.recording._tickbatch import ROW, append_records
from hoexp.recording._tickbatch import encode_records as encode
from hoexp.recording.schema import TickSampleMsg
from hoexp.recording.threaded import ThreadedWriter
from hoexp.sim.signals import TICK_FIELDS, TickSample

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_recorder import PerMessageWriter  # noqa: E402

INFO = {"plan_name": "bulk", "subject": "s01", "condition": "C1", "run_id": "run-01", "seed": 3}
START_NS = 1_767_000_000_123_456_789
NAN_PAYLOADS = [struct.unpack("<d", raw)[0] for raw in (b"\x01\x00\x00\x00\x00\x00\xf8\xff", b"\x00" * 6 + b"\xf0\x7f")]
SPECIAL = [0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 5e-324, -1.7976931348623157e308, *NAN_PAYLOADS]


@pytest.fixture(autouse=True)
def fixed_clock(monkeypatch):
    monkeypatch.setattr(writer_module.time, "time_ns", lambda: START_NS)


def samples(n: int, seed: int = 0) -> list[TickSample]:
    """Realistic-looking ticks with zeros, -0.0, NaN (with payloads), inf, huge and tiny values mixed in."""
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((n, len(TICK_FIELDS) - 3)) * 10.0
    values[rng.random(values.shape) < 0.1] = 0.0
    picks = rng.random(values.shape) < 0.02
    values[picks] = rng.choice(np.array(SPECIAL), int(picks.sum()))
    out = [TickSample(k, k / 100.0, 300 <= k < n - 100, *map(float, values[k])) for k in range(n)]
    for i, v in enumerate(SPECIAL):  # the bit patterns exactly (numpy may quieten a NaN payload)
        out[(i * 37) % n] = out[(i * 37) % n]._replace(f_t=v, tick_compute=v)
    return out


def record(cls, path, ticks, *, flush_interval_s=1.0, compression="lz4", chunk_size=None, threaded=False, bulk=True):
    """Record ``ticks`` with events and display frames between them; return the file's size after each call."""
    rec = cls(path, INFO, tick_rate_hz=100.0, flush_interval_s=flush_interval_s, compression=compression)
    if chunk_size is not None:
        rec._writer._Writer__chunk_size = chunk_size
        if hasattr(rec, "_ticks"):
            rec._ticks.refresh()
    if not bulk:  # as if the mcap writer's chunk state had changed: every tick through add_message
        rec._ticks.bulk = False
    out = ThreadedWriter(rec) if threaded else rec
    sizes = []
    out.write_event(0.0, "run_start", planned_ticks=len(ticks))
    for i, sample in enumerate(ticks):
        out.write_tick(sample)
        if i % 7 == 3 if i < 300 else i % 131 == 5:  # display frames: often, then seldom
            out.write_frame(
                {"frame": i, "k": i, "flip_ns": START_NS + i * 10**7 + 5, "published_ns": 1, "draw_ms": 0.5}
            )
        if i % 250 == 17:
            out.write_event(sample.t, "note", i=i)
        if i % 900 == 450:
            out.write_event(sample.t - 0.5, "fault", level="WARNING", i=i)  # flushed at once, earlier log time
        if not threaded:
            sizes.append(rec._file.tell())
    out.write_event(ticks[-1].t, "run_end", ticks=len(ticks))
    out.close()
    return sizes


@pytest.mark.parametrize(
    ("flush_interval_s", "compression", "chunk_size", "threaded"),
    [
        (1.0, "lz4", None, False),  # the experiment's settings
        (0.37, "zstd", None, False),
        (1e9, "none", None, False),  # no periodic flush: one 1 MiB chunk written while ticks come in
        (1e9, "lz4", 6000, False),  # a chunk every ~35 ticks
        (2.0, "lz4", 20_000, True),  # the real-time loop's writer thread
    ],
)
def test_file_equals_the_per_message_path_byte_for_byte(
    tmp_path, monkeypatch, flush_interval_s, compression, chunk_size, threaded
):
    batches = []  # the sizes of the batches encoded at once (smaller ones go one add_message each)
    monkeypatch.setattr(_tickbatch, "encode_records", lambda buf, n, *a: batches.append(n) or encode(buf, n, *a))
    ticks = samples(11_000 if flush_interval_s > 1e3 else 2_345)
    kwargs = dict(flush_interval_s=flush_interval_s, compression=compression, chunk_size=chunk_size, threaded=threaded)
    new_sizes = record(RunWriter, tmp_path / "new.mcap", ticks, **kwargs)
    old_sizes = record(PerMessageWriter, tmp_path / "old.mcap", ticks, **kwargs)
    if not threaded:  # what is handed to the operating system, after every tick
        assert new_sizes == old_sizes
    assert sum(batches) > len(ticks) * 0.8 and max(batches) >= 12
    new, old = (tmp_path / "new.mcap").read_bytes(), (tmp_path / "old.mcap").read_bytes()
    assert len(new) == len(old) and new == old

    # and what the mcap package's readers make of it (with the summary, and streaming without it)
    with open(tmp_path / "new.mcap", "rb") as fh:
        reader = SeekingReader(fh)
        stats = reader.get_summary().statistics
        tick_cid = next(c.id for c in reader.get_summary().channels.values() if c.topic == "/tick")
        assert stats.channel_message_counts[tick_cid] == len(ticks)
        messages = [(ch.topic, m) for _, ch, m in reader.iter_messages(log_time_order=False)]
        fh.seek(0)
        streamed = [(ch.topic, m) for _, ch, m in NonSeekingReader(fh).iter_messages()]

    def key(message):
        return message.log_time, message.channel_id, message.sequence

    assert sorted((m for _, m in streamed), key=key) == sorted((m for _, m in messages), key=key)
    tick_messages = [m for topic, m in streamed if topic == "/tick"]  # in file order
    assert [m.sequence for m in tick_messages] == list(range(len(ticks)))
    assert [m.log_time for m in tick_messages] == [START_NS + round(s.t * 1e9) for s in ticks]
    assert [m.publish_time for m in tick_messages] == [m.log_time for m in tick_messages]
    for message, sample in zip(tick_messages, ticks):
        assert message.data == TickSampleMsg(**dict(zip(TICK_FIELDS, sample))).SerializeToString()
    run = read_run(tmp_path / "new.mcap")
    assert run.complete and run.n_ticks == len(ticks)
    assert np.array_equal(run.signals["k"], np.arange(len(ticks)))


def test_without_the_bulk_path_every_tick_goes_through_add_message(tmp_path):
    ticks = samples(1_234)
    record(RunWriter, tmp_path / "new.mcap", ticks, bulk=False)
    record(PerMessageWriter, tmp_path / "old.mcap", ticks)
    assert (tmp_path / "new.mcap").read_bytes() == (tmp_path / "old.mcap").read_bytes()


def test_a_killed_writer_left_what_the_per_message_path_left(tmp_path):
    """Crash model: the bytes on disk while both writers are still open are the same."""
    ticks = samples(777)
    writers = [
        cls(tmp_path / f"{cls.__name__}.mcap", INFO, tick_rate_hz=100.0) for cls in (RunWriter, PerMessageWriter)
    ]
    for i, sample in enumerate(ticks):
        for rec in writers:
            rec.write_tick(sample)
        if i in (99, 100, 101, 350, 776):
            on_disk = [rec.path.read_bytes() for rec in writers]
            assert on_disk[0] == on_disk[1]
    run = read_run(writers[0].path)
    assert run.recovered and run.n_ticks == 701  # t = 0 .. 7.00 s flushed, 7.01 .. 7.76 s still in memory
    assert [rec.ticks_kept for rec in writers] == [701, 701] and writers[0].ticks_written == 777
    for rec in writers:
        rec.close()


int64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)
double = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL))
row = st.tuples(
    st.integers(min_value=0, max_value=2**64 - 1),  # log time, ns
    st.one_of(st.sampled_from([0, 1, 127, 128, 2**14 - 1, 2**14, 2**63 - 1, -1, -(2**63)]), int64),
    double,
    st.booleans(),
    st.lists(double, min_size=len(TICK_FIELDS) - 3, max_size=len(TICK_FIELDS) - 3),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rows=st.lists(row, min_size=1, max_size=40), channel_id=st.integers(1, 65535), first=st.integers(0, 2**40))
def test_encoded_records_equal_protobuf_and_mcap_records(rows, channel_id, first):
    buffer = bytearray(ROW.size * len(rows))
    reference = RecordBuilder()
    for i, (ns, k, t, in_window, rest) in enumerate(rows):
        ROW.pack_into(buffer, i * ROW.size, ns, k, t, in_window, *rest)
        data = TickSampleMsg(**dict(zip(TICK_FIELDS, (k, t, in_window, *rest)))).SerializeToString()
        Message(channel_id, ns, data, ns, (first + i) & 0xFFFFFFFF).write(reference)
    expected = reference.end()
    blob, offsets, ends = encode(buffer, len(rows), channel_id, first)
    assert blob == expected
    assert offsets[0] == 0 and ends[-1] == len(blob) and np.array_equal(offsets[1:], ends[:-1])


@pytest.mark.parametrize("chunk_size", [600, 5000, 1024 * 1024])
def test_records_appended_at_once_split_chunks_where_add_message_does(chunk_size):
    """append_records on its own: one batch longer than many chunks, after other messages."""
    ticks = samples(1_000)
    buffer = bytearray(ROW.size * len(ticks))
    for i, sample in enumerate(ticks):
        ROW.pack_into(buffer, i * ROW.size, START_NS + i * 10**7, *sample)
    outputs = []
    for bulk in (True, False):
        out = io.BytesIO()
        writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.NONE)
        writer.start()
        schema = writer.register_schema("hoexp.TickSample", "protobuf", b"")
        events, ticks_cid = (writer.register_channel(topic, "protobuf", schema) for topic in ("/e", "/tick"))
        writer.add_message(events, START_NS + 5, b"event", START_NS + 5, 0)
        if bulk:
            blob, offsets, ends = encode(buffer, len(ticks), ticks_cid, 7)
            log_times = np.array([START_NS + i * 10**7 for i in range(len(ticks))], np.uint64)
            append_records(writer, ticks_cid, blob, offsets, ends, log_times)
        else:
            for i, sample in enumerate(ticks):
                data = TickSampleMsg(**dict(zip(TICK_FIELDS, sample))).SerializeToString()
                writer.add_message(ticks_cid, START_NS + i * 10**7, data, START_NS + i * 10**7, 7 + i)
        writer.add_message(events, START_NS + 3, b"late", START_NS + 3, 1)
        writer.finish()
        outputs.append(out.getvalue())
    assert outputs[0] == outputs[1]


def test_values_the_schema_cannot_hold_are_refused_at_the_tick(tmp_path):
    with RunWriter(tmp_path / "bad.mcap", INFO, tick_rate_hz=100.0) as rec:
        good = samples(3)
        rec.write_tick(good[0])
        for bad in (good[1]._replace(k=2**63), good[1]._replace(k=1.5), good[1]._replace(t=math.nan)):
            with pytest.raises((ValueError, TypeError, OverflowError)):
                rec.write_tick(bad)
        rec.write_tick(good[1])
        assert rec.ticks_written == 2
    run = read_run(tmp_path / "bad.mcap")
    assert run.n_ticks == 2 and list(run.signals["k"]) == [0, 1]


class FullDisk:
    """The recording's file on a disk that takes ``limit`` bytes: a write beyond raises ENOSPC."""

    def __init__(self, fh, limit: int):
        self.fh, self.limit, self.taken = fh, limit, 0

    def write(self, data) -> int:
        if self.taken + len(data) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.taken += len(data)
        return self.fh.write(data)

    def __getattr__(self, name):
        return getattr(self.fh, name)


def run_on_full_disk(cls, folder, ticks, chunk_size):
    """A run as execute_run drives it: ticks until the writer fails, then fault, run_end, close."""
    rec = cls(folder / "run.mcap", INFO, tick_rate_hz=100.0)
    if chunk_size is not None:
        rec._writer._Writer__chunk_size = chunk_size
        if hasattr(rec, "_ticks"):
            rec._ticks.refresh()
    rec.write_event(0.0, "run_start")
    raised_at = None
    for i, sample in enumerate(ticks):
        try:
            rec.write_tick(sample)
        except RecordingError:
            raised_at = i
            break
        if i % 250 == 17:
            rec.write_event(sample.t, "note", i=i)
    rec.write_event(ticks[-1].t, "fault", level="ERROR", reason="disk")
    rec.write_event(ticks[-1].t, "run_end", status="invalid")
    rec.close()
    failure = str(rec.failure).replace(str(folder), "FOLDER")
    return raised_at, rec.ticks_written, rec.ticks_kept, failure, rec.salvage, (folder / "run.mcap").read_bytes()


@pytest.mark.parametrize("chunk_size", [None, 6000])
@pytest.mark.parametrize("fraction", [0.2, 0.55, 0.9, 0.9995])
def test_a_full_disk_leaves_what_the_per_message_path_left(tmp_path, monkeypatch, chunk_size, fraction):
    ticks = samples(2_345)
    folder = tmp_path / "disk"  # the same path for all (the failure's text names it)
    folder.mkdir()
    assert run_on_full_disk(PerMessageWriter, folder, ticks, chunk_size)[3] == "None"
    limit = int((folder / "run.mcap").stat().st_size * fraction)
    (folder / "run.mcap").unlink()
    opened = RunWriter._open_exclusive
    monkeypatch.setattr(RunWriter, "_open_exclusive", lambda self: FullDisk(opened(self), limit))
    old = run_on_full_disk(PerMessageWriter, folder, ticks, chunk_size)
    (folder / "run.mcap").unlink()
    new = run_on_full_disk(RunWriter, folder, ticks, chunk_size)
    assert new[:5] == old[:5] and new[5] == old[5]
    assert old[3] != "None" and (old[0] is not None or fraction > 0.99)  # the disk filled (the last: at the end)
    run = read_run(folder / "run.mcap")
    assert run.n_ticks == new[2] and [e["kind"] for e in run.events][-2:] == ["fault", "run_end"]
