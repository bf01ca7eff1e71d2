"""Tests of hoexp.recording on real MCAP files (no mocks)."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import SeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory

from hoexp.errors import RecordingError
from hoexp.recording import RunWriter, expand_paths, iter_runs, read_run, recover
from hoexp.recording.schema import (
    RUN_INFO_FIELDS,
    TICK_UNITS,
    Log,
    RunInfo,
    TickSampleMsg,
    file_descriptor_set,
    message_class,
)
from hoexp.sim.signals import TICK_FIELDS, TickSample

INFO = {
    "plan_name": "yaw-tracking",
    "plan_sha256": "ab" * 32,
    "plan_yaml": "name: yaw-tracking\nruns: 3\n",
    "subject": "s01",
    "condition": "C2-motion",
    "run_id": "run-0003",
    "run_kind": "experiment",
    "run_index": 3,
    "seed": 2**40 + 7,
    "clock": "realtime",
    "display": "compensatory",  # not a RunInfo field: goes to extra_json
}


def make_samples(n: int, seed: int = 0, run_in: int = 500) -> list[TickSample]:
    """Synthetic ticks with awkward values (-0.0, tiny, huge, NaN) mixed into random ones."""
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((n, len(TICK_FIELDS) - 3)) * 10.0
    special = [-0.0, 5e-324, 1.7976931348623157e308, float("nan"), float("inf"), 0.0]
    for i, v in enumerate(special):
        values[min(i * 7, n - 1), i % values.shape[1]] = v
    return [TickSample(k, k / 100.0, k >= run_in, *map(float, values[k])) for k in range(n)]


def write_run(path: Path, samples: list[TickSample]) -> RunWriter:
    with RunWriter(path, INFO, tick_rate_hz=100.0) as rec:
        rec.write_event(0.0, "run_start", planned_ticks=len(samples))
        for sample in samples:
            rec.write_tick(sample)
        rec.write_event(samples[-1].t / 2, "fault", level="WARNING", source="joystick", lost=True)
        rec.write_event(samples[-1].t, "run_end", ticks=len(samples))
    return rec


def bits(values) -> np.ndarray:
    """Exact bit patterns (NaN and -0.0 compare exactly)."""
    return np.asarray(values, dtype=np.float64).view(np.uint64)


def assert_signals_equal(signals: dict[str, np.ndarray], samples: list[TickSample]) -> None:
    assert list(signals)[: len(TICK_FIELDS)] == list(TICK_FIELDS)
    dtypes = {"k": np.int64, "in_window": np.bool_}
    for i, name in enumerate(TICK_FIELDS):
        expected, got = [s[i] for s in samples], signals[name]
        assert got.dtype == dtypes.get(name, np.float64), name
        same = np.array_equal(got, expected) if name in dtypes else np.array_equal(bits(got), bits(expected))
        assert same, name


# -- schema --------------------------------------------------------------------------------
def test_schema_fields_follow_tick_fields():
    fields = TickSampleMsg.DESCRIPTOR.fields
    assert [f.name for f in fields] == list(TICK_FIELDS)
    assert [f.number for f in fields] == list(range(1, len(TICK_FIELDS) + 1))
    kinds = {f.name: f.type for f in fields}
    assert kinds["k"] == fields[0].TYPE_INT64 and kinds["in_window"] == fields[0].TYPE_BOOL
    assert all(kinds[n] == fields[0].TYPE_DOUBLE for n in TICK_FIELDS if n not in ("k", "in_window"))
    assert [f.name for f in RunInfo.DESCRIPTOR.fields] == [n for n, _ in RUN_INFO_FIELDS]
    assert set(TICK_UNITS) == set(TICK_FIELDS)


def test_log_descriptor_set_holds_dependencies_first():
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    files = [f.name for f in FileDescriptorSet.FromString(file_descriptor_set(Log)).file]
    assert files == ["google/protobuf/timestamp.proto", "foxglove/Log.proto"]


# -- writing and reading -------------------------------------------------------------------
def test_round_trip(tmp_path):
    samples = make_samples(3000)
    path = tmp_path / "recordings" / "yaw" / "s01" / "C2" / "run-0003.mcap"
    rec = write_run(path, samples)
    run = read_run(path)
    assert run.path == path and run.complete and not run.recovered and run.notes == []
    assert_signals_equal(run.signals, samples)
    assert run.tick_rate_hz == 100.0 and run.start_time_ns == rec.start_time_ns
    meta = run.metadata
    for key in ("plan_name", "plan_sha256", "plan_yaml", "subject", "condition", "run_id", "run_kind", "clock"):
        assert meta[key] == INFO[key]
    assert meta["run_index"] == 3 and meta["seed"] == 2**40 + 7
    assert json.loads(meta["extra_json"]) == {"display": "compensatory"}
    assert meta["software_version"] and meta["start_time_iso"].endswith("+00:00")
    assert run.events == [
        {"t": 0.0, "kind": "run_start", "level": "INFO", "planned_ticks": 3000},
        {"t": 14.995, "kind": "fault", "level": "WARNING", "source": "joystick", "lost": True},
        {"t": 29.99, "kind": "run_end", "level": "INFO", "ticks": 3000},
    ]
    window = run.window()
    assert window["in_window"].all() and window["k"][0] == 500 and len(window["t"]) == 2500


def test_plain_mcap_reader_decodes_without_hoexp_schema(tmp_path):
    samples = make_samples(2000)
    path = tmp_path / "run.mcap"
    rec = write_run(path, samples)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert summary.statistics.message_count == 2000 + 1 + 3
        by_topic: dict[str, list] = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message, decoded))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    ticks = [d for _, d in by_topic["/tick"]]
    assert [t.k for t in ticks] == list(range(2000))
    assert bits([t.x for t in ticks]).tolist() == bits([s.x for s in samples]).tolist()
    assert type(ticks[0]) is not TickSampleMsg  # built from the embedded descriptor set
    ((info_msg, info),) = by_topic["/run/info"]
    assert info.subject == "s01" and info.seed == 2**40 + 7 and info_msg.log_time == rec.start_time_ns
    logs = [d for _, d in by_topic["/run/events"]]
    assert [(log.name, log.level) for log in logs] == [("run_start", 2), ("fault", 3), ("run_end", 2)]
    assert json.loads(logs[2].message) == {"kind": "run_end", "ticks": 2000}
    assert logs[2].timestamp.ToNanoseconds() == rec.start_time_ns + round(19.99 * 1e9)
    assert metadata["hoexp.run"]["seed"] == str(2**40 + 7)
    assert metadata["hoexp.run"]["start_time_ns"] == str(rec.start_time_ns)


def test_exclusive_open_refuses_existing_file(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(RecordingError, match="already exists") as err:
        RunWriter(path, INFO, tick_rate_hz=100.0)
    assert str(path) in str(err.value) and path.read_bytes() == b"precious"


def test_unwritable_folder_is_a_recording_error(tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="not-a-folder"):
        RunWriter(blocker / "sub" / "run.mcap", INFO, tick_rate_hz=100.0)


@pytest.mark.parametrize(
    "info, message",
    [
        ({"seed": "many"}, "seed"),
        ({"seed": True}, "seed"),
        ({"run_index": 2**31}, "out of range"),
        ({"extra_json": "[1, 2]"}, "JSON object"),
    ],
)
def test_bad_info_creates_no_file(tmp_path, info, message):
    path = tmp_path / "run.mcap"
    with pytest.raises(RecordingError, match=message):
        RunWriter(path, info, tick_rate_hz=100.0)
    assert not path.exists()


def test_older_schema_without_a_field_reads_as_nan(tmp_path):
    """A file written with a TickSample schema lacking a field (schema evolution)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.writer import Writer

    fdp = descriptor_pb2.FileDescriptorProto(name="old.proto", package="hoexp", syntax="proto3")
    msg = fdp.message_type.add(name="TickSample")
    names = [n for n in TICK_FIELDS if n != "tick_compute"]
    for number, name in enumerate(names, start=1):
        ftype = 3 if name == "k" else 8 if name == "in_window" else 1  # int64, bool, double
        msg.field.add(name=name, number=number, type=ftype, label=1)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    old = message_factory.GetMessageClass(pool.FindMessageTypeByName("hoexp.TickSample"))
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        sid = writer.register_schema(
            "hoexp.TickSample", "protobuf", descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()
        )
        cid = writer.register_channel("/tick", "protobuf", sid)
        for k in range(5):
            writer.add_message(cid, 10**9 + k * 10**7, old(k=k, t=k / 100, x=1.5).SerializeToString(), 0)
        writer.finish()
    run = read_run(path)
    assert run.signals["k"].tolist() == list(range(5)) and run.signals["x"].tolist() == [1.5] * 5
    assert np.isnan(run.signals["tick_compute"]).all() and "tick_compute" in run.notes[0]
    assert not run.complete and not run.recovered and run.metadata == {} and run.events == []


