"""The session display as real processes on loopback: `hoexp display` (SDL dummy driver) stays up
while two real-time `hoexp run --display session` runs of the smoke plan go by; each run's MCAP
holds the display's frame reports, its JSON the frame figures; screenshots of every screen."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, free_port
from support import record_timing, wait_until
from test_interfaces import _capture, check_message

from hoexp.errors import ExitStatus
from hoexp.recording.reader import read_run

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
SPEED = "4"  # the smoke plan's 22.5 s runs in 5.6 s


def _env():
    import os

    return {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "PYTHONPATH": str(ROOT)}


def _start_display(endpoint, shots):
    cmd = [sys.executable, "-m", "hoexp", "display", "smoke", "--windowed", "--size", "640x480", "--refresh-hz", "60"]
    cmd += ["--screenshot-dir", str(shots), "--endpoint", endpoint]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env())
    lines, deadline = [], time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "display ready" in line:
            return proc
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError("no 'display ready': " + "".join(lines))


def _run(endpoint, rec, kind, index, *extra, timeout=120):
    cmd = [sys.executable, "-m", "hoexp", "run", "smoke", "--subject", "1", "--condition", "C0", "--kind", kind]
    cmd += ["--index", str(index), "--recordings", str(rec), "--platform", "model", "--display", "session"]
    cmd += ["--speed", SPEED, "--countdown-s", "0.5", "--endpoint", endpoint, *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=_env())


def test_one_display_process_serves_two_runs_and_their_recordings_hold_its_frames(tmp_path):
    from hoexp.station.transport import open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(endpoint)  # the test is the router (as the console is), and watches every key
    got, sub = _capture(router)
    shots, rec = tmp_path / "shots", tmp_path / "rec"
    display = _start_display(endpoint, shots)
    pid = display.pid
    try:
        outs = []
        for kind, index in (("training", 1), ("measurement", 1)):
            done = _run(endpoint, rec, kind, index)
            assert done.returncode == 0, done.stdout + done.stderr
            outs.append(json.loads(done.stdout.strip().splitlines()[-1]))
            assert display.poll() is None and display.pid == pid  # the same process, never restarted
        # a malformed screen, values of the wrong size and non-finite values: dropped, counted, no crash
        router.put("hoexp/lab/display/screen", json.dumps({"screen": "disco"}), encoding="application/json")
        router.put("hoexp/lab/display/values", b"\x00" * 7)
        router.put("hoexp/lab/display/values", b"\x00" * 16 + b"\xff" * 32)
        router.put("hoexp/lab/display/screen", json.dumps({"screen": "break", "seconds": 1, "title": "Break"}))

        # the break screen, sent last, is drawn (and shot) once the messages before it were handled; after its
        # 1 s the display goes back to waiting (shot too)
        def after_break() -> bool:
            names = sorted(p.name for p in shots.glob("*.png"))
            breaks = [n for n in names if n.endswith("-break.png")]
            return display.poll() is not None or bool(breaks and [n for n in names if n > breaks[-1]])

        wait_until(after_break, 60, "the break screen's shot and the waiting screen after it")
        assert display.poll() is None
    finally:
        display.terminate()
        log = display.communicate(timeout=20)[0]
        sub.undeclare()
        router.close()
    assert display.returncode == 0, log
    assert log.count("dropped a message") == 3 and "display screen: screen" in log, log
    for out in outs:
        assert out["status"] == "completed", out
        fig = out["display_frames"]
        run = read_run(out["path"])
        frames = run.frames
        k = frames["k"][frames["k"] >= 0]
        assert len(k) == fig["frames"] > 100 and np.all(np.diff(k) >= 0) and np.count_nonzero(np.diff(k)) > 100
        assert k[0] < 0.05 * run.n_ticks and k[-1] > 0.95 * run.n_ticks  # the frames cover the run
        assert np.all(frames["flip_ns"][frames["k"] >= 0] > frames["published_ns"][frames["k"] >= 0])
        assert run.end_event["display_frames"] == pytest.approx(fig, nan_ok=True)
        # bounded counts, not speed goals (those are benchmarks/suite_timings.py's): at 60 Hz, at most 10 %
        # of the frame intervals longer than 1.5 periods; the lag figures are ordered and finite
        assert fig["dropped_frames"] <= 0.1 * fig["frames"], fig
        assert fig["interval_median_ms"] > 0 and fig["lag_median_ms"] <= fig["lag_p95_ms"] <= fig["lag_max_ms"] < np.inf
        record_timing("display_interval_median_s", fig["interval_median_ms"] / 1e3, 0.025)
        record_timing("display_lag_max_s", fig["lag_max_ms"] / 1e3, 1.0)
        assert set(fig) == {"frames", "interval_median_ms", "interval_max_ms", "dropped_frames", "lag_median_ms",
                            "lag_p95_ms", "lag_max_ms"}  # fmt: skip
    names = sorted(p.name for p in shots.glob("*.png"))
    for screen in ("waiting", "countdown", "tracking", "feedback", "break"):
        assert any(n.endswith(f"-{screen}.png") for n in names), names
    assert len(names) >= 10  # waiting, then countdown/tracking/feedback/waiting per run, then break/waiting
    seen = {}
    for key, enc, payload in got:
        if key.startswith("display/") and enc.endswith(("/1",)):
            seen.setdefault(key, []).append(check_message(key, enc, payload))
    assert set(seen) == {"display/screen", "display/values", "display/frame"}
    screens = [m["screen"] for m in seen["display/screen"]]
    assert screens == ["countdown", "tracking", "feedback"] * 2, screens
    feedback = [m for m in seen["display/screen"] if m["screen"] == "feedback"]
    assert [m["history_labels"] for m in feedback] == [[], ["T1"]]  # the measurement run's bars: T1, now
    assert len(feedback[1]["history"]) == 1 and feedback[1]["title"] == "C0 measurement 1"


def test_a_session_run_without_the_display_is_refused_in_one_line(tmp_path):
    done = _run(f"tcp/127.0.0.1:{free_port()}", tmp_path / "rec", "training", 1, timeout=60)
    assert done.returncode == ExitStatus.REFUSED, done.stdout + done.stderr
    assert "no participant display is alive" in done.stderr and "hoexp display PLAN" in done.stderr
    assert "Traceback" not in done.stderr
    assert not list((tmp_path / "rec").rglob("*.mcap"))


def test_a_display_that_dies_mid_run_makes_the_run_invalid(tmp_path):
    from hoexp.station.transport import open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(endpoint)
    got, sub = _capture(router)
    display = _start_display(endpoint, tmp_path / "shots")
    cmd = [sys.executable, "-m", "hoexp", "run", "smoke", "--subject", "1", "--condition", "C0", "--kind", "training"]
    cmd += ["--index", "1", "--recordings", str(tmp_path / "rec"), "--platform", "model", "--display", "session"]
    cmd += ["--speed", SPEED, "--countdown-s", "0.2", "--endpoint", endpoint]
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        deadline = time.monotonic() + 60
        while not any(k == "loop/status" for k, _, _ in list(got)) and time.monotonic() < deadline:
            time.sleep(0.05)
        display.kill()  # no goodbye: zenoh drops its liveliness token when the connection breaks
        out, err = run.communicate(timeout=60)
    finally:
        display.kill()
        display.wait(10)
        run.kill()
        sub.undeclare()
        router.close()
    assert run.returncode == 3, out + err
    result = json.loads(out.strip().splitlines()[-1])
    assert result["status"] == "invalid" and "display process (hoexp display) vanished" in result["reason"]
    assert read_run(result["path"]).end_event["status"] == "invalid"


def test_the_break_screen_counts_down_whatever_its_subtitle(tmp_path):
    """The console's break message (with a subtitle) on a real DisplayProcess and zenoh session: the
    frames drawn 61.5 s apart show 1:30 and then 0:29 left, as PrimaryFlightDisplay draws them."""
    import pygame

    from hoexp.plan.window import WindowSettings
    from hoexp.station.display_process import DisplayProcess
    from hoexp.station.pfd import PrimaryFlightDisplay
    from hoexp.station.transport import open_session

    session = open_session(f"tcp/127.0.0.1:{free_port()}")
    display = DisplayProcess(session, "lab", WindowSettings(size_px=(640, 480)), log=lambda line: None)
    try:
        subtitle = "relax; the next run starts after the break"  # what ConsoleController.start_break sends
        message = {"screen": "break", "title": "Break", "subtitle": subtitle, "seconds": 90}
        session.put("hoexp/lab/display/screen", json.dumps(message))
        deadline = time.monotonic() + 10
        while (display._pending is None or display._pending.screen != "break") and time.monotonic() < deadline:
            display.draw_frame()
            time.sleep(0.02)
        frames = []
        for now in (1000.0, 1061.5):
            assert display.draw_frame(now=now).k == -1
            frames.append(pygame.surfarray.array3d(display.surface).copy())
        assert display.screen.screen == "break"
        reference = PrimaryFlightDisplay("compensatory", 10.0, size=(640, 480))
        for frame, left in zip(frames, (90.0, 28.5)):
            reference.draw_break(left, "Break", subtitle)
            assert np.array_equal(frame, pygame.surfarray.array3d(reference.surface)), left
        assert not np.array_equal(frames[0], frames[1])
        display.draw_frame(now=1091.0)  # the break is over: back to waiting by itself
        assert display.screen.screen == "waiting"
    finally:
        display.close()
        session.close()
