"""The session display's messages and settings: what is accepted, what is dropped and why."""

from __future__ import annotations

import math

import pytest

from hoexp.errors import HoexpError, PlanError
from hoexp.plan.window import WindowSettings
from hoexp.station.display_figures import frame_figures
from hoexp.station.display_messages import (
    FRAME,
    VALUES,
    Drops,
    Frame,
    pack_frame,
    pack_values,
    parse_screen,
    unpack_frame,
    unpack_values,
)
from hoexp.station.display_window import parse_size, resolve_window


def test_values_round_trip_and_sizes():
    assert VALUES.size == 48 and FRAME.size == 40
    v = unpack_values(pack_values(12, 0.12, 1.5, -2.0, 3.5, 1_700_000_000_000_000_000))
    assert (v.k, v.t_s, v.e_deg, v.f_t_deg, v.x_deg) == (12, 0.12, 1.5, -2.0, 3.5)
    f = unpack_frame(pack_frame(Frame(3, 12, 2_000, 1_000, 1.25, 16.5)))
    assert f == Frame(3, 12, 2_000, 1_000, 1.25, 16.5)


@pytest.mark.parametrize(
    "args, words",
    [
        ((-1, 0.0, 0.0, 0.0, 0.0, 1), "tick -1"),
        ((0, math.nan, 0.0, 0.0, 0.0, 1), "run time nan"),
        ((0, 0.0, math.inf, 0.0, 0.0, 1), "e_deg = inf"),
        ((0, 0.0, 0.0, math.nan, 0.0, 1), "f_t_deg = nan"),
        ((0, 0.0, 0.0, 0.0, 2e6, 1), "x_deg = 2000000.0"),
        ((0, 0.0, 0.0, 0.0, 0.0, 0), "published_ns = 0"),
    ],
)
def test_bad_values_are_refused_with_the_reason(args, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(")):
        unpack_values(pack_values(*args))


def test_wrong_sizes_and_bad_frames_are_refused():
    with pytest.raises(ValueError, match="display values of 7 bytes"):
        unpack_values(b"\0" * 7)
    with pytest.raises(ValueError, match="display frame of 48 bytes"):
        unpack_frame(b"\0" * 48)
    with pytest.raises(ValueError, match="out of range"):
        unpack_frame(pack_frame(Frame(0, -2, 1, 0, 1.0, 16.7)))
    with pytest.raises(ValueError, match="draw_ms = nan"):
        unpack_frame(pack_frame(Frame(0, 1, 1, 0, math.nan, 16.7)))


def test_screens_are_checked_field_by_field():
    s = parse_screen({"screen": "feedback", "rms_e_deg": 1.2, "history": [1.5, None], "seconds": 3})
    assert s.screen == "feedback" and s.history == [1.5, None] and s.seconds == 3
    assert parse_screen({"screen": "tracking", "display": "pursuit", "full_scale_deg": 5}).display == "pursuit"
    labelled = parse_screen({"screen": "feedback", "history": [1.5, 1.2], "history_labels": ["T1", "M1"]})
    assert labelled.history_labels == ["T1", "M1"] and s.history_labels == []  # older senders: no labels
    bad = [
        ({"screen": "disco"}, "screen"),
        ({}, "screen"),
        ({"screen": "waiting", "title": "x" * 201}, "title"),
        ({"screen": "countdown", "seconds": -1}, "seconds"),
        ({"screen": "countdown", "seconds": 1e9}, "seconds"),
        ({"screen": "tracking", "full_scale_deg": 0}, "full_scale_deg"),
        ({"screen": "tracking", "display": "hud"}, "display"),
        ({"screen": "feedback", "history": [1.0] * 101}, "history"),
        ({"screen": "feedback", "rms_e_deg": float("nan")}, "rms_e_deg"),
        ({"screen": "feedback", "history": [1.0], "history_labels": ["T1", "M1"]}, "message"),
        ({"screen": "feedback", "history": [1.0], "history_labels": ["T" * 9]}, "history_labels.0"),
    ]
    for message, field in bad:
        with pytest.raises(ValueError, match=f"display screen: {field}"):
            parse_screen(message)


def test_drops_are_counted_and_logged_sparingly():
    lines = []
    drops = Drops(lines.append, first=2, every=5)
    for _ in range(10):
        drops("hoexp/lab/display/values", "display values of 7 bytes (expected 48)")
    assert drops.total == 10 and len(lines) == 4  # 1, 2, 5, 10
    assert "dropped a message on hoexp/lab/display/values" in lines[0] and "(10 so far)" in lines[-1]


def test_frame_figures():
    period_ms = 1000 / 60
    flips = [int(i * period_ms * 1e6) for i in range(10)] + [int(12 * period_ms * 1e6)]  # one gap of 3 periods
    frames = dict(
        frame=list(range(-1, 10)),
        k=[-1] + list(range(10)),  # the first: a between-run screen, not counted
        flip_ns=[1] + flips[1:],
        published_ns=[0] + [f - 2_000_000 for f in flips[1:]],
        period_ms=[period_ms] * 11,
    )
    fig = frame_figures(frames)
    assert fig["frames"] == 10 and fig["dropped_frames"] == 1
    assert fig["interval_median_ms"] == pytest.approx(period_ms, abs=1e-3)
    assert fig["interval_max_ms"] == pytest.approx(3 * period_ms, abs=1e-3)
    assert fig["lag_median_ms"] == fig["lag_max_ms"] == pytest.approx(2.0)
    empty = frame_figures({})
    assert empty["frames"] == 0 and math.isnan(empty["lag_median_ms"])


def test_window_settings_from_plan_and_command_line(smoke_plan):
    plan_window = smoke_plan.display.window
    assert plan_window == WindowSettings() and plan_window.size_px == (800, 600) and not plan_window.fullscreen
    w = resolve_window(plan_window, True, "1920x1080", 1, 144)
    assert (w.fullscreen, w.size_px, w.monitor, w.refresh_hz) == (True, (1920, 1080), 1, 144.0)
    assert resolve_window(w, False).fullscreen is False and resolve_window(w).size_px == (1920, 1080)
    assert parse_size(" 640X480 ") == (640, 480)
    for text in ("1920", "axb", "100x100", "9000x100", "1920x1080x2"):
        with pytest.raises(HoexpError, match="--size"):
            parse_size(text)
    with pytest.raises(HoexpError, match="--monitor 16: allowed 0 to 15"):
        resolve_window(plan_window, monitor=16)
    with pytest.raises(HoexpError, match="--refresh-hz"):
        resolve_window(plan_window, refresh_hz=math.nan)


def test_plan_window_section_is_bounded(tmp_path):
    import yaml
    from conftest import PLANS

    from hoexp.plan import load_plan

    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    data["display"] = {"window": {"fullscreen": True, "size_px": [1280, 1024], "monitor": 1, "refresh_hz": 120}}
    (tmp_path / "ok.yaml").write_text(yaml.safe_dump(data))
    w = load_plan(tmp_path / "ok.yaml").display.window
    assert (w.fullscreen, w.size_px, w.monitor, w.refresh_hz) == (True, (1280, 1024), 1, 120.0)
    for window, field in (
        ({"size_px": [100, 600]}, "size_px"),
        ({"size_px": [800]}, "size_px"),
        ({"monitor": -1}, "monitor"),
        ({"refresh_hz": 1000}, "refresh_hz"),
        ({"vsync": True}, "vsync"),
    ):
        data["display"] = {"window": window}
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
        with pytest.raises(PlanError, match=f"display.window.{field}"):
            load_plan(tmp_path / "bad.yaml")


def test_feedback_history_is_labelled_by_kind_and_number():
    from hoexp.experiment.session import ConditionProgress
    from hoexp.station.loop import _earlier, rms_history

    progress = [
        ConditionProgress("C0", [9.0], [], True, "done"),
        ConditionProgress("C1", [2.0, float("nan"), 1.5], [1.2, 1.1], True, "consistent"),
    ]
    assert rms_history(progress, "C1") == [("T1", 2.0), ("T3", 1.5), ("M1", 1.2), ("M2", 1.1)]
    assert rms_history(progress, "C9") == []

    class Result:
        rms_e_deg = 1.1

    assert _earlier(rms_history(progress, "C1"), Result())[-1] == ("M1", 1.2)  # this run is the bar "now"
    assert _earlier(rms_history(progress, "C1"), None)[-1] == ("M2", 1.1)
