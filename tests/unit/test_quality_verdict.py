"""The quality verdict of a run (issue 21): each limit at and beyond its boundary, the figures
that do not apply, the words shown to people, the platform-lag figure against the real platform
model, the plan's bounds, and the marks in the console's RMS table and the export's index."""

import json
import math

import numpy as np
import pytest
import yaml
from conftest import PLANS

from hoexp.console import estimate as est
from hoexp.errors import PlanError
from hoexp.exchange.index import index_row
from hoexp.experiment import quality as q
from hoexp.experiment.session import ConditionProgress
from hoexp.plan import Actuator, Platform, QualityLimits, parse_plan
from hoexp.recording import RunWriter, read_run
from hoexp.sim.platform import PlatformModel
from hoexp.sim.signals import TICK_FIELDS, TickSample

LIMITS = QualityLimits()


def test_the_defaults_are_in_the_plan_schema_once():
    assert LIMITS.model_dump() == dict(
        max_overruns=5,
        late_tick_ms=2.0,
        max_late_tick_fraction=0.01,
        max_dropped_frame_fraction=0.05,
        max_display_lag_p95_ms=35.0,
        max_platform_extra_lag_ms=20.0,
    )
    assert parse_plan((PLANS / "smoke.yaml").read_text()).quality == LIMITS


def test_a_fast_headless_run_has_nothing_to_judge_and_is_ok():
    figures = q.figures_of(ticks=2456)
    assert set(figures) == set(q.FIGURES) and all(v is None for v in figures.values())
    assert q.judge(figures, LIMITS) == dict(verdict="ok", failed=[], figures=figures)


def test_the_issues_run_is_below_quality_with_its_figures_in_words():
    # issue 21: 351 dropped of 925 frames, p95 lag 42 ms, 18 overruns; 120 of 9200 ticks > 2 ms late
    display = dict(frames=925, dropped_frames=351, lag_p95_ms=42.0, lag_median_ms=20.0)
    figures = q.figures_of(ticks=9200, overruns=18, late_ticks=120, display_frames=display)
    assert figures["dropped_frame_fraction"] == 351 / 925 and figures["late_tick_fraction"] == 120 / 9200
    verdict = q.judge(figures, LIMITS)
    assert verdict["verdict"] == "below quality"
    assert [(f["figure"], f["value"], f["limit"]) for f in verdict["failed"]] == [
        ("dropped_frame_fraction", 351 / 925, 0.05),
        ("display_lag_p95_ms", 42.0, 35.0),
        ("overruns", 18, 5),
        ("late_tick_fraction", 120 / 9200, 0.01),
    ]
    assert [f["text"] for f in verdict["failed"]] == [
        "dropped 37.9 % of display frames > 5 %",
        "display lag p95 42 ms > 35 ms",
        "18 tick overruns > 5",
        "1.3 % of ticks more than 2 ms late > 1 %",
    ]
    assert q.status_text("completed", verdict) == (
        "completed, below quality (dropped 37.9 % of display frames > 5 %; display lag p95 42 ms > 35 ms; "
        "18 tick overruns > 5; 1.3 % of ticks more than 2 ms late > 1 %)"
    )
    json.dumps(verdict, allow_nan=False)  # the run_end event and recording/closed carry it as is


@pytest.mark.parametrize(
    ("kwargs", "figure", "at_limit", "beyond"),
    [
        ("overruns", "overruns", 5, 6),
        ("late_ticks", "late_tick_fraction", 100, 101),  # of 10,000 ticks: 1 % passes
        ("dropped", "dropped_frame_fraction", 50, 51),  # of 1,000 frames: 5 % passes
        ("lag_p95", "display_lag_p95_ms", 35.0, 35.01),
        ("platform", "platform_extra_lag_ms", 20.0, 30.0),
    ],
)
def test_each_limit_passes_at_its_value_and_breaks_above_it(kwargs, figure, at_limit, beyond):
    def figures(value):
        display = dict(frames=1000, dropped_frames=0, lag_p95_ms=10.0)
        args = dict(ticks=10_000, overruns=0, late_ticks=0, display_frames=display, platform_extra_lag_ms=0.0)
        if kwargs == "dropped":
            display["dropped_frames"] = value
        elif kwargs == "lag_p95":
            display["lag_p95_ms"] = value
        elif kwargs == "platform":
            args["platform_extra_lag_ms"] = value
        else:
            args[kwargs] = value
        return q.figures_of(**args)

    assert q.judge(figures(at_limit), LIMITS)["verdict"] == "ok"
    broken = q.judge(figures(beyond), LIMITS)
    assert broken["verdict"] == "below quality" and [f["figure"] for f in broken["failed"]] == [figure]


def test_tighter_limits_of_a_plan_and_figures_that_do_not_apply():
    tight = QualityLimits(max_overruns=0, late_tick_ms=0.5, max_late_tick_fraction=0.0)
    one = q.judge(q.figures_of(ticks=100, overruns=1, late_ticks=1), tight)
    assert [f["text"] for f in one["failed"]] == ["1 tick overruns > 0", "1 % of ticks more than 0.5 ms late > 0 %"]
    # a display with fewer than two frames, a NaN lag, an empty run: not judged
    few = q.figures_of(ticks=0, overruns=0, late_ticks=0, display_frames=dict(frames=1, dropped_frames=0))
    assert few["dropped_frame_fraction"] is None and few["late_tick_fraction"] is None
    nan_lag = q.figures_of(ticks=10, display_frames=dict(frames=10, dropped_frames=0, lag_p95_ms=math.nan))
    assert nan_lag["display_lag_p95_ms"] is None and nan_lag["dropped_frame_fraction"] == 0.0
    assert q.judge(few, QualityLimits(max_dropped_frame_fraction=0.0))["verdict"] == "ok"


