"""Headless sessions end to end: recordings' content, resume after a kill, safe paths."""

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hoexp.errors import HoexpError
from hoexp.experiment.headless import headless_session
from hoexp.experiment.session import is_consistent, training_done
from hoexp.plan import Training
from hoexp.recording import read_run


@pytest.fixture(scope="module")
def smoke_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    lines = []
    session, _ = headless_session("smoke", "1", str(root), log=lines.append)
    return root, session, lines


def test_smoke_session_records_every_run(smoke_session, smoke_plan):
    root, session, lines = smoke_session
    files = sorted((root / "smoke" / "1").rglob("*.mcap"))
    assert [f.relative_to(root).as_posix() for f in files] == [
        f"smoke/1/{c}/{r}.mcap" for c in ("C0", "C3") for r in ("measurement-01", "measurement-02", "training-01")
    ]
    assert sum("RMS e =" in line for line in lines) == 6
    assert "C0" in session.summary() and "mean RMS e" in session.summary()
    assert (root / "smoke" / "1" / "session.log.jsonl").read_text().count('"event": "run_end"') == 6


def test_recorded_signals_are_consistent(smoke_session, smoke_plan):
    root, _, _ = smoke_session
    run = read_run(root / "smoke/1/C3/measurement-01.mcap")
    s = run.signals
    t = smoke_plan.timing
    assert run.complete and not run.recovered
    assert len(s["t"]) == t.n_ticks
    np.testing.assert_allclose(np.diff(s["t"]), t.dt_s, rtol=1e-9)
    np.testing.assert_array_equal(s["e"], s["f_t"] - s["x"])  # e = f_t - x, to the bit
    assert s["in_window"].sum() == t.n_window and s["in_window"][t.n_run_in] and not s["in_window"][t.n_run_in - 1]
    np.testing.assert_array_equal(s["platform_yaw"][3:], s["setpoint_yaw"][:-3])  # 30 ms lag
    np.testing.assert_allclose(s["setpoint_yaw"], s["x"], rtol=0, atol=1e-9)  # C3: one-to-one motion
    md = run.metadata
    assert md["condition"] == "C3" and md["run_kind"] == "measurement" and md["run_index"] == 1
    assert len(md["plan_sha256"]) == 64 and "name: smoke" in md["plan_yaml"]
    end = run.end_event
    rms = np.sqrt(np.mean(s["e"][s["in_window"]] ** 2))
    assert end["rms_e_deg"] == pytest.approx(rms, rel=1e-12)
    c0 = read_run(root / "smoke/1/C0/measurement-01.mcap").signals
    assert np.all(c0["setpoint_yaw"] == 0) and np.all(c0["platform_rate"] == 0)


def test_same_seed_same_run(smoke_session, tmp_path):
    root, _, _ = smoke_session
    headless_session("smoke", "1", str(tmp_path), log=lambda s: None)
    a = read_run(root / "smoke/1/C0/training-01.mcap").signals
    b = read_run(tmp_path / "smoke/1/C0/training-01.mcap").signals
    np.testing.assert_array_equal(a["u"], b["u"])


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_killed_session_resumes_at_the_interrupted_run(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "hoexp",
        "session",
        "smoke",
        "--subject",
        "1",
        "--recordings",
        str(tmp_path),
        "--clock",
        "realtime",
        "--speed",
        "8",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    target = tmp_path / "smoke/1/C0/measurement-01.mcap"
    deadline = time.monotonic() + 60
    while not (target.exists() and target.stat().st_size > 40_000):
        assert proc.poll() is None, proc.stdout.read().decode()
        assert time.monotonic() < deadline, "the run never started"
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = read_run(target)
    assert killed.recovered and not killed.complete and killed.n_ticks >= 100  # at least the first flushed second
    before = {p: _digest(p) for p in tmp_path.rglob("*.mcap")}

    lines = []
    headless_session("smoke", "1", str(tmp_path), log=lines.append)
    text = "\n".join(lines)
    assert "training-01" in text and "recorded earlier" in text
    assert "measurement-01.mcap was interrupted" in text
    for p, d in before.items():  # nothing recorded is overwritten
        assert _digest(p) == d
    recovered = read_run(target.with_name("measurement-01.recovered.mcap"))
    assert not recovered.recovered and recovered.n_ticks == killed.n_ticks
    redo = read_run(target.with_name("measurement-01-a2.mcap"))
    assert redo.complete and redo.metadata["run_id"] == "measurement-01-a2"
    # The repeated run of the simulated pilot reproduces the one it replaces.
    np.testing.assert_array_equal(redo.signals["u"][: killed.n_ticks], killed.signals["u"])


@pytest.mark.parametrize("subject", ["../../etc", "a/b", ".hidden", "", "x" * 80])
def test_subject_ids_cannot_escape(tmp_path, subject):
    with pytest.raises(HoexpError):
        headless_session("smoke", subject, str(tmp_path), log=lambda s: None)
    assert not any(tmp_path.parent.glob("etc*"))


def test_training_rule():
    rule = Training(min_runs=2, max_runs=5, consistency_runs=3, max_relative_spread=0.1, measurement_runs=5)
    assert not training_done([1.0, 1.0], rule)[0]
    done, why = training_done([2.0, 1.0, 1.02, 1.05], rule)
    assert done and why.startswith("consistent: last 3 RMS errors within 10%")
    assert not is_consistent([2.0, 1.0, 1.5], rule)
    assert training_done([3, 2, 1.5, 1.2, 1.0], rule)[1].startswith("maximum")
