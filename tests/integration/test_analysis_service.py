"""The analysis service as its own process: a run recorded while it runs is summarised over zenoh."""

import json
import subprocess
import sys
import threading
import time

import pytest
from conftest import free_port

from hoexp.experiment.headless import headless_session
from hoexp.station.sessions import announcer
from hoexp.station.transport import key, open_session


@pytest.fixture()
def endpoint():
    return f"tcp/127.0.0.1:{free_port()}"


def _start_service(endpoint, out):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hoexp",
            "analysis-service",
            "--out",
            str(out),
            "--endpoint",
            endpoint,
            "--grid",
            "n_a=1-4,n_be=1-4,n_ke=0-9,n_bx=0-3,n_kx=0-6",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline()
    assert "analysis service ready" in line, line + (proc.stdout.read() if proc.poll() is not None else "")
    return proc


def test_service_summarises_a_recorded_run_within_seconds(tmp_path, endpoint):
    proc = _start_service(endpoint, tmp_path / "live")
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

        time.sleep(1.0)  # let the three sessions connect
        headless_session("smoke", "1", str(tmp_path / "rec"), on_run_closed=on_closed, log=lambda s: None)
        deadline = time.monotonic() + 60
        while len(summaries) < 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not errors
        assert len(summaries) == 4  # the measurement runs only
        t_first, first = summaries[0]
        assert first["condition"] == "C0" and first["run_id"] == "measurement-01"
        assert first["n_models"] == 4 * 4 * 10 * 4 * 7  # the full Cartesian grid, as the paper counts
        assert t_first - closed_at["measurement-01"] < 15.0
        c3 = [s for _, s in summaries if s["condition"] == "C3"]
        assert all(any(sel["has_output_response"] for sel in s["selected"]) for s in c3)
        runs = sorted((tmp_path / "live" / "runs").glob("*.json"))
        assert len(runs) == 4 and (tmp_path / "live" / "runs.csv").is_file()
        assert (tmp_path / "live" / "fig6a_output_response.png").is_file()

        # A truncated file gets an error event; the service carries on.
        bad = tmp_path / "rec" / "smoke" / "1" / "C0" / "measurement-01.mcap"
        cut = tmp_path / "cut.mcap"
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
