"""Faults with real processes, and inputs that must be refused clearly (issue 7)."""

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import free_port
from support import record_timing

from hoexp.errors import ExitStatus, HoexpError
from hoexp.experiment.headless import headless_session
from hoexp.recording import read_run
from hoexp.recording.paths import check_recordings_folder
from hoexp.station.sessions import station_session
from hoexp.station.transport import open_session


def _platform(plan, endpoint):
    proc = subprocess.Popen(
        [sys.executable, "-m", "hoexp", "platform", str(plan), "--endpoint", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert "platform ready" in proc.stdout.readline()
    return proc


def test_platform_killed_and_restarted_mid_session(tmp_path, short_plan):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    zs = open_session(endpoint)  # the session's process is the station's router
    procs = [_platform(short_plan, endpoint)]
    target = tmp_path / "rec/rt_short/1/C3/training-01.mcap"

    def killer():
        while not target.exists() and not done.is_set():
            time.sleep(0.01)
        if done.wait(1.0):
            return
        procs[0].kill()
        procs[0].wait()
        procs.append(_platform(short_plan, endpoint))  # restarted at once; the next run waits for it

    done = threading.Event()
    t = threading.Thread(target=killer, daemon=True)
    t.start()
    lines = []
    try:
        station_session(
            str(short_plan),
            "1",
            str(tmp_path / "rec"),
            clock="realtime",
            platform="zenoh",
            zenoh_session=zs,
            log=lines.append,
        )
    finally:
        done.set()
        t.join(30)  # a restart in progress finishes, so no platform process outlives the test
        for p in procs:
            p.kill()
            p.wait()
        zs.close()
    text = "\n".join(lines)
    assert "training-01      RMS" in text and "[invalid:" in text
    broken = read_run(target)
    assert broken.complete and broken.end_event["status"] == "invalid"
    redo = read_run(target.with_name("training-01-a2.mcap"))
    assert redo.end_event["status"] == "completed"
    assert read_run(tmp_path / "rec/rt_short/1/C3/measurement-01.mcap").complete


def test_analysis_service_killed_while_analysing_finishes_after_restart(tmp_path):
    rec, out = tmp_path / "rec", tmp_path / "live"
    headless_session("smoke", "1", str(rec), log=lambda s: None)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [
        sys.executable,
        "-m",
        "hoexp",
        "analysis-service",
        "--out",
        str(out),
        "--recordings",
        str(rec),
        "--endpoint",
        endpoint,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    runs = out / "runs"
    deadline = time.monotonic() + 120
    while len(list(runs.glob("*.json"))) < 1:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # mid-way through the backlog
    proc.wait()
    first = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert 1 <= len(first) < 4
    assert not list(runs.glob("*.tmp"))  # results are written atomically
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(runs.glob("*.json"))) < 4:
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
    finally:  # its "already analysed" lines came before the files it wrote: all of them are in its log
        proc.terminate()
        log = proc.communicate(timeout=30)[0]
    for name, mtime in first.items():  # not written twice
        assert (runs / name).stat().st_mtime_ns == mtime
    assert log.count("already analysed") == len(first)
    assert {json.loads(p.read_text())["run_id"] for p in runs.glob("*.json")} == {"measurement-01", "measurement-02"}


def test_unwritable_or_full_recordings_folder_fails_before_a_run(tmp_path):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "session",
            "smoke",
            "--subject",
            "1",
            "--recordings",
            str(not_a_dir),
            "--no-announce",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == ExitStatus.REFUSED and "is not writable" in proc.stderr and "Traceback" not in proc.stderr
    with pytest.raises(HoexpError, match="MiB free"):
        check_recordings_folder(tmp_path, min_free_bytes=1 << 62)


def test_absent_router_is_a_clear_error_without_hang(tmp_path):
    cfg = tmp_path / "client.json5"
    cfg.write_text(
        f'{{mode: "client", connect: {{endpoints: ["tcp/127.0.0.1:{free_port()}"]}}, '
        "scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}"
    )
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "hoexp", "platform", "smoke", "--zenoh-config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    record_timing("platform_refused_without_router_s", time.monotonic() - t0, 30.0)  # no hang: timeout=60
    assert (
        proc.returncode == ExitStatus.REFUSED
        and "is the router running" in proc.stderr
        and "Traceback" not in proc.stderr
    )


def test_non_loopback_endpoint_refused():
    with pytest.raises(HoexpError, match="not on loopback"):
        open_session("tcp/0.0.0.0:7447")


class _Scripted:
    """A stick source that replays values (a stand-in for a broken device, not a mock of ours)."""

    def __init__(self, values):
        self.values = values

    def reset(self, seed=None):
        pass

    def act(self, obs):
        return np.array([self.values(obs.k)])


@pytest.mark.parametrize(
    "values,reason",
    [
        (lambda k: float("nan") if k == 300 else 0.01 * np.sin(k / 7), "non-finite stick"),
        (lambda k: np.inf if k > 1000 else 0.01 * np.sin(k / 7), "non-finite stick"),
        (lambda k: 0.3, "did not change for"),
    ],
)
def test_nan_inf_or_frozen_stick_flags_the_run(tmp_path, smoke_plan, values, reason):
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.sim.platform import PlatformModel

    spec = RunSpec(smoke_plan, "", "0" * 64, "1", "C0", "training", 1)
    res = execute_run(spec, tmp_path / "r.mcap", _Scripted(values), PlatformModel(smoke_plan.platform, 0.01))
    assert res.status == "invalid" and reason in res.reason
    run = read_run(tmp_path / "r.mcap")
    assert np.all(np.isfinite(run.signals["u"]))  # nothing non-finite reached the dynamics or the file
    assert any(e["kind"] == "fault" for e in run.events)
