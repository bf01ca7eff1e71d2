"""The operator console driven through its Textual UI and its controller against real processes
(``hoexp platform``, ``hoexp run``, ``hoexp analysis-service`` on loopback zenoh): every state of a
session, with an SVG screenshot of each (into $HOEXP_CONSOLE_SCREENS if set, else tmp_path)."""

import asyncio
import json
import os
import sys
from pathlib import Path

import pytest
from conftest import PLANS, ROOT, free_port
from support import wait_until

from hoexp.console.controller import ConsoleController
from hoexp.console.tui import ConsoleApp
from hoexp.errors import HoexpError
from hoexp.experiment.session import session_progress, skip_slot
from hoexp.plan import Training, load_plan

sys.path.insert(0, str(ROOT / "benchmarks"))
import console_screens  # noqa: E402


def _journal(session_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (session_dir / "session.log.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_a_session_through_the_ui_in_every_state(tmp_path):
    out = Path(os.environ.get("HOEXP_CONSOLE_SCREENS") or tmp_path / "screens")
    seen = console_screens.drive(out, recordings=tmp_path / "recordings", speed=2.0, log=lambda m: None)
    for name in console_screens.STATES:
        svg = (out / f"{name}.svg").read_text()
        assert svg.startswith("<svg") and "hoexp&#160;console" in svg, name
    assert "subject&#160;1" in (out / "01-subject-choice.svg").read_text()
    assert seen["details"]["fields"] == {
        "age": "34",
        "handedness": "right",
        "experience": "no flight experience",
        "vision": "corrected",
    }
    assert seen["running"]["state"] == "running" and seen["running"]["max_lateness_ms"] is not None
    assert seen["after_run"]["status"] == "completed" and seen["after_run"]["run_id"] == "training-01"
    assert seen["abort"]["status"] == "aborted" and seen["abort"]["reason"] == (
        "aborted by the operator before the run began: subject sneezed"
    )
    assert seen["abort_status"].startswith("idle | last C0 measurement-01")  # not stuck at 'starting'
    assert seen["break_due"] and seen["break"].startswith("BREAK 0:0")
    assert seen["skip_next"] == "measurement-02"
    c0, c3 = seen["progress"]
    assert c0.skipped == ["measurement-01"] and len(c0.measurement_rms) == 1 and len(c3.measurement_rms) == 2
    assert any(line.startswith("ok C3 measurement-0") for line in seen["analysis"]), seen["analysis"]
    events = _journal(seen["session_dir"])
    kinds = [e["event"] for e in events]
    for kind in ("subject_details", "operator_note", "operator_abort", "break_start", "break_end", "operator_skip"):
        assert kind in kinds, kind
    abort = next(e for e in events if e["event"] == "operator_abort")  # at the key, before the reason
    why = next(e for e in events if e["event"] == "operator_abort_reason")
    assert abort["run_id"] == why["run_id"] == "measurement-01" and why["reason"] == "subject sneezed"
    assert json.loads((seen["session_dir"] / "subject.json").read_text())["notes"] == "demo subject"
    svg = (out / "08-complete.svg").read_text()
    assert "session&#160;complete" in svg and "[red]" not in svg


def _catches_sigterm(pid: int) -> bool:
    """Whether process `pid` has a SIGTERM handler installed (bit 15 of SigCgt in /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught, 16) >> (15 - 1) & 1)


def test_an_abort_while_the_loop_process_starts_is_an_abort(tmp_path):
    """Two aborts of a starting run: one at once (the interpreter is still starting: SIGTERM's default
    action kills it), one as soon as the loop process has its SIGTERM handler (the real-time clock keeps
    the run going for 22 s, so the abort cannot come after its end on a fast machine)."""
    plan_path = PLANS / "smoke.yaml"
    ctl = ConsoleController(
        plan_path,
        load_plan(plan_path),
        "1",
        tmp_path,
        endpoint=f"tcp/127.0.0.1:{free_port()}",
        loop_args=["--clock", "realtime", "--platform", "model", "--pilot", "model"],
    )
    try:
        _, nxt = ctl.progress()
        for when in ("at once", "with its handler"):
            ctl.start_run(nxt)
            assert ctl.run_text().startswith("starting C0 training-01")
            if when == "with its handler":
                wait_until(lambda: _catches_sigterm(ctl.loop_proc.pid), 60, "the loop process's SIGTERM handler")
            assert ctl.abort(f"test {when}")
            res = ctl.wait_run()
            assert res["status"] == "aborted" and f"test {when}" in res["reason"], res
            assert ctl.run_text().startswith("idle | last C0 training-01") and "[aborted]" in ctl.run_text()
        assert not ctl.abort("nothing runs")
    finally:
        ctl.close()
    events = _journal(ctl.session_dir)
    ends = [e for e in events if e["event"] == "run_end"]
    assert [e["status"] for e in ends] == ["aborted", "aborted"] and not {"run_failed", "run_refused"} & {
        e["event"] for e in events
    }


def test_end_of_session_and_a_refused_skip_are_shown_and_journaled(tmp_path):
    plan_path = PLANS / "smoke.yaml"
    app = ConsoleApp(
        plan_path, load_plan(plan_path), "2", tmp_path, f"tcp/127.0.0.1:{free_port()}", "lab", [], start_platform=False
    )

    async def drive():
        async with app.run_test(size=(160, 50)) as pilot:
            await pilot.pause()
            from textual.widgets import DataTable

            table = app.query_one("#progress", DataTable)
            rows = [table.get_row_at(i) for i in range(table.row_count)]
            assert [row[-1] for row in rows] == ["training: no completed run yet"] * 2, rows  # no verdict yet
            assert "training run 1 (at most 1): no completed run yet" in "\n".join(app.messages)
            await pilot.press("k")  # skip the training of C3: the rule needs 1 training run first
            await pilot.pause()
            await pilot.press("enter")
            await pilot.pause()
            await pilot.press("e")
            await pilot.pause()
            for ch in "subject unwell":
                await pilot.press("space" if ch == " " else ch)
            await pilot.press("enter")
            await pilot.pause()
            await pilot.press("s")  # refused: the session was ended
            await pilot.pause(0.5)
            assert not app.ctl.running and app.ctl.ended == "subject unwell"
            app.save_screenshot(filename="09-ended.svg", path=str(tmp_path))
            await pilot.press("q")

    asyncio.run(drive())
    log = "\n".join(app.messages)
    assert "needs at least training.min_runs = 1" in log and "session ended by the operator: subject unwell" in log
    events = _journal(tmp_path / "smoke" / "2")
    end = next(e for e in events if e["event"] == "operator_end_session")
    assert end["reason"] == "subject unwell" and end["next_run"] == "C3 training-01"
    assert "operator_skip" not in [e["event"] for e in events]
    assert "session&#160;ended" in (tmp_path / "09-ended.svg").read_text()


def test_skipped_slots_move_the_session_on(tmp_path, smoke_plan):
    plan = smoke_plan.model_copy(
        update={"training": Training(min_runs=0, max_runs=2, consistency_runs=1, measurement_runs=2)}
    )
    _, nxt = session_progress(plan, "1", tmp_path)
    assert (nxt.condition, nxt.run_id) == ("C0", "training-01")
    with pytest.raises(HoexpError, match="not the session's next run"):
        skip_slot(plan, "1", tmp_path, nxt.__class__("C3", "training", 1, 1, ""), "x")
    skip_slot(plan, "1", tmp_path, nxt, "subject already trained")
    progress, nxt = session_progress(plan, "1", tmp_path)
    assert progress[0].training_done and "skipped by the operator after 0 run(s): subject already trained" in (
        progress[0].decision
    )
    assert nxt.run_id == "measurement-01"
    skip_slot(plan, "1", tmp_path, nxt, "")
    progress, nxt = session_progress(plan, "1", tmp_path)
    assert progress[0].skipped == ["training-01", "measurement-01"] and nxt.run_id == "measurement-02"
    with pytest.raises(HoexpError, match="too long"):
        skip_slot(plan, "1", tmp_path, nxt, "x" * 501)
