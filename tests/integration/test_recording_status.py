"""read_status against read_run on real files: good, killed, truncated, sealed, damaged and foreign.

read_status must give every field read_run gives (without the ticks), and raise the same
RecordingError where read_run raises; the scan that skips message index records must stop where
mcap's own record reader stops.
"""

from __future__ import annotations

import dataclasses
import os
import struct

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from hoexp.errors import RecordingError
from hoexp.recording import RunWriter, read_run
from hoexp.recording import scan as scan_module
from hoexp.recording.salvage import seal
from hoexp.recording.scan import scan_file
from hoexp.recording.schema import Log, TickSampleMsg, file_descriptor_set
from hoexp.recording.status import read_status
from hoexp.sim.signals import TICK_FIELDS, TickSample

INFO = {
    "plan_name": "yaw-tracking",
    "plan_sha256": "cd" * 32,
    "plan_yaml": "name: yaw-tracking\n",
    "subject": "s01",
    "condition": "C3",
    "run_id": "measurement-02",
    "run_kind": "measurement",
    "run_index": 2,
    "seed": 12345,
    "clock": "fast",
}


def samples(n: int, seed: int = 0) -> list[TickSample]:
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((n, len(TICK_FIELDS) - 3))
    values[::17] = 0.0  # proto3 leaves these out: records of different lengths
    return [TickSample(k, k / 100.0, k >= 300, *map(float, values[k])) for k in range(n)]


def frame(i: int) -> dict:
    ns = 1_700_000_000_000_000_000 + i * 16_666_667
    return dict(frame=i, k=i, flip_ns=ns, published_ns=ns - 5, draw_ms=1.5, period_ms=16.7, received_ns=ns + 3)


def write(path, n: int = 1200, end: bool = True, frames: int = 20) -> RunWriter:
    rec = RunWriter(path, INFO, tick_rate_hz=100.0, flush_interval_s=1.0)
    rec.write_event(0.0, "run_start", planned_ticks=n)
    for i, sample in enumerate(samples(n)):
        rec.write_tick(sample)
        if i < frames:
            rec.write_frame(frame(i))
        if i == n // 2:
            rec.write_event(sample.t, "fault", level="WARNING", source="stick")
    if end:
        rec.write_event(n / 100.0, "run_end", status="completed", ticks=n, rms_e_deg=0.5, quality={"verdict": "ok"})
        rec.close()
    return rec


def outcome(read, path):
    try:
        return read(path)
    except RecordingError as err:
        return f"RecordingError: {err}"


def assert_agree(path) -> object:
    """read_status(path) equals read_run(path) field by field, or both raise the same RecordingError."""
    status, run = outcome(read_status, path), outcome(read_run, path)
    if isinstance(run, str) or isinstance(status, str):
        assert status == run
        return run
    for f in dataclasses.fields(status):
        assert getattr(status, f.name) == getattr(run, f.name), f.name
    assert status.end_event == run.end_event and status.quality == run.quality
    return run


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("status") / "measurement-02.mcap"
    write(path)
    return path


def test_complete_run(good):
    run = assert_agree(good)
    assert run.complete and not run.recovered and run.n_ticks == 1200 and run.end_event["status"] == "completed"
    assert run.quality == "ok" and read_status(good).metadata["run_id"] == "measurement-02"


def test_killed_writers(tmp_path):
    """In-process crash model: the file as it is on disk while the writer is still open."""
    path = tmp_path / "killed.mcap"
    rec = RunWriter(path, INFO, tick_rate_hz=100.0, flush_interval_s=1.0)
    early = assert_agree(path)  # killed before the first tick
    assert early.recovered and early.n_ticks == 0
    rec.write_event(0.0, "run_start")
    for sample in samples(351):
        rec.write_tick(sample)
    run = assert_agree(path)
    assert run.recovered and not run.complete and run.n_ticks == 301
    rec.write_event(3.51, "run_end", status="completed", ticks=351)
    rec.flush()
    run = assert_agree(path)  # a run_end on disk, but no footer: not complete
    assert run.recovered and not run.complete and run.end_event is not None
    rec.close()


def test_every_truncation(good, tmp_path):
    data = good.read_bytes()
    cuts = sorted({*range(0, 600, 5), *np.linspace(600, len(data) - 1, 300).astype(int).tolist()})
    kinds = set()
    for cut in cuts:
        path = tmp_path / "cut.mcap"
        path.write_bytes(data[:cut])
        result = assert_agree(path)
        kinds.add("error" if isinstance(result, str) else "recovered" if result.recovered else "complete")
    assert kinds == {"error", "recovered"}


def test_flipped_bits(good, tmp_path):
    data = good.read_bytes()
    rng = np.random.default_rng(5)
    for i in range(80):
        damaged = bytearray(data)
        for pos in rng.integers(0, len(data), size=1 + i % 4):
            damaged[pos] ^= 1 << int(rng.integers(0, 8))
        path = tmp_path / f"flip-{i}.mcap"
        path.write_bytes(bytes(damaged))
        assert_agree(path)