def test_event_validation_and_closed_writer(tmp_path):
    rec = RunWriter(tmp_path / "run.mcap", INFO, tick_rate_hz=100.0)
    with pytest.raises(ValueError, match="level"):
        rec.write_event(0.0, "x", level="LOUD")
    with pytest.raises(ValueError, match="reserved"):
        rec.write_event(0.0, "x", t=1.0)
    with pytest.raises(TypeError, match="JSON"):
        rec.write_event(0.0, "x", obj=object())
    rec.close()
    rec.close()
    with pytest.raises(RecordingError, match="closed"):
        rec.write_tick(make_samples(1)[0])


def test_exception_in_block_writes_fault_and_valid_file(tmp_path):
    path = tmp_path / "run.mcap"
    samples = make_samples(250)
    with pytest.raises(RuntimeError), RunWriter(path, INFO, tick_rate_hz=100.0) as rec:
        for sample in samples:
            rec.write_tick(sample)
        raise RuntimeError("platform lost")
    run = read_run(path)
    assert not run.recovered and not run.complete
    assert run.events[-1] == {
        "t": 2.49,
        "kind": "fault",
        "level": "ERROR",
        "error": "RuntimeError",
        "message": "platform lost",
    }


def test_open_writer_file_is_readable_up_to_last_flush(tmp_path):
    """In-process crash model: what is on disk while the writer is still open."""
    path = tmp_path / "run.mcap"
    samples = make_samples(351)  # t = 0 .. 3.50 s
    rec = RunWriter(path, INFO, tick_rate_hz=100.0, flush_interval_s=1.0)
    early = read_run(path)  # killed before the first tick: schemas and run info are on disk
    assert early.recovered and early.n_ticks == 0 and early.metadata["run_id"] == INFO["run_id"]
    for sample in samples:
        rec.write_tick(sample)
    run = read_run(path)  # as if the process died now
    assert run.recovered and not run.complete and "recovery mode" in run.notes[0]
    assert run.signals["t"][-1] == 3.0 and np.array_equal(run.signals["k"], np.arange(301))
    rec.close()
    assert read_run(path).n_ticks == 351


