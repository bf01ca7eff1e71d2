"""The console's pure parts: time estimates, trend and trace text, subject details, notes,
the break schedule and the validation of what arrives over zenoh."""

import json
import math

import pytest

from hoexp.console import estimate as est
from hoexp.console import journal as jr
from hoexp.console.live import MAX_TRACE, Health, check_analysis, check_status
from hoexp.errors import HoexpError
from hoexp.experiment.session import ConditionProgress


def _p(cond, train, meas, done, skipped=()):
    return ConditionProgress(cond, list(train), list(meas), done, "consistent" if done else "not yet", list(skipped))


def test_runs_left_counts_the_fewest_and_most_training_runs(smoke_plan, paper_plan):
    rule = paper_plan.training  # min 3, max 8, consistency 3, 5 measurement runs
    progress = [_p("C0", [2.0, 1.9], [], False), _p("C1", [2.0, 1.9, 1.8], [1.7, 1.7], True)]
    assert est.runs_left(progress, rule) == (1 + 5 + 3, 6 + 5 + 3)
    assert est.runs_done(progress) == 7
    skipped = [_p("C1", [2.0], [1.7], True, ["measurement-02"])]
    assert est.runs_left(skipped, rule) == (3, 3)
    assert est.runs_left([_p("C0", [], [], False)], smoke_plan.training) == (3, 3)  # 1 training + 2 measurement


def test_estimate_uses_the_measured_overhead_and_the_breaks_left(smoke_plan):
    progress = [_p("C3", [], [], False), _p("C0", [], [], False)]
    duration_s = est.run_duration_s(smoke_plan)
    assert duration_s == pytest.approx(22.48)
    e = est.estimate(progress, smoke_plan, speed=2.0, elapsed_s=10.0)
    assert not e.measured and e.overhead_s == est.DEFAULT_OVERHEAD_S
    breaks = est.breaks_left(0, 6, smoke_plan.session.break_every_runs)  # 6 runs, a break every 6: none before the end
    assert breaks == 0
    assert e.eta_s == pytest.approx(6 * (duration_s / 2 + est.DEFAULT_OVERHEAD_S))
    e = est.estimate(
        progress, smoke_plan, speed=1.0, elapsed_s=0.0, overheads_s=[3.0, 5.0, math.nan], runs_since_break=5
    )
    assert e.measured and e.overhead_s == 4.0
    assert e.eta_s == pytest.approx(6 * (duration_s + 4.0) + smoke_plan.session.break_s)  # one break after the 1st
    assert est.breaks_left(0, 12, 6) == 1 and est.breaks_left(3, 10, 6) == 2 and est.breaks_left(0, 5, 0) == 0
    with pytest.raises(ValueError):
        est.estimate(progress, smoke_plan, speed=0.0, elapsed_s=0.0)
    line = est.session_line(e)
    assert line.startswith("runs 0/6 done, 6 to go | time 0:00 | left ~") and "overhead 4.0 s/run" in line


def test_text_of_durations_bars_trends_and_the_trace():
    assert est.format_duration(59.4) == "0:59" and est.format_duration(3725) == "1:02:05"
    assert est.format_duration(math.inf) == "-"
    assert est.bar(0.5, 10) == "█████░░░░░" and est.bar(7.0, 4) == "████" and est.bar(math.nan, 3) == "░░░"
    assert "t  11.2/22.5 s, 0:06 left" in est.run_line(11.24, 22.48, 2.0, 10)
    p = _p("C3", [2.345, 2.1], [1.9], True, ["measurement-02"])
    assert est.trend_text(p) == "T 2.35 2.10 | M 1.90 | skipped measurement-02"
    assert est.trend_text(_p("C0", [], [], False)) == "-"
    spark = est.sparkline([-5.0, 0.0, 5.0, None, math.nan, 99.0], width=50, scale=5.0)
    assert spark == "▁▅█  █"
    assert len(est.sparkline(range(100), width=50)) == 50


def test_subject_details_are_validated_and_written_atomically(tmp_path):
    d = jr.check_details({"age": " 34 ", "handedness": "Right", "experience": "", "vision": "corrected"}, " notes ")
    assert d == {"fields": {"age": "34", "handedness": "right", "vision": "corrected"}, "notes": "notes"}
    for fields, words in (
        ({"age": "200"}, "age = '200'"),
        ({"age": "x"}, "whole years"),
        ({"handedness": "both"}, "allowed: left, right, ambidextrous"),
        ({"Bad Name": "1"}, "name 'Bad Name'"),
        ({"k": "x" * 201}, "201 characters"),
        ({f"f{i}": "1" for i in range(33)}, "33 subject fields"),
        ({"k": [1]}, "is not text"),
    ):
        with pytest.raises(HoexpError, match=words):
            jr.check_details(fields)
    with pytest.raises(HoexpError, match="4001 characters"):
        jr.check_details({}, "x" * 4001)
    path = jr.save_details(tmp_path / "s", "1", d)
    assert json.loads(path.read_text()) == {"subject": "1", **d}
    assert not list((tmp_path / "s").glob(".*tmp")) and jr.load_details(tmp_path / "s") == d
    assert jr.load_details(tmp_path / "none") == {"fields": {}, "notes": ""}
    path.write_text("[1]")
    with pytest.raises(HoexpError, match="not a JSON object"):
        jr.load_details(tmp_path / "s")


