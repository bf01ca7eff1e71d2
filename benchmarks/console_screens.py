"""Screenshots (SVG) of the operator console in every state a session passes through.

    python benchmarks/console_screens.py OUT_FOLDER [--speed 2] [--no-analysis]

Drives the Textual UI with its test harness against real processes on a loopback zenoh
endpoint: the console's ``hoexp platform`` stand-in, a ``hoexp run`` loop process per run
(simulated pilot, real-time clock at ``--speed``) and, unless ``--no-analysis``, a
``hoexp analysis-service``. The plan is the smoke plan with 10.24 s windows and a 3 s break
after every 2 runs (``console_demo.yaml`` in OUT_FOLDER). It writes into OUT_FOLDER:

    01-subject-choice.svg  02-idle.svg  03-running.svg  04-after-run.svg  05-abort.svg
    06-break.svg  07-skip.svg  08-complete.svg

and the recordings under OUT_FOLDER/recordings. ``tests/integration/test_console_tui.py`` runs
the same :func:`drive` and checks each state.
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
STATES = (
    "01-subject-choice",
    "02-idle",
    "03-running",
    "04-after-run",
    "05-abort",
    "06-break",
    "07-skip",
    "08-complete",
)


def demo_plan(folder: Path) -> Path:
    """The smoke plan with 10.24 s windows and a 3 s break every 2 runs, written into `folder`."""
    data = yaml.safe_load((ROOT / "experiment_plans" / "smoke.yaml").read_text())
    data["name"] = "console_demo"
    data["timing"] = {"tick_rate_hz": 100, "measurement_window_s": 10.24, "run_in_s": 2.0, "fade_in_s": 1.0}
    data["session"] = {"break_every_runs": 2, "break_s": 3.0}
    # --speed 2 doubles the platform's rates in wall time: give the stand-in room (as tests/conftest.py's short plan)
    data["platform"] = {"delay_s": 0.030, "rate_limit_deg_s": 200.0, "acc_limit_deg_s2": 5000.0}
    path = Path(folder) / "console_demo.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def until(pilot, condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {timeout_s} s for {what}")
        await pilot.pause(0.1)


def wait_listening(proc: subprocess.Popen, port: int, log_path: Path, timeout_s: float = 60.0) -> None:
    """Return once `proc` accepts TCP connections on loopback `port`; RuntimeError naming its log
    if it exits or `timeout_s` passes first."""
    deadline = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"the analysis service exited ({proc.returncode}): {log_path.read_text()[-2000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        if time.monotonic() > deadline:
            raise RuntimeError(f"the analysis service did not listen on {port} within {timeout_s:g} s: {log_path}")
        time.sleep(0.05)


async def _type(pilot, text: str) -> None:
    for ch in text:
        await pilot.press("space" if ch == " " else ch)


def drive(out: Path, *, recordings: Path | None = None, speed: float = 2.0, analysis: bool = True, log=print) -> dict:
    """Run a whole demo session through the UI, saving a screenshot per state; returns what was seen.

    The session is recorded under `recordings` (default ``OUT/recordings``), which must not hold
    the demo's session already (it would resume it instead of showing every state)."""
    from hoexp.console.tui import ConsoleApp
    from hoexp.plan import load_plan

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan_path = demo_plan(out)
    plan = load_plan(plan_path)
    recordings = Path(recordings or out / "recordings")
    if (recordings / plan.name).exists():
        raise SystemExit(f"{recordings / plan.name} exists already: remove it or give another folder")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    service = None
    if analysis:
        recordings.mkdir(parents=True, exist_ok=True)  # the service refuses a root that does not exist
        service_log = out / "analysis-service.log"
        with service_log.open("w") as log_file:
            service = subprocess.Popen(
                [sys.executable, "-m", "hoexp", "analysis-service", "--recordings", str(recordings)]
                + ["--out", str(out / "analysis"), "--endpoint", endpoint, "--no-catch-up"],
                stdout=log_file,
                stderr=subprocess.STDOUT,
            )
        wait_listening(service, port, service_log)  # it is the router: the console connects to it
    loop_args = ["--clock", "realtime", "--speed", str(speed), "--platform", "zenoh", "--pilot", "model"]
    app = ConsoleApp(plan_path, plan, None, recordings, endpoint, "lab", loop_args)
    seen: dict = {}

    def shot(name: str) -> None:
        app.save_screenshot(filename=f"{name}.svg", path=str(out))
        log(f"  {name}.svg")

    run_s = plan.timing.n_ticks * plan.timing.dt_s / speed

    async def session() -> None:
        async with app.run_test(size=(160, 50)) as pilot:
            await pilot.pause()
            shot("01-subject-choice")
            await pilot.press("enter")  # subject 1 (C0 then C3)
            await until(pilot, lambda: app.ctl is not None and app.ctl.platform_alive, 90, "the platform")
            await pilot.press("d")  # the subject's details
            await pilot.pause()
            for value in ("34", "right", "no flight experience", "vision=corrected", "demo subject"):
                await _type(pilot, value)
                await pilot.press("enter")
            await pilot.press("n")
            await pilot.pause()
            await _type(pilot, "subject seated, stick adjusted")
            await pilot.press("enter")
            if analysis:
                try:
                    await until(pilot, lambda: app.ctl.health.analysis_alive, 20, "the analysis service's token")
                except TimeoutError as exc:
                    alive = "running" if service.poll() is None else f"exited ({service.returncode})"
                    raise TimeoutError(
                        f"{exc}; the service {alive}, its log: {service_log.read_text()[-2000:]}"
                    ) from None
            await pilot.pause(0.5)
            seen["details"] = dict(app.ctl.details)
            shot("02-idle")

            await pilot.press("s")  # C0 training-01
            await until(
                pilot,
                lambda: (
                    app.ctl.status.get("state") == "running" and app.ctl.status["t"] > 7 and len(app.ctl.trace) > 30
                ),
                60,
                "a running run with its trace",
            )
            seen["running"] = dict(app.ctl.status)
            shot("03-running")
            await until(pilot, lambda: not app.ctl.running and app.ctl.last is not None, run_s + 60, "the run's end")
            await pilot.pause(0.5)
            seen["after_run"] = dict(app.ctl.last)
            shot("04-after-run")

            await pilot.press("s")  # C0 measurement-01, aborted while its process starts
            await pilot.press("a")  # stops at once, then asks why
            await pilot.pause()
            app.screen.query_one("#line").value = "subject sneezed"  # typed at once: the process is still starting
            await pilot.press("enter")
            await until(pilot, lambda: not app.ctl.running, 30, "the aborted run's end")
            await pilot.pause(0.5)
            seen["abort"] = dict(app.ctl.last)
            seen["abort_status"] = app.ctl.run_text()
            seen["break_due"] = app.ctl.break_due
            shot("05-abort")

            await pilot.press("b")  # the break (due after 2 runs)
            await pilot.pause(1.0)
            seen["break"] = app.ctl.break_text()
            shot("06-break")
            await until(pilot, lambda: app.ctl.break_left_s() is None, 10, "the break's end")

            await pilot.press("k")  # skip C0 measurement-01 (its aborted attempt is kept)
            await pilot.pause()
            await _type(pilot, "demo: slot skipped")
            await pilot.press("enter")
            await pilot.pause(0.5)
            seen["skip_next"] = app.next_run.run_id if app.next_run else None
            shot("07-skip")

            while app.next_run is not None:  # the rest of the session
                await pilot.press("s")
                await until(pilot, lambda: app.ctl.running, 10, "a run to start")
                await until(pilot, lambda: not app.ctl.running, run_s + 60, "the run's end")
                await pilot.pause(0.5)
            await pilot.pause(3.0 if analysis else 0.5)  # the last analysis result arrives
            seen["analysis"] = app.ctl.health.analysis_lines(10)
            seen["progress"] = app.progress_rows
            shot("08-complete")
            await pilot.press("q")

    try:
        asyncio.run(session())
    finally:
        if app.ctl is not None and app.ctl.zsession is not None:
            try:
                app.ctl.close()
            except Exception:  # noqa: BLE001  (closed by 'q' already)
                pass
        if service is not None:
            service.terminate()
            service.wait(timeout=20)
    seen["session_dir"] = recordings / plan.name / "1"
    return seen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="folder for the SVG screenshots (and the demo's recordings)")
    ap.add_argument("--speed", type=float, default=2.0, help="real-time factor of the runs (default: 2)")
    ap.add_argument("--no-analysis", action="store_true", help="without a running analysis service")
    args = ap.parse_args()
    print(f"console screenshots into {args.out}:")
    drive(Path(args.out), speed=args.speed, analysis=not args.no_analysis)
    return 0


if __name__ == "__main__":
    sys.exit(main())