def test_sealed_after_a_full_disk(tmp_path):
    """What the writer leaves when the disk fills (salvage.seal): whole chunks, then the events since
    the last flush as messages outside chunks, a footer without summary."""
    path = tmp_path / "sealed.mcap"
    write(path, n=640, end=False)  # the writer stays open: the file ends at its last flush
    good_bytes = scan_file(path).good_bytes
    before = read_run(path)
    ns = before.start_time_ns + 6_400_000_000
    events = [
        ("fault", Log.Level.Value("ERROR"), '{"error": "OSError", "message": "No space left on device"}'),
        ("run_end", Log.Level.Value("INFO"), '{"status": "invalid", "reason": "No space left on device"}'),
    ]
    tail = [
        Message(3, ns + i, Log(name=kind, level=level, message=text).SerializeToString(), ns + i, 50 + i)
        for i, (kind, level, text) in enumerate(events)
    ]
    channel_ids = {c.topic: c.id for c in scan_file(path).channels.values()}
    assert channel_ids["/run/events"] == 3
    tick = TickSampleMsg(k=9999, t=99.99).SerializeToString()  # and a tick outside chunks
    tail.append(Message(channel_ids["/tick"], ns + 5, tick, ns + 5, 9999))
    seal(path, good_bytes, tail)
    run = assert_agree(path)
    assert run.complete and not run.recovered and run.end_event["status"] == "invalid"
    assert run.n_ticks == before.n_ticks + 1 and before.n_ticks < 640


def _foreign(path, tick_schema="hoexp.TickSample", encoding="protobuf", fields=TICK_FIELDS, events=True, info=False):
    fdp = descriptor_pb2.FileDescriptorProto(name="foreign.proto", package="hoexp", syntax="proto3")
    msg = fdp.message_type.add(name=tick_schema.split(".")[-1])
    for number, name in enumerate(fields, start=1):
        ftype = 3 if name == "k" else 8 if name == "in_window" else 1
        msg.field.add(name=name, number=number, type=ftype, label=1)
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=200)
        writer.start()
        sid = writer.register_schema(
            tick_schema, "protobuf", descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()
        )
        cid = writer.register_channel("/tick", encoding, sid, {"tick_rate_hz": "100"})
        if events:
            log_sid = writer.register_schema("foxglove.Log", "protobuf", file_descriptor_set(Log))
            eid = writer.register_channel("/run/events", "protobuf", log_sid)
        if info:
            writer.add_metadata("hoexp.run", {"run_id": "x", "seed": "7", "start_time_ns": str(10**9 - 10**7)})
        for k in (3, 0, 1, 2, 4):  # out of order: read_run sorts by k
            data = TickSampleMsg(k=k, t=k / 100 + 0.01, x=1.5).SerializeToString()
            writer.add_message(cid, 10**9 + k * 10**7, data, 0)
        if events:
            end = Log(name="run_end", message='{"status": "completed"}').SerializeToString()
            writer.add_message(eid, 10**9 + 5 * 10**7, end, 0)
        writer.finish()


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"info": True},
        {"events": False},
        {"fields": [n for n in TICK_FIELDS if n != "tick_compute"]},
        {"fields": [n for n in TICK_FIELDS if n != "in_window"]},
        {"tick_schema": "other.Sample"},
        {"encoding": "json"},
    ],
    ids=["no-run-info", "metadata-record", "no-events", "older-schema", "no-in_window", "foreign-schema", "json"],
)
def test_foreign_files(tmp_path, options):
    path = tmp_path / "foreign.mcap"
    _foreign(path, **options)
    run = assert_agree(path)
    if not options or "info" in options:
        assert run.complete and run.events[-1]["kind"] == "run_end"


def test_files_without_ticks_or_not_mcap(good, tmp_path):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.finish()
    assert "no /tick channel" in assert_agree(path)
    path.write_bytes(good.read_bytes()[:80])
    assert "no /tick channel; the record stream breaks" in assert_agree(path)
    for content in (b"", b"\x89MCA", b"\x89MCAP0\r\n\x01\x10\x00", os.urandom(3000)):
        path.write_bytes(content)
        assert assert_agree(path).startswith("RecordingError")
    assert "does not exist" in assert_agree(tmp_path / "nope.mcap")
    assert "not a file" in assert_agree(tmp_path)


def _scan_fields(path):
    try:
        s = scan_file(path)
    except RecordingError as err:
        return str(err)
    return (s.footer, s.good_bytes, s.problem, len(s.messages), sorted(s.channels), sorted(s.schemas), len(s.metadata))


def test_skipping_message_indexes_stops_where_mcap_stops(good, tmp_path, monkeypatch):
    """Cut inside every part of the file, and with message index lengths that are not multiples of 16."""
    data = good.read_bytes()
    cuts = sorted({*range(0, len(data), max(1, len(data) // 400)), *range(len(data) - 200, len(data) + 1)})
    files = []
    for cut in cuts:
        files.append(tmp_path / f"cut-{cut}.mcap")
        files[-1].write_bytes(data[:cut])
    pos = 8  # the first message index record: walk the records from the header on
    while data[pos] != 0x07:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    odd = bytearray(data)  # ... made to claim 8 bytes of entries more than it has
    (entries,) = struct.unpack_from("<I", data, pos + 11)
    odd[pos + 11 : pos + 15] = struct.pack("<I", entries + 8)
    files.append(tmp_path / "odd.mcap")
    files[-1].write_bytes(bytes(odd))
    fast = [_scan_fields(p) for p in files]
    monkeypatch.setattr(scan_module, "_Records", StreamReader)
    assert fast == [_scan_fields(p) for p in files]
    assert len({f[2] for f in fast if isinstance(f, tuple)}) > 3  # several different ways to stop