def test_notes_breaks_and_a_bounded_journal(tmp_path):
    assert jr.check_note("  a   note ") == "a note"
    with pytest.raises(HoexpError, match="empty"):
        jr.check_note("   ")
    with pytest.raises(HoexpError, match="1001 characters"):
        jr.check_note("x" * 1001)
    events = [{"event": e} for e in ("run_end", "run_end", "break_start", "run_end", "operator_skip", "operator_note")]
    assert jr.runs_since_break(events) == 2
    assert jr.break_due(6, 6) and not jr.break_due(5, 6) and not jr.break_due(100, 0)
    lines = [json.dumps({"event": "run_end", "n": i}) for i in range(1000)] + ["not json", "[1]", '{"x": 1}']
    lines.append(json.dumps({"event": "operator_note", "time": "2026-12-17T10:00:00+0000", "text": "hi"}))
    (tmp_path / jr.JOURNAL).write_text("\n".join(lines) + "\n")
    assert len(jr.read_journal(tmp_path)) == 1001
    tail = jr.read_journal(tmp_path, limit_bytes=500)
    assert 0 < len(tail) < 30 and tail[-1]["event"] == "operator_note"
    assert jr.notes_of(tail) == [("2026-12-17T10:00:00+0000", "hi")]
    assert jr.read_journal(tmp_path / "none") == []


def test_status_and_analysis_messages_are_validated():
    ok = {"state": "running", "run_id": "training-01", "condition": "C3", "k": 100, "t": 1.0, "in_window": False}
    ok.update(max_lateness_ms=0.2, platform_alive=True, overruns=0, e_trace_deg=[0.1, None, -0.2], e_trace_dt_s=0.1)
    got = check_status(ok)
    assert got["trace"] == [0.1, None, -0.2] and got["trace_dt_s"] == 0.1 and got["overruns"] == 0
    assert check_status({**ok, "e_trace_deg": [0.0] * (MAX_TRACE + 1)})["trace"] == []  # too long: no trace
    assert check_status({**ok, "e_trace_deg": ["x", True]})["trace"] == [None, None]
    for bad in (None, [], {"state": "flying"}, {**ok, "t": "1"}, {**ok, "t": math.nan}, {**ok, "run_id": 5}):
        assert check_status(bad) is None
    assert check_status({"state": "idle", "last": {"run_id": "training-01", "status": "aborted"}})["state"] == "idle"
    assert check_status({"state": "idle", "last": "x"}) is None
    s = check_analysis("summary", {"run_id": "measurement-01", "condition": "C3", "critical_c": 12.5, "selected": []})
    assert s == {"kind": "summary", "run": "C3 measurement-01", "text": "critical c = 12.5"}
    assert check_analysis("summary", {"run_id": "m", "critical_c": "lots"}) is None
    err = check_analysis("error", {"path": "/r/smoke/1/C3/measurement-01.mcap", "error": "x" * 900})
    assert err["run"] == "C3 measurement-01" and len(err["text"]) == 500
    h = Health()
    h.add_analysis(s)
    h.add_analysis(None)
    h.add_analysis({**err, "run": "C3 measurement-01"})  # the last word on a run replaces the earlier one
    assert h.dropped == 1 and h.analysis_lines() == [f"ERROR C3 measurement-01: {'x' * 500}"]


def test_the_loop_speed_comes_from_the_loop_arguments():
    assert est.loop_speed(["--clock", "realtime", "--speed", "4"]) == 4.0
    assert est.loop_speed(["--clock", "fast", "--speed", "4"]) == math.inf
    assert est.loop_speed([]) == 1.0


def test_the_plan_s_break_schedule_is_optional_and_validated(tmp_path, smoke_plan):
    import yaml

    from hoexp.errors import PlanError
    from hoexp.plan import load_plan

    assert (smoke_plan.session.break_every_runs, smoke_plan.session.break_s) == (6, 300.0)  # the default
    data = yaml.safe_load(smoke_plan.model_dump_json())
    for bad, words in (({"break_every_runs": -1}, "break_every_runs"), ({"break_s": 0}, "break_s")):
        path = tmp_path / "p.yaml"
        path.write_text(yaml.safe_dump({**data, "session": bad}))
        with pytest.raises(PlanError, match=words):
            load_plan(path)
    path.write_text(yaml.safe_dump({**data, "session": {"break_every_runs": 0}}))
    assert load_plan(path).session.break_every_runs == 0


def test_numbers_too_large_for_a_float_are_dropped_not_raised():
    from hoexp.console.live import _num

    assert _num(10**400) is None and _num(float("nan")) is None and _num(True) is None and _num(2) == 2.0
