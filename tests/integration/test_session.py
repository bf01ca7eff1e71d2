"""Headless sessions end to end: recordings' content, resume after a kill, safe paths."""

import hashlib
import json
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
        "2",  # a run lasts ~12 s: the session is surely still recording while the checks below start processes
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)

    def in_progress(other_than=None):  # a file being written, past its first flushed second
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, "no run started"
            for path in tmp_path.rglob("*.mcap"):
                if path != other_than and path.stat().st_size > 40_000 and not read_run(path).complete:
                    return path
            time.sleep(0.02)

    first = in_progress()
    # While it records, a second session for the same subject is refused, naming the holder, and
    # nobody "recovers" the file in progress.
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert second.returncode != 0 and "Traceback" not in second.stderr
    assert f"process {proc.pid}" in second.stderr and "in use" in second.stderr, second.stderr
    refused = subprocess.run(
        [sys.executable, "-m", "hoexp", "recover", str(first)], capture_output=True, text=True, timeout=60
    )
    assert proc.poll() is None, "the session ended before the checks; they test nothing"
    assert refused.returncode != 0 and "still recording" in refused.stderr, refused.stderr
    assert not list(tmp_path.rglob("*.recovered.mcap"))
    target = in_progress(other_than=first)  # the next run's: `first` is then one recorded earlier
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    journal = [json.loads(line) for line in (tmp_path / "smoke/1/session.log.jsonl").read_text().splitlines()]
    assert {entry["pid"] for entry in journal} == {proc.pid}  # the refused session wrote nothing
    killed = read_run(target)
    assert killed.recovered and not killed.complete and killed.n_ticks >= 100  # at least the first flushed second
    before = {p: _digest(p) for p in tmp_path.rglob("*.mcap")}
    earlier: dict[str, list[str]] = {}  # condition -> its completed runs, training first, as the session lists them
    for p in sorted(tmp_path.rglob("*.mcap"), key=lambda p: (p.parent.name, not p.stem.startswith("training"), p.stem)):
        if p != target and read_run(p).complete:
            earlier.setdefault(p.parent.name, []).append(p.stem)
    assert first.stem in earlier.get(first.parent.name, []), earlier

    lines = []
    headless_session("smoke", "1", str(tmp_path), log=lines.append)
    text = "\n".join(lines)
    for condition, runs in earlier.items():
        assert f"  {condition} recorded earlier: {', '.join(runs)}" in text, text
    assert f"{target.name} was interrupted" in text
    for p, d in before.items():  # nothing recorded is overwritten
        assert _digest(p) == d
    recovered = read_run(target.with_name(f"{target.stem}.recovered.mcap"))
    assert not recovered.recovered and recovered.n_ticks == killed.n_ticks
    redo = read_run(target.with_name(f"{target.stem}-a2.mcap"))
    assert redo.complete and redo.metadata["run_id"] == f"{target.stem}-a2"
    # The repeat of the simulated pilot draws a new remnant (a new seed, recorded), not a copy.
    assert redo.metadata["seed"] != killed.metadata["seed"]
    start = next(e for e in redo.events if e["kind"] == "run_start")
    assert start["seed"] == redo.metadata["seed"] and start["attempt"] == 2
    assert not np.array_equal(redo.signals["u"][: killed.n_ticks], killed.signals["u"])


@pytest.mark.parametrize("subject", ["../../etc", "a/b", ".hidden", "", "x" * 80])
def test_subject_ids_cannot_escape(tmp_path, subject):
    with pytest.raises(HoexpError):
        headless_session("smoke", subject, str(tmp_path), log=lambda s: None)
    assert not any(tmp_path.parent.glob("etc*"))


def test_a_repeat_draws_a_new_seed_and_a_first_attempt_keeps_its_seed(smoke_plan):
    import hashlib

    from hoexp.experiment.run import RunSpec

    def spec(attempt):
        return RunSpec(smoke_plan, "", "", "1", "C3", "measurement", 2, attempt=attempt)

    # the seed a first attempt always had (before repeats drew their own): recordings stay reproducible
    digest = hashlib.sha256(f"{smoke_plan.name}/1/C3/measurement/2".encode()).digest()[:8]
    assert spec(1).seed == (int.from_bytes(digest, "little") ^ smoke_plan.seed) % 2**63
    seeds = [spec(a).seed for a in (1, 2, 3)]
    assert len(set(seeds)) == 3 and all(0 <= s < 2**63 for s in seeds)
    assert spec(2).seed == spec(2).seed and spec(2).info()["seed"] == seeds[1]


def test_training_rule():
    rule = Training(min_runs=2, max_runs=5, consistency_runs=3, max_relative_spread=0.1, measurement_runs=5)
    assert not training_done([1.0, 1.0], rule)[0]
    assert training_done([1.0, 1.0], rule)[1] == "not yet consistent"
    assert training_done([], rule) == (False, "no completed run yet")  # no verdict before the first run
    done, why = training_done([2.0, 1.0, 1.02, 1.05], rule)
    assert done and why.startswith("consistent: last 3 RMS errors within 10%")
    assert not is_consistent([2.0, 1.0, 1.5], rule)
    assert training_done([3, 2, 1.5, 1.2, 1.0], rule)[1].startswith("maximum")


def test_a_recovered_copy_never_hides_a_complete_recording(smoke_session, tmp_path):
    """The issue-12 case: a copy recovered (wrongly) from a file in progress beside the finished file."""
    import shutil

    from hoexp.recording import expand_paths, recover
    from hoexp.reports.report import measurement_runs

    root, _, _ = smoke_session
    folder = tmp_path / "smoke/1/C0"
    folder.mkdir(parents=True)
    for name in ("measurement-01", "measurement-02"):
        shutil.copy(root / f"smoke/1/C0/{name}.mcap", folder / f"{name}.mcap")
    complete, cut = folder / "measurement-01.mcap", folder / "measurement-02.mcap"
    partial = tmp_path / "partial.mcap"
    partial.write_bytes(complete.read_bytes()[: complete.stat().st_size // 2])
    recover(partial, folder / "measurement-01.recovered.mcap")  # a stale copy beside the complete original
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])  # an interrupted original ...
    recover(cut)  # ... and its recovered copy
    assert expand_paths(tmp_path / "smoke") == [
        folder / "measurement-01.mcap",
        folder / "measurement-02.recovered.mcap",
    ]
    keep, skipped = measurement_runs(tmp_path / "smoke")
    assert keep == [complete]
    assert [(p.name, "recovered copy" in why) for p, why in skipped] == [("measurement-02.recovered.mcap", True)]


def test_progress_recovers_killed_files_only_under_the_lock(smoke_session, tmp_path, smoke_plan):
    import shutil

    from hoexp.experiment.session import session_progress
    from hoexp.experiment.session_runner import Session

    root, _, _ = smoke_session
    shutil.copytree(root / "smoke", tmp_path / "smoke")
    cut = tmp_path / "smoke/1/C0/measurement-02.mcap"
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    session_progress(smoke_plan, "1", tmp_path)  # a reader (the loop's feedback screen, a viewer)
    assert not cut.with_name("measurement-02.recovered.mcap").exists()
    text = (root.parent / "unused").as_posix()  # any plan text; the session is not run
    with Session(
        smoke_plan, text, "0" * 64, "1", tmp_path, make_source=None, make_platform=None, make_clock=None, log=print
    ) as session:
        session.lock.acquire()
        _, nxt = session.progress()
    assert cut.with_name("measurement-02.recovered.mcap").exists()
    assert (nxt.condition, nxt.run_id) == ("C0", "measurement-02-a2")