def test_write_and_read_speed(tmp_path):
    samples = make_samples(9000)
    path = tmp_path / "run.mcap"
    with RunWriter(path, INFO, tick_rate_hz=100.0) as rec:
        start = time.perf_counter()
        for sample in samples:
            rec.write_tick(sample)
        per_tick = (time.perf_counter() - start) / len(samples)
    start = time.perf_counter()
    run = read_run(path)
    read_s = time.perf_counter() - start
    assert run.n_ticks == 9000
    # Loose bounds for shared machines; measured 7.5-12 us per tick and 50-95 ms here.
    assert per_tick < 50e-6, f"write_tick takes {per_tick * 1e6:.1f} us"
    assert read_s < 1.0, f"reading 9000 ticks takes {read_s:.2f} s"


def _rerun_cli() -> Path:
    """The rerun CLI next to this Python (rerun-sdk, in the lock with the extra `replay`)."""
    rerun = Path(sys.executable).with_name("rerun")
    assert rerun.is_file(), f"{rerun}: the rerun CLI of rerun-sdk (in requirements/lock.txt) is not installed"
    return rerun


def test_rerun_converts_the_file(tmp_path):
    rerun = _rerun_cli()
    path = tmp_path / "run.mcap"
    write_run(path, make_samples(300))
    out = tmp_path / "run.rrd"
    done = subprocess.run([rerun, "mcap", "convert", path, "-o", out], capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    shown = subprocess.run(
        [rerun, "rrd", "print", "-vvv", "--transposed", "--entity", "/tick", out], capture_output=True, timeout=120
    ).stdout.decode()
    assert "hoexp.TickSample:message" in shown and "{k: 0, t: 0.0, in_window: false, f_t:" in shown


def test_rerun_shows_the_tick_channel_as_a_struct_without_scalars(tmp_path):
    """Issue 13 item 4, measured: rerun's own loader plots nothing of /tick by itself (no Scalars)."""
    rerun = _rerun_cli()
    import rerun.chunk as rrc

    path = tmp_path / "run.mcap"
    write_run(path, make_samples(50))
    out = tmp_path / "run.rrd"
    subprocess.run([rerun, "mcap", "convert", path, "-o", out], check=True, capture_output=True, timeout=120)
    columns = {c for ch in rrc.RrdReader(out).stream() for c in ch.to_record_batch().schema.names}
    assert "hoexp.TickSample:message" in columns and "Scalars:scalars" not in columns


def test_plot_copy_gives_rerun_one_plottable_entity_per_signal(tmp_path):
    """`hoexp plot-mcap`: the copy keeps every record of the run and adds /signals/<name>, which
    rerun's MCAP loader turns into Scalars, the recorded values bit for bit."""
    from hoexp.cli import main as hoexp_main
    from hoexp.recording.plot_channels import PLOT_SIGNALS

    src = tmp_path / "rec" / "C3" / "run.mcap"
    samples = make_samples(300)
    write_run(src, samples)
    assert hoexp_main(["plot-mcap", str(tmp_path / "rec"), "-o", str(tmp_path / "out")]) == 0
    copy = tmp_path / "out" / "C3" / "run.plot.mcap"
    a, b = read_run(src), read_run(copy)
    assert b.complete and b.n_ticks == a.n_ticks == 300 and b.events == a.events and b.metadata == a.metadata
    for name in TICK_FIELDS:
        assert np.array_equal(bits(a.signals[name]), bits(b.signals[name])), name
    with open(copy, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert {t for t in topics if t.startswith("/signals/")} == {f"/signals/{n}" for n in PLOT_SIGNALS}
    assert copy.stat().st_size < 6 * src.stat().st_size
    with pytest.raises(RecordingError, match="never overwritten"):
        from hoexp.recording.plot_channels import write_plot_copy

        write_plot_copy(src, copy)

    rerun = _rerun_cli()
    import rerun.chunk as rrc

    out = tmp_path / "copy.rrd"
    subprocess.run([rerun, "mcap", "convert", copy, "-o", out], check=True, capture_output=True, timeout=120)
    scalars: dict[str, list] = {}
    for chunk in rrc.RrdReader(out).stream():
        batch = chunk.to_record_batch()
        if not chunk.is_static and "Scalars:scalars" in batch.schema.names:
            scalars.setdefault(chunk.entity_path, []).extend(v[0] for v in batch.column("Scalars:scalars").to_pylist())
    assert set(scalars) == {f"/signals/{n}" for n in PLOT_SIGNALS}
    for name in PLOT_SIGNALS:
        assert np.array_equal(bits(scalars[f"/signals/{name}"]), bits(a.signals[name].astype(float))), name


def test_plot_copy_of_an_older_file_plots_the_fields_it_has(tmp_path):
    from mcap.writer import Writer

    from hoexp.recording.plot_channels import decode_scalar, write_plot_copy

    fdp = descriptor_pb2.FileDescriptorProto(name="old.proto", package="hoexp", syntax="proto3")
    msg = fdp.message_type.add(name="TickSample")
    for number, name in enumerate(("k", "t", "x"), start=1):
        msg.field.add(name=name, number=number, type=3 if name == "k" else 1, label=1)
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        sid = writer.register_schema(
            "hoexp.TickSample", "protobuf", descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()
        )
        cid = writer.register_channel("/tick", "protobuf", sid)
        cls = message_class(summary_schema(sid, fdp))
        for k in range(5):
            writer.add_message(cid, 10**9 + k * 10**7, cls(k=k, t=k / 100, x=k * 1.5).SerializeToString(), 0)
        writer.finish()
    assert write_plot_copy(path, tmp_path / "old.plot.mcap") == 5
    with open(tmp_path / "old.plot.mcap", "rb") as f:
        reader = make_reader(f)
        values = [decode_scalar(m.data) for _, ch, m in reader.iter_messages(topics=["/signals/x"])]
        topics = {c.topic for c in reader.get_summary().channels.values()}
    assert values == [0.0, 1.5, 3.0, 4.5, 6.0] and topics == {"/tick", "/signals/x"}
    (tmp_path / "not.mcap").write_bytes(b"nope")
    with pytest.raises(RecordingError):
        write_plot_copy(tmp_path / "not.mcap", tmp_path / "x.mcap")


def summary_schema(sid, fdp):
    from mcap.records import Schema

    return Schema(
        id=sid,
        name="hoexp.TickSample",
        encoding="protobuf",
        data=descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString(),
    )


# -- SIGKILL and recovery ------------------------------------------------------------------
CHILD = r"""
import sys, time
from hoexp.recording import RunWriter
from hoexp.sim.signals import TickSample
rec = RunWriter(sys.argv[1], {"run_id": "killed", "seed": 1}, tick_rate_hz=100.0, flush_interval_s=1.0)
rec.write_event(0.0, "run_start")
k = 0
while True:                         # 100 ticks (1 s of run time) per 0.05 s of wall time
    for _ in range(10):
        rec.write_tick(TickSample(k, k / 100.0, k >= 100, *[k * 0.5 + i for i in range(16)]))
        k += 1
    print(f"T {(k - 1) / 100.0!r}", flush=True)
    time.sleep(0.005)
"""


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("killed") / "run-killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    last_t = -1.0
    try:
        deadline = time.monotonic() + 60
        while last_t < 5.0 and time.monotonic() < deadline:
            line = child.stdout.readline()
            if not line:
                break
            last_t = float(line.split()[1])
        child.send_signal(signal.SIGKILL)
        rest = child.communicate(timeout=10)[0]
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL and last_t >= 5.0
    markers = [float(line.split()[1]) for line in rest.splitlines() if line.startswith("T ")]
    return path, max([last_t, *markers])


def test_sigkill_loses_at_most_one_second(killed_run):
    path, last_written_t = killed_run
    run = read_run(path)
    assert run.recovered and not run.complete
    k, t = run.signals["k"], run.signals["t"]
    assert np.array_equal(k, np.arange(len(k))), "ticks must be contiguous from k = 0"
    assert t[-1] >= last_written_t - 1.0, (t[-1], last_written_t)
    assert np.array_equal(run.signals["f_t"], k * 0.5)
    assert run.metadata["run_id"] == "killed" and run.events[0]["kind"] == "run_start"


def test_recover_builds_indexed_file(killed_run, tmp_path):
    src, _ = killed_run
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    streamed = read_run(src)
    dst = tmp_path / "fixed.mcap"
    report = recover(src, dst)
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before, "source must stay untouched"
    assert report.ticks == streamed.n_ticks and report.last_t == streamed.signals["t"][-1]
    assert report.messages == streamed.n_ticks + 2 and str(src) in str(report)
    with open(src, "rb") as f, pytest.raises(Exception):  # noqa: B017  (the seeking reader refuses the source; its error type is mcap's)
        make_reader(f).get_summary()
    with open(dst, "rb") as f:  # ... and reads the rebuilt file through its summary
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert isinstance(reader, SeekingReader) and reader.get_summary().chunk_indexes
        decoded = [(c.topic, d) for _, c, _, d in reader.iter_decoded_messages()]
    ticks = [d for topic, d in decoded if topic == "/tick"]
    assert [m.k for m in ticks] == streamed.signals["k"].tolist()
    assert bits([m.f_t for m in ticks]).tolist() == bits(streamed.signals["f_t"]).tolist()
    fixed = read_run(dst)
    assert not fixed.recovered and not fixed.complete
    for name in TICK_FIELDS:
        assert np.array_equal(fixed.signals[name], streamed.signals[name])
    assert fixed.metadata == streamed.metadata
    event = fixed.events[-1]
    assert event["kind"] == "recovered" and event["level"] == "WARNING"
    assert event["source"] == str(src) and event["messages_recovered"] == report.messages
    assert event["last_t"] == report.last_t and event["t"] == pytest.approx(report.last_t)
    with pytest.raises(RecordingError, match="already exists"):
        recover(src, dst)


def test_recover_default_destination_and_intact_file(killed_run, tmp_path):
    src = tmp_path / "copy.mcap"
    src.write_bytes(killed_run[0].read_bytes())
    report = recover(src)
    assert report.dst == tmp_path / "copy.recovered.mcap" and report.dst.exists()
    with pytest.raises(RecordingError, match="intact"):
        recover(report.dst)
    assert expand_paths(tmp_path) == [report.dst]  # the damaged original is skipped in folders


# -- damaged files -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "run.mcap"
    write_run(path, make_samples(1200))
    return path


def read_or_error(path: Path, full):
    """read_run must raise RecordingError naming the file, or return a clean prefix of ``full``."""
    try:
        result = read_run(path)
    except RecordingError as err:
        assert str(path) in str(err)
        return err
    n = result.n_ticks  # chunk CRCs: never a damaged or missing tick in what is returned
    assert np.array_equal(result.signals["k"], np.arange(n))
    assert np.array_equal(bits(result.signals["x"]), bits(full.signals["x"][:n]))
    return result


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty"),
        (b"\x89MCA", "truncated inside the MCAP magic"),
        (b"\x89MCAP0\r\n\x01\x10\x00", "header"),
        (bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)), "not an MCAP file"),
        (b"\x89MCAP0\r\n" + bytes(np.random.default_rng(2).integers(0, 256, 5000, dtype=np.uint8)), "header"),
    ],
    ids=["zero-bytes", "cut-in-magic", "cut-in-header", "random", "magic-then-random"],
)
def test_unreadable_files_raise_recording_error(tmp_path, content, message):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=message) as err:
        read_run(path)
    assert str(path) in str(err.value)
    with pytest.raises(RecordingError):
        recover(path)


