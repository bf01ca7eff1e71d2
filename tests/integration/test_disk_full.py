"""A disk that fills up mid-run: the run stops at once, the file is sealed with the reason, no traceback.

Real small filesystems (tmpfs mounts) fill up for real; the tests need root to mount them and are
skipped, saying so, without it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from support import record_timing

from hoexp.errors import ExitStatus
from hoexp.recording import read_run

pytestmark = pytest.mark.skipif(  # under CI (root, .ci/run) a skip is a failure: tests/conftest.py
    os.geteuid() != 0 or shutil.which("mount") is None, reason="mounting a small tmpfs needs root and mount(8)"
)


@pytest.fixture()
def small_disk(tmp_path):
    mounts = []

    def mount(size: str) -> Path:
        point = tmp_path / f"disk{len(mounts)}"
        point.mkdir()
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(point)], capture_output=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {proc.stderr.decode().strip()}")
        mounts.append(point)
        return point

    yield mount
    for point in mounts:
        subprocess.run(["umount", "-l", str(point)], check=False)


def fill(folder: Path) -> None:
    """Take every free byte of the filesystem (a colleague's copy, another program's log ...).

    Only ever the test's own tmpfs: once the fixture has unmounted it (a filler thread that outlived
    its test), ``folder`` is a plain folder on the machine's disk, and filling that filled the CI
    machine's disk (seen: 59 GB).
    """
    if not os.path.ismount(folder):
        raise RuntimeError(f"refusing to fill {folder}: it is not the test's tmpfs mount")
    with open(folder / "filler.bin", "wb", buffering=0) as fh:
        chunk = bytes(2**20)
        try:
            while True:
                fh.write(chunk)
        except OSError:
            pass
        for size in (4096, 1):
            try:
                while True:
                    fh.write(bytes(size))
            except OSError:
                pass


def _end(run):
    return next(e for e in run.events if e["kind"] == "run_end")


def test_fast_clock_run_on_a_full_disk_is_sealed_with_its_reason(small_disk, smoke_plan):
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.sim.closed_loop import remnant_gain
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource

    disk = small_disk("512k")  # room for the reserve (256 KiB) and about half of a 23.5 s run
    spec = RunSpec(smoke_plan, "plan text", "0" * 64, "1", "C3", "measurement", 1)
    path = disk / "measurement-01.mcap"
    source = ModelPilotSource(smoke_plan, "C3", k_n=remnant_gain(smoke_plan, "C3", 0.2))
    platform = PlatformModel(smoke_plan.platform, smoke_plan.timing.dt_s)
    result = execute_run(spec, path, source, platform, flush_interval_s=1.0)  # the real-time clock's
    assert result.status == "invalid" and "No space left on device" in result.reason
    assert "closed the file with 2 event(s)" in result.recording_error  # fault and run_end
    run = read_run(path)
    assert run.complete and not run.recovered  # a finished file, readable by any tool
    end = _end(run)
    assert end["status"] == "invalid" and "No space left on device" in end["reason"]
    assert 0 < run.n_ticks < 2350 and end["ticks"] >= run.n_ticks  # whole chunks kept, the rest counted
    assert run.n_ticks >= end["ticks"] - 101  # lost at most one flush interval (1 s)
    assert not list(disk.glob(".*.reserve"))
    from mcap.reader import make_reader  # a seeking reader falls back to reading it front to back

    with open(path, "rb") as fh:
        topics = {channel.topic for _, channel, _ in make_reader(fh).iter_messages()}
    assert topics == {"/tick", "/run/info", "/run/events"}


def _cmd(root: Path, command: str, clock: str, *more: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "hoexp",
        command,
        "smoke",
        "--subject",
        "1",
        "--recordings",
        str(root),
        "--clock",
        clock,
        "--platform",
        "model",
        *more,
    ]


def _fill_when(path_glob, root: Path, delay_s: float) -> threading.Thread:
    def work():
        deadline = time.monotonic() + 60
        while not list(root.glob(path_glob)):
            if time.monotonic() > deadline or not os.path.ismount(root):
                return  # the file never came (or the test is over): fill nothing
            time.sleep(0.001)
        time.sleep(delay_s)
        if os.path.ismount(root):
            fill(root)

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    return thread


def test_real_time_run_stops_at_once_when_the_disk_fills(small_disk):
    disk = small_disk("230m")  # above the 200 MiB a run needs free at its start
    cmd = _cmd(disk, "run", "realtime", "--speed", "2", "--condition", "C3", "--kind", "measurement", "--index", "1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    filler = _fill_when("smoke/1/C3/measurement-01.mcap", disk, 3.0)
    filler.join(timeout=90)
    filled_at = time.monotonic()
    out, err = proc.communicate(timeout=60)
    stopped_after_s = time.monotonic() - filled_at
    assert "Traceback" not in err, err
    result = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == ExitStatus.INVALID_RUN and result["status"] == "invalid", (out, err)
    assert "No space left on device" in result["reason"] and "closed the file" in result["recording_error"]
    # The run stopped at the next flush (1 s of run time, 0.5 s at --speed 2), not after its 23.5 s: the
    # count of ticks below says so; the wall time is benchmarks/suite_timings.py's to judge.
    record_timing("run_stopped_after_disk_full_s", stopped_after_s, 5.0)
    run = read_run(disk / "smoke/1/C3/measurement-01.mcap")
    end = _end(run)
    assert run.complete and end["status"] == "invalid" and end["ticks"] < 2000
    assert any(e["kind"] == "fault" and "No space left" in e["reason"] for e in run.events)


def test_fast_session_on_a_filling_disk_ends_with_one_clear_line(small_disk):
    disk = small_disk("230m")
    _fill_when("smoke/1/*/training-01.mcap", disk, 0.0)
    proc = subprocess.run(_cmd(disk, "session", "fast", "--no-announce"), capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    message = proc.stderr.strip().splitlines()[-1]
    if "MiB free" in message:  # refused before a run started
        assert proc.returncode == ExitStatus.REFUSED, proc.stderr
    else:  # the disk filled up under a run: a fault
        assert "No space left on device" in message and "start it again to resume" in message, message
        assert proc.returncode == ExitStatus.FAULT, proc.stderr
    for path in disk.rglob("*.mcap"):  # whatever reached the disk reads
        read_run(path)


@pytest.mark.parametrize("realtime", [False, True], ids=["fast", "realtime"])
def test_disk_filling_at_the_end_of_a_run_is_not_a_completed_run(small_disk, smoke_plan, realtime):
    """The disk fills after the last tick: the run_end flush, the footer or the writer thread's last
    ticks fail. The run and its file say invalid and count only the ticks kept (review of issue 12)."""
    from hoexp.experiment.run import RunSpec, execute_run
    from hoexp.sim.clock import FastClock
    from hoexp.sim.platform import PlatformModel
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.station.realtime import RealTimeClock

    disk = small_disk("2m")
    spec = RunSpec(smoke_plan, "plan text", "0" * 64, "1", "C0", "measurement", 1)
    path = disk / "measurement-01.mcap"
    last = smoke_plan.timing.n_ticks - 1

    def on_tick(s):
        if s.k == last:
            fill(disk)

    clock = RealTimeClock(smoke_plan.timing.tick_rate_hz, speed=8) if realtime else FastClock()
    source = ModelPilotSource(smoke_plan, "C0", k_n=0.0)
    platform = PlatformModel(smoke_plan.platform, smoke_plan.timing.dt_s)
    result = execute_run(spec, path, source, platform, clock=clock, on_tick=on_tick)
    assert result.status == "invalid" and "No space left on device" in result.reason
    assert result.recording_error
    run = read_run(path)
    assert run.complete
    end = run.end_event
    assert end["status"] == "invalid" and "No space left on device" in end["reason"]
    assert end["ticks"] == run.n_ticks == result.ticks < smoke_plan.timing.n_ticks
    assert any(e["kind"] == "fault" and "recording failed" in e.get("reason", "") for e in run.events)