def test_old_recordings_and_other_statuses_read_as_people_expect():
    assert q.verdict_of(None) == q.verdict_of({}) == q.verdict_of({"verdict": "great"}) == "not judged"
    below = {"verdict": "below quality", "failed": [{"text": "18 tick overruns > 5"}]}
    assert q.status_text("completed", None) == "completed"
    assert q.status_text("completed", {"verdict": "ok", "failed": []}) == "completed"
    assert q.status_text("completed", below) == "completed, below quality (18 tick overruns > 5)"
    assert q.status_text("aborted", below) == "aborted"  # the run's status says more already


def _model_yaw_stepwise(setpoint, platform, dt_s):
    model = PlatformModel(platform, dt_s)
    out = [model.step(np.array([[v, 0.0, 0.0]]))[0, 0] for v in setpoint]
    return np.concatenate(([0.0], out[:-1]))


@pytest.mark.parametrize(
    "platform",
    [
        Platform(delay_s=0.03),
        Platform(delay_s=0.035, rate_limit_deg_s=10.0),
        Platform(delay_s=0.02, actuator=Actuator(omega_rad_s=20.0, zeta=0.7), yaw_limit_deg=5.0),
    ],
)
def test_the_platform_figure_uses_the_plans_platform_model_exactly(platform):
    rng = np.random.default_rng(3)
    setpoint = np.cumsum(rng.normal(0, 0.3, 600))
    expected = _model_yaw_stepwise(setpoint, platform, 0.01)
    np.testing.assert_allclose(q.model_yaw(setpoint, platform, 0.01), expected, rtol=0, atol=1e-12)
    assert q.platform_extra_lag_ms(setpoint, expected, platform, 0.01) == 0.0
    late = np.concatenate((np.zeros(3), expected[:-3]))  # a platform 3 ticks behind the model
    assert q.platform_extra_lag_ms(setpoint, late, platform, 0.01) == pytest.approx(30.0)
    early = np.concatenate((expected[1:], [expected[-1]]))  # sampled a tick early
    assert q.platform_extra_lag_ms(setpoint, early, platform, 0.01) == pytest.approx(-10.0)


def test_the_platform_figure_needs_motion_and_ticks():
    still = np.zeros(500)
    assert q.platform_extra_lag_ms(still, still, Platform(), 0.01) is None
    assert q.platform_extra_lag_ms(np.arange(20.0), np.arange(20.0), Platform(), 0.01) is None


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("max_overruns", -1, "greater than or equal to 0"),
        ("max_overruns", 1.5, "valid integer"),
        ("late_tick_ms", 0, "greater than 0"),
        ("max_late_tick_fraction", 1.5, "less than or equal to 1"),
        ("max_dropped_frame_fraction", -0.1, "greater than or equal to 0"),
        ("max_display_lag_p95_ms", 1e6, "less than or equal to 10000"),
        ("max_platform_extra_lag_ms", float("nan"), "finite"),
        ("max_frames", 1, "unknown field"),
    ],
)
def test_the_plans_limits_are_bounded_and_the_error_names_the_field(field, value, words):
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    data["quality"] = {field: value}
    with pytest.raises(PlanError) as info:
        parse_plan(yaml.safe_dump(data), source="p.yaml")
    assert f"quality.{field}" in str(info.value) and words in str(info.value)


def test_the_rms_table_marks_a_run_below_quality():
    p = ConditionProgress("C3", [2.345, 2.1], [1.9, 1.8], True, "", [], [False, True], [True, False])
    assert est.trend_text(p) == "T 2.35 2.10! | M 1.90! 1.80"
    assert est.trend_text(ConditionProgress("C0", [2.0], [], False, "")) == "T 2.00"  # no flags: none marked


def _write(path, end: dict) -> None:
    info = dict(plan_name="p", subject="1", condition="C0", run_id="measurement-01", run_kind="measurement")
    with RunWriter(path, info, tick_rate_hz=100.0) as rec:
        rec.write_event(0.0, "run_start", subject="1")
        rec.write_tick(TickSample(0, 0.0, False, *[0.0] * (len(TICK_FIELDS) - 3)))
        rec.write_event(0.01, "run_end", status="completed", rms_e_deg=1.0, **end)


def test_a_recording_without_a_verdict_reads_as_not_judged(tmp_path):
    _write(tmp_path / "old.mcap", {})
    _write(tmp_path / "new.mcap", {"quality": q.judge(q.figures_of(ticks=1, overruns=9, late_ticks=0), LIMITS)})
    old, new = read_run(tmp_path / "old.mcap"), read_run(tmp_path / "new.mcap")
    assert old.quality == "not judged" and new.quality == "below quality"
    assert index_row(old, "old.csv", old.path)["quality"] == "not judged"
    assert index_row(new, "new.csv", new.path)["quality"] == "below quality"
