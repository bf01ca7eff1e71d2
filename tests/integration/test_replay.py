"""hoexp replay: recordings to rerun recordings, read back with rerun's own Python API."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc
from support import wait_until

from hoexp.cli.replay import add_parsers as add_replay_command
from hoexp.cli.replay import cmd_replay
from hoexp.errors import HoexpError, RecordingError
from hoexp.recording import expand_paths, read_run
from hoexp.replay.log import APPLICATION_ID, SIGNALS, TIMELINE, recording_id_for
from hoexp.replay.viewer import check_viewer, convert, replay

DISPLAY_ENTITIES = {
    "compensatory": ["/display/e/bar", "/display/e/off_scale"],
    "pursuit": [
        "/display/e/line",
        "/display/f_t/bar",
        "/display/f_t/head",
        "/display/f_t/off_scale",
        "/display/x/wings",
        "/display/x/bar",
        "/display/x/off_scale",
    ],
}


RERUN = Path(sys.executable).parent / "rerun"
"""The rerun CLI of this environment (a wrapper of the viewer binary, from rerun-sdk)."""


def _rrd_verify(*files) -> None:
    """`rerun rrd verify FILE...` (footers checked too) exits with status 0."""
    done = subprocess.run(
        [str(RERUN), "rrd", "verify", *map(str, files)], check=False, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-1000:]


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    from hoexp.experiment.headless import headless_session

    root = tmp_path_factory.mktemp("replay_rec")
    session, _ = headless_session("smoke", "1", str(root), log=lambda s: None)
    return Path(session.session_dir)


@pytest.fixture(scope="module")
def run_file(session_dir):
    return next(p for p in expand_paths(session_dir) if p.name == "measurement-01.mcap")


def _temporal(path, store=None) -> dict[str, dict]:
    """Per entity: rows and the run_time range of its temporal chunks (rerun.chunk.RrdReader)."""
    out: dict[str, dict] = {}
    for chunk in rrc.RrdReader(path).stream(store=store):
        entry = out.setdefault(chunk.entity_path, {"rows": 0, "static": False, "t": []})
        if chunk.is_static:
            entry["static"] = True
            continue
        entry["rows"] += chunk.num_rows
        if TIMELINE in chunk.timeline_names:
            batch = chunk.to_record_batch()
            entry["t"].extend(v / 1e9 for v in batch.column(TIMELINE).cast("int64").to_pylist())
    return out


def test_run_converts_and_reads_back(run_file, tmp_path):
    run = read_run(run_file)
    out = convert(run_file, tmp_path / "run.rrd")
    reader = rrc.RrdReader(out)
    (store,) = reader.recordings()
    assert store.application_id == APPLICATION_ID
    assert store.recording_id == recording_id_for(run.metadata, run.start_time_ns, run_file)
    assert len(reader.blueprints()) == 1
    entities = _temporal(out)
    t_last = float(run.signals["t"][-1])
    for name in SIGNALS:  # every tick field but k and t, one row per tick over [0, t_last]
        entry = entities[f"/signals/{name}"]
        assert entry["rows"] == run.n_ticks, name
        assert min(entry["t"]) == 0.0 and max(entry["t"]) == pytest.approx(t_last, abs=1e-9)
    for path in DISPLAY_ENTITIES["compensatory"]:
        assert entities[path]["rows"] == run.n_ticks
    assert entities["/display/background"]["static"]
    assert entities["/run/info"]["static"] and entities["/run/plan"]["static"]
    assert entities["/run/events"]["rows"] == len(run.events)
    assert not any(p.startswith("/display/f_t") for p in entities)


def test_signal_values_and_metadata_round_trip(run_file, tmp_path):
    run = read_run(run_file)
    out = convert(run_file, tmp_path / "run.rrd")
    values, docs = [], {}
    for chunk in rrc.RrdReader(out).stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/signals/e" and not chunk.is_static:
            values.extend(v[0] for v in batch.column("Scalars:scalars").to_pylist())
        if chunk.entity_path in ("/run/info", "/__properties/run"):
            docs[chunk.entity_path] = batch.to_pylist()[0]
    np.testing.assert_array_equal(np.array(values), run.signals["e"])
    text = docs["/run/info"]["TextDocument:text"][0]
    for word in ("subject", "C0", "measurement-01", "smoke", "compensatory", f"{run.n_ticks}"):
        assert word in text
    props = docs["/__properties/run"]
    assert props["subject"] == ["1"] and props["condition"] == ["C0"] and props["run_kind"] == ["measurement"]


def test_pursuit_display_markers(run_file, tmp_path):
    from hoexp.replay import log as rp

    run = read_run(run_file)
    out = tmp_path / "pursuit.rrd"
    rec = rp.new_recording("pursuit-test")
    rec.save(out)
    rp.log_run(rec, run, display="pursuit")
    rec.flush()
    rec.disconnect()
    entities = _temporal(out)
    for path in ("/display/e/line", "/display/f_t/bar", "/display/f_t/head", "/display/x/bar"):
        assert entities[path]["rows"] == run.n_ticks
    geom = rp.display_geometry("pursuit", 10.0)
    wings = [c for c in rrc.RrdReader(out).stream() if c.entity_path == "/display/x/wings" and not c.is_static]
    first = wings[0].to_record_batch().column("LineStrips2D:strips").to_pylist()[0]
    assert len(first) == 2  # two wings per tick, either side of the output's column
    x0 = float(geom.column(np.array([run.signals["x"][0]]))[0])
    assert first[0][1][0] < x0 < first[1][0][0]


def test_off_scale_and_nan_values():
    from hoexp.replay.display import _off_scale, display_geometry

    geom = display_geometry("compensatory", 10.0)
    pts, shown = _off_scale(geom, np.array([0.0, 12.0, -15.0, np.nan]), geom.y_centre)
    assert shown.tolist() == [False, True, True, False]
    assert pts[1, 1, 0] > geom.column(np.array([10.0]))[0] > geom.centre_px  # right arrow beyond the end
    assert pts[2, 1, 0] < geom.column(np.array([-10.0]))[0]


def test_folder_gives_one_recording_per_run_in_one_file(session_dir, tmp_path):
    files = expand_paths(session_dir)
    ids = replay(session_dir, save=tmp_path / "session.rrd", log=lambda s: None)
    reader = rrc.RrdReader(tmp_path / "session.rrd")
    stores = reader.recordings()
    assert len(stores) == len(files) == len(set(ids)) == 6
    assert {s.application_id for s in stores} == {APPLICATION_ID}
    assert {s.recording_id for s in stores} == set(ids)
    runs = {recording_id_for(r.metadata, r.start_time_ns, r.path): r for r in map(read_run, files)}
    for store in stores:
        rows = _temporal(tmp_path / "session.rrd", store)["/signals/x"]["rows"]
        assert rows == runs[store.recording_id].n_ticks


def test_folder_gives_one_file_per_run(session_dir, tmp_path):
    replay(session_dir, save=tmp_path / "out", log=lambda s: None)
    made = sorted(p.relative_to(tmp_path / "out") for p in (tmp_path / "out").rglob("*.rrd"))
    expected = sorted(p.relative_to(session_dir).with_suffix(".rrd") for p in expand_paths(session_dir))
    assert made == expected


def test_analysis_is_logged_next_to_the_run(run_file, tmp_path):
    from hoexp.replay.analysis import load_results, match_result
    from hoexp.reports.report import analyze_recording

    result = analyze_recording(run_file)
    (tmp_path / "report" / "runs").mkdir(parents=True)
    (tmp_path / "report" / "runs" / "r.json").write_text(json.dumps(result))
    results = load_results(tmp_path / "report")
    assert match_result(results, read_run(run_file)) == results[0]
    ids = replay(run_file, save=tmp_path / "a.rrd", results=results, log=lambda s: None)
    assert len(ids) == 1
    entities = _temporal(tmp_path / "a.rrd")
    n_models = len({(s["n_a"], s["n_be"], s["n_bx"], s["n_ke"], s["n_kx"]) for s in result["selected"]})
    assert sum(p.startswith("/analysis/bode/H_pe_magnitude/curve_") for p in entities) == n_models
    assert "/analysis/bode/H_pe_magnitude/points_0" in entities  # the FC estimates
    assert "/analysis/output_response/curve_0" in entities and "/analysis/vaf/curve_0" in entities
    assert entities["/analysis/summary"]["static"]
    with pytest.raises(HoexpError):
        load_results(tmp_path / "nothing-here")


def test_live_sink_streams_a_fast_clock_run(tmp_path):
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.plan import load_plan, plan_sha256, resolve_plan_path
    from hoexp.replay.live import RerunLiveSink
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource

    path = resolve_plan_path("smoke")
    plan = load_plan(path)
    spec = RunSpec(plan, Path(path).read_text(), plan_sha256(path), "1", "C3", "measurement", 1)
    source = ModelPilotSource(plan, "C3", k_n=remnant_gain(plan, "C3", 0.1))
    sink = RerunLiveSink.for_spec(spec, save=tmp_path / "live.rrd", rate_hz=20.0)
    seen = []

    def on_tick(sample):
        seen.append(sample.k)
        sink(sample)

    try:
        result = execute_run(
            spec, tmp_path / "run.mcap", source, PlatformModel(plan.platform, plan.timing.dt_s), on_tick=on_tick
        )
        sink.event(result.ticks * plan.timing.dt_s, "run_end", status=result.status)
    finally:
        sink.close()
    assert sink.errors == 0 and sink.sent == result.ticks == len(seen)
    entities = _temporal(tmp_path / "live.rrd")
    run = read_run(tmp_path / "run.mcap")
    for name in ("f_t", "e", "x", "u", "setpoint_yaw", "platform_yaw", "tick_compute"):
        assert entities[f"/signals/{name}"]["rows"] == run.n_ticks
        assert max(entities[f"/signals/{name}"]["t"]) == pytest.approx(run.signals["t"][-1])
    assert entities["/display/e/bar"]["rows"] == run.n_ticks
    assert entities["/run/events"]["rows"] == 1
    _rrd_verify(tmp_path / "live.rrd")


def test_live_sink_call_only_buffers(tmp_path):
    from hoexp.plan import load_plan, resolve_plan_path
    from hoexp.replay.live import RerunLiveSink
    from hoexp.sim.signals import TICK_FIELDS, TickSample

    sink = RerunLiveSink(load_plan(resolve_plan_path("smoke")), "C0", save=tmp_path / "l.rrd", rate_hz=1.0)
    sample = TickSample(*([0] * len(TICK_FIELDS)))
    sink(sample)
    assert list(sink._samples) == [sample]  # nothing sent from the caller's thread
    sink.close()
    assert sink.sent == 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_user_errors(tmp_path, run_file):
    with pytest.raises(HoexpError, match="no rerun viewer is listening"):
        check_viewer(f"rerun+http://127.0.0.1:{_free_port()}/proxy")
    with pytest.raises(HoexpError, match="expected a viewer address"):
        check_viewer("http://127.0.0.1:9876")
    with pytest.raises(RecordingError):
        replay(tmp_path / "missing.mcap", save=tmp_path / "x.rrd")
    (tmp_path / "not.mcap").write_bytes(b"hello world, not an mcap file")
    with pytest.raises(RecordingError):
        replay(tmp_path / "not.mcap", save=tmp_path / "x.rrd")
    parser = argparse.ArgumentParser()
    add_replay_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["replay", str(run_file), "--connect", f"rerun+http://127.0.0.1:{_free_port()}/proxy"])
    with pytest.raises(HoexpError):
        cmd_replay(args)
    assert not (tmp_path / "x.rrd").exists()
    from hoexp.plan import load_plan, resolve_plan_path
    from hoexp.replay.live import RerunLiveSink

    with pytest.raises(HoexpError, match="no rerun viewer is listening"):
        RerunLiveSink(
            load_plan(resolve_plan_path("smoke")), "C0", connect=f"rerun+http://127.0.0.1:{_free_port()}/proxy"
        )


def test_cli_saves_rrd_and_mcap_blueprint(run_file, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_replay_command(parser.add_subparsers(dest="command"))
    assert cmd_replay(parser.parse_args(["replay", str(run_file), "--save", str(tmp_path / "r.rrd")])) == 0
    assert len(rrc.RrdReader(tmp_path / "r.rrd").recordings()) == 1
    assert cmd_replay(parser.parse_args(["replay", "--mcap-blueprint", str(tmp_path / "m.rbl")])) == 0
    assert (tmp_path / "m.rbl").stat().st_size > 0


def test_saved_rrd_files_pass_rerun_rrd_verify(run_file, session_dir, tmp_path):
    """`hoexp replay RUN --save out.rrd` (and a merged session, and one file per run) gives files
    that the rerun CLI of this environment loads and checks without error."""
    parser = argparse.ArgumentParser()
    add_replay_command(parser.add_subparsers(dest="command"))
    out = tmp_path / "out.rrd"
    assert cmd_replay(parser.parse_args(["replay", str(run_file), "--save", str(out)])) == 0
    _rrd_verify(out)
    assert cmd_replay(parser.parse_args(["replay", str(session_dir), "--save", str(tmp_path / "session.rrd")])) == 0
    _rrd_verify(tmp_path / "session.rrd")
    assert cmd_replay(parser.parse_args(["replay", str(session_dir), "--save", str(tmp_path / "runs")])) == 0
    files = sorted((tmp_path / "runs").rglob("*.rrd"))
    assert len(files) == len(expand_paths(session_dir))
    _rrd_verify(*files)


def test_rerun_native_mcap_loader_with_blueprint(run_file, tmp_path):
    """`rerun mcap convert` (rerun's own loader) reads the file; /tick carries the struct the
    raw-MCAP blueprint's selectors point into."""
    from hoexp.replay.blueprint import MCAP_APPLICATION_ID
    from hoexp.replay.viewer import rerun_executable

    out = tmp_path / "native.rrd"
    done = subprocess.run(
        [rerun_executable(), "mcap", "convert", str(run_file), "--application-id", MCAP_APPLICATION_ID, "-o", str(out)],
        check=False,
        capture_output=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr.decode()[-500:]
    (store,) = rrc.RrdReader(out).recordings()
    assert store.application_id == MCAP_APPLICATION_ID
    rows, fields = 0, set()
    for chunk in rrc.RrdReader(out).stream():
        if chunk.entity_path == "/tick" and not chunk.is_static:
            column = chunk.to_record_batch().column("hoexp.TickSample:message")
            rows += chunk.num_rows
            fields = {f.name for f in column.type.value_type} if hasattr(column.type, "value_type") else fields
    assert rows == read_run(run_file).n_ticks
    assert set(SIGNALS) <= fields  # every selector of mcap_blueprint() names a field that exists


def test_spawn_without_display_is_a_user_error(monkeypatch):
    from hoexp.replay.viewer import spawn_viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(HoexpError, match="no display"):
        spawn_viewer(_free_port())


def _listening_of_group(pgid: int) -> list[str]:
    """Local addresses (IPv4 and IPv6, from /proc/net) of every listening TCP socket of the
    processes in process group `pgid`."""
    inodes = set()
    for proc in Path("/proc").iterdir():
        try:
            if not proc.name.isdigit() or int((proc / "stat").read_text().rsplit(")", 1)[1].split()[2]) != pgid:
                continue
            fds = list((proc / "fd").iterdir())
        except OSError:  # the process has exited
            continue
        for fd in fds:  # a busy process closes descriptors while they are read: skip those, not the process
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    rows = [
        f
        for table in ("/proc/net/tcp", "/proc/net/tcp6")
        if Path(table).exists()
        for f in map(str.split, Path(table).read_text().splitlines()[1:])
    ]
    return [f[1] for f in rows if f[3] == "0A" and f[9] in inodes]


def _vulkan_drivers() -> list[str]:
    """The Vulkan driver manifests the loader would find (VK_ICD_FILENAMES / VK_DRIVER_FILES, else its
    standard folders): the viewer renders with Vulkan (on a headless machine: Mesa's lavapipe)."""
    named = os.environ.get("VK_DRIVER_FILES") or os.environ.get("VK_ICD_FILENAMES")
    if named:
        return [f for f in named.split(os.pathsep) if Path(f).is_file()]
    folders = ("/usr/share/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/etc/vulkan/icd.d")
    return [str(f) for d in folders if Path(d).is_dir() for f in Path(d).glob("*.json")]


@pytest.mark.skipif(
    shutil.which("Xvfb") is None or not _vulkan_drivers(),
    reason="the viewer needs Xvfb and a Vulkan driver (Mesa's lavapipe: mesa-vulkan-drivers)",
)
def test_spawned_viewer_on_loopback_receives_the_run(run_file, tmp_path, monkeypatch):
    """End to end under Xvfb with software rendering: spawn, send, ask the viewer what it holds. Where
    Xvfb and a Vulkan driver are installed, the viewer must start: any failure to spawn fails the test."""
    import os
    import signal
    import time

    import rerun as rr

    from hoexp.replay.viewer import SPAWNED, spawn_viewer

    display = f":{_free_port() % 400 + 100}"
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    monkeypatch.setenv("DISPLAY", display)
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")  # llvmpipe's GL lacks a texture format the viewer needs
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    port = _free_port()
    try:
        x_socket = Path(f"/tmp/.X11-unix/X{display[1:]}")
        wait_until(lambda: x_socket.exists() or xvfb.poll() is not None, 30, f"Xvfb's socket {x_socket}")
        url = spawn_viewer(port)
        assert url == f"rerun+http://127.0.0.1:{port}/proxy" and SPAWNED[port].poll() is None

        def loopback_only() -> None:  # the viewer's port and any other it opens: 127.0.0.1 only
            assert SPAWNED[port].poll() is None, f"the viewer exited (status {SPAWNED[port].returncode})"
            listening = _listening_of_group(SPAWNED[port].pid)
            assert f"0100007F:{port:04X}" in listening and all(a.startswith("0100007F:") for a in listening), listening

        loopback_only()
        (rid,) = replay(run_file, connect=url, log=lambda s: None)
        viewer = rr.Viewer.connect(url)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            state = viewer.get_state()
            if any(rid in r.store_id for r in state.recordings):
                break
            time.sleep(0.5)
        (rec,) = [r for r in state.recordings if rid in r.store_id]
        timeline = next(t for t in rec.timelines if t.name == TIMELINE)
        run = read_run(run_file)
        t_end = max(run.signals["t"][-1], max(ev["t"] for ev in run.events))  # run_end comes one tick after
        assert timeline.start == 0 and timeline.end == round(t_end * 1e9)
        assert (rec.current_timeline, rec.current_time) == (TIMELINE, 0)  # paused at the start by replay()
        paths = {e.entity_path for e in viewer.get_recording_schema(paths_only=True).entities}
        assert {f"/signals/{n}" for n in SIGNALS} <= paths and "/display/e/bar" in paths
        loopback_only()
    finally:
        proc = SPAWNED.pop(port, None)
        if proc is not None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(10)
        xvfb.terminate()
        xvfb.wait(10)


def test_session_streams_each_run_live_with_rerun_flag(tmp_path):
    """`hoexp session ... --rerun DIR`: one live .rrd per run, as many tick rows as the recording."""
    from hoexp.experiment.headless import headless_session
    from hoexp.replay.live import live_factory

    headless_session(
        "smoke", "2", str(tmp_path / "rec"), make_live=live_factory(str(tmp_path / "live")), log=lambda s: None
    )
    files = sorted((tmp_path / "live").glob("*.rrd"))
    assert [f.name for f in files][:1] == ["smoke_2_C0_measurement-01.rrd"] and len(files) == 6
    entities = _temporal(tmp_path / "live" / "smoke_2_C3_measurement-02.rrd")
    run = read_run(tmp_path / "rec/smoke/2/C3/measurement-02.mcap")
    assert entities["/signals/e"]["rows"] == run.n_ticks
    assert max(entities["/signals/e"]["t"]) == pytest.approx(run.signals["t"][-1])
    _rrd_verify(*files)  # the live .rrd files load in rerun as they are
