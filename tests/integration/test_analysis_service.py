"""The analysis service as its own process: a run recorded while it runs is summarised over zenoh."""

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import free_port
from support import record_timing, token_seen, wait_until

from hoexp.experiment.headless import headless_session
from hoexp.station.sessions import announcer
from hoexp.station.transport import key, open_session

ALIVE = key("lab", "analysis", "alive")


@pytest.fixture()
def endpoint():
    return f"tcp/127.0.0.1:{free_port()}"


def _start_service(endpoint, out, recordings, *extra):
    Path(recordings).mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hoexp",
            "analysis-service",
            "--out",
            str(out),
            "--recordings",
            str(recordings),
            "--endpoint",
            endpoint,
            "--grid",
            "n_a=1-4,n_be=1-4,n_ke=0-9,n_bx=0-3,n_kx=0-6",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines = []
    while len(lines) < 3 and not any("analysis service ready" in line for line in lines):
        lines.append(proc.stdout.readline())  # the catch-up line (if any), then ready
    assert "analysis service ready" in lines[-1], "".join(lines) + (
        proc.stdout.read() if proc.poll() is not None else ""
    )
    return proc


def test_service_summarises_a_recorded_run_within_seconds(tmp_path, endpoint):
    proc = _start_service(endpoint, tmp_path / "live", tmp_path / "rec")
    try:
        listener = open_session(endpoint)
        summaries, errors, closed_at = [], [], {}
        got = threading.Event()

        def on_summary(sample):
            summaries.append((time.monotonic(), json.loads(sample.payload.to_bytes())))
            got.set()

        listener.declare_subscriber(key("lab", "analysis", "summary"), on_summary)
        listener.declare_subscriber(key("lab", "analysis", "error"), lambda s: errors.append(s.payload.to_bytes()))
        announce = announcer("lab", endpoint)

        def on_closed(result, spec):
            closed_at[spec.run_id] = time.monotonic()
            announce(result, spec)

        for session in (listener, announce.session):  # the three sessions are connected
            wait_until(
                lambda s=session: token_seen(s, ALIVE), 60, "the analysis service's token at the test's sessions"
            )
        headless_session("smoke", "1", str(tmp_path / "rec"), on_run_closed=on_closed, log=lambda s: None)
        deadline = time.monotonic() + 60
        while len(summaries) < 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not errors
        assert len(summaries) == 4  # the measurement runs only
        t_first, first = summaries[0]
        assert first["condition"] == "C0" and first["run_id"] == "measurement-01"
        assert first["n_models"] == 4 * 4 * 10 * 4 * 7  # the full Cartesian grid, as the paper counts
        record_timing("live_summary_after_run_closed_s", t_first - closed_at["measurement-01"], 15.0)
        c3 = [s for _, s in summaries if s["condition"] == "C3"]
        assert all(any(sel["has_output_response"] for sel in s["selected"]) for s in c3)
        runs = sorted((tmp_path / "live" / "runs").glob("*.json"))
        assert len(runs) == 4 and (tmp_path / "live" / "runs.csv").is_file()
        assert (tmp_path / "live" / "fig6a_output_response.png").is_file()

        # A truncated file gets an error event; the service carries on.
        bad = tmp_path / "rec" / "smoke" / "1" / "C0" / "measurement-01.mcap"
        cut = tmp_path / "rec" / "cut.mcap"
        cut.write_bytes(bad.read_bytes()[:300])
        from hoexp.station.transport import publish_json

        publish_json(
            announce.session,
            key("lab", "recording", "closed"),
            {"path": str(cut), "run_kind": "measurement", "status": "completed"},
        )
        deadline = time.monotonic() + 20
        while not errors and time.monotonic() < deadline:
            time.sleep(0.1)
        assert errors and "cut.mcap" in json.loads(errors[0])["error"]
        assert proc.poll() is None
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_service_is_confined_to_its_recordings_and_survives_bad_messages(tmp_path, endpoint):
    """Issue 12's probes: paths out of the root, special files, forged files, wrong JSON."""
    import os

    import zenoh

    rec, outside = tmp_path / "rec", tmp_path / "outside"
    headless_session("smoke", "1", str(rec), log=lambda s: None)
    good = rec / "smoke" / "1" / "C0" / "measurement-01.mcap"
    outside.mkdir()
    forged = outside / "forged.mcap"  # a real recording, but outside the root
    forged.write_bytes(good.read_bytes())
    os.mkfifo(rec / "fifo.mcap")
    (rec / "etc.mcap").symlink_to("/etc/passwd")
    (rec / "out.mcap").symlink_to(forged)
    proc = _start_service(endpoint, tmp_path / "live", rec, "--no-catch-up")
    listener = open_session(endpoint)
    try:
        errors, summaries = [], []
        listener.declare_subscriber(
            key("lab", "analysis", "error"), lambda s: errors.append(json.loads(s.payload.to_bytes()))
        )
        listener.declare_subscriber(key("lab", "analysis", "summary"), lambda s: summaries.append(s))
        wait_until(lambda: token_seen(listener, ALIVE), 60, "the analysis service's token at the test's session")
        topic = key("lab", "recording", "closed")
        probes = [
            {"path": "../../../../etc/passwd"},
            {"path": "/etc/passwd"},
            {"path": "/etc/no-such-file.mcap"},
            {"path": "/proc/self/environ"},
            {"path": str(forged)},
            {"path": "fifo.mcap"},
            {"path": "etc.mcap"},
            {"path": "out.mcap"},
            {"path": 42},
        ]
        block = zenoh.CongestionControl.BLOCK  # what publish_json does: the 70 KiB one must not crowd out the next
        for note in probes:
            listener.put(topic, json.dumps(note).encode(), congestion_control=block)
        for raw in (b"[1, 2, 3]", b'"a string"', b"\xff\xfe", b"{" * 10, b"{" + b" " * (70 * 1024) + b"}"):
            listener.put(topic, raw, congestion_control=block)
        listener.put(topic, json.dumps({"path": str(good)}).encode(), congestion_control=block)  # a real one last
        deadline = time.monotonic() + 90
        while (len(errors) < len(probes) + 5 or not summaries) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stdout.read()
        files = [json.loads(s.payload.to_bytes())["file"] for s in summaries]
        assert len(summaries) == 1, (files, errors)  # the real recording, after all the bad ones
        assert len(errors) == len(probes) + 5 and not (tmp_path / "live" / "runs" / "forged.json").exists()
        text = "\n".join(e["error"] for e in errors)
        assert "root:" not in text and "PATH=" not in text  # nothing of /etc/passwd or the environment
        by_path = {e["path"]: e["error"] for e in errors if e["path"]}
        assert "outside the recordings folder" in by_path["/etc/passwd"]
        assert by_path["/etc/passwd"].replace("/etc/passwd", "X") == by_path["/etc/no-such-file.mcap"].replace(
            "/etc/no-such-file.mcap", "X"
        )  # existing or not outside the root: the same answer
        for p in (str(forged), "etc.mcap", "out.mcap", "../../../../etc/passwd"):
            assert "outside the recordings folder" in by_path[p], by_path[p]
        assert "not a regular file" in by_path["fifo.mcap"]
        assert sum("bad announcement" in e["error"] for e in errors) == 6  # 42 + the five raw payloads
        assert any("larger than" in e["error"] for e in errors)
    finally:
        listener.close()
        proc.terminate()
        proc.wait(timeout=20)


def test_a_missing_recordings_root_is_refused_not_created(tmp_path):
    missing = tmp_path / "recordigns"  # a typo
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "analysis-service",
            "--out",
            str(tmp_path / "live"),
            "--recordings",
            str(missing),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f"--recordings {missing}: no such folder" in proc.stderr and not missing.exists()