def test_missing_and_folder_paths(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        read_run(tmp_path / "nope.mcap")
    with pytest.raises(RecordingError, match="not a file"):
        read_run(tmp_path)


def test_every_truncation_is_an_error_or_a_recovered_prefix(good_file, tmp_path):
    data = good_file.read_bytes()
    full = read_run(good_file)
    cuts = sorted({*range(0, 400, 7), *np.linspace(400, len(data) - 1, 150).astype(int).tolist()})
    outcomes = {"error": 0, "recovered": 0}
    for cut in cuts:
        path = tmp_path / f"cut-{cut}.mcap"
        path.write_bytes(data[:cut])
        result = read_or_error(path, full)
        if isinstance(result, RecordingError):
            outcomes["error"] += 1
            continue
        outcomes["recovered"] += 1
        assert result.recovered and not result.complete
        if cut % 5 == 0:
            report = recover(path, tmp_path / f"cut-{cut}.fixed.mcap")
            assert report.ticks == result.n_ticks == read_run(report.dst).n_ticks
        path.unlink()
    assert outcomes["error"] > 0 and outcomes["recovered"] > 100


def test_corrupted_bytes_never_raise_other_errors(good_file, tmp_path):
    data = bytearray(good_file.read_bytes())
    full = read_run(good_file)
    rng = np.random.default_rng(3)
    for i in range(60):
        damaged = bytearray(data)
        for pos in rng.integers(0, len(data), size=1 + i % 5):
            damaged[pos] ^= 1 << int(rng.integers(0, 8))
        path = tmp_path / f"flip-{i}.mcap"
        path.write_bytes(bytes(damaged))
        read_or_error(path, full)


def test_files_without_tick_channel(good_file, tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.finish()
    with pytest.raises(RecordingError, match="no /tick channel") as err:
        read_run(path)
    assert str(path) in str(err.value)
    path.write_bytes(good_file.read_bytes()[:80])  # header and part of the metadata record
    with pytest.raises(RecordingError, match="no /tick channel; the record stream breaks at byte 36 "):
        read_run(path)


# -- several runs --------------------------------------------------------------------------
def test_iter_runs_expands_folders_sorted(tmp_path):
    samples = make_samples(120)
    paths = [
        tmp_path / "p" / "s02" / "C1" / "b.mcap",
        tmp_path / "p" / "s01" / "C1" / "z.mcap",
        tmp_path / "p" / "s01" / "C1" / "a.mcap",
    ]
    for path in paths:
        write_run(path, samples)
    (tmp_path / "p" / "notes.txt").write_text("not a recording")
    expected = sorted(paths)
    plot_copy = tmp_path / "p" / "s01" / "C1" / "a.plot.mcap"  # `hoexp plot-mcap` beside its recording
    write_run(plot_copy, samples)
    alone = tmp_path / "plots" / "a.plot.mcap"  # without its recording it is the run's only file
    write_run(alone, samples)
    assert expand_paths(tmp_path / "plots") == [alone]
    assert expand_paths(tmp_path / "p") == expected
    assert expand_paths([paths[0], tmp_path / "p"]) == [paths[0], *[p for p in expected if p != paths[0]]]
    assert [run.path for run in iter_runs(tmp_path / "p")] == expected
    with pytest.raises(RecordingError, match="does not exist"):
        expand_paths([tmp_path / "missing"])
