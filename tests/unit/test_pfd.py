"""The primary flight display, rendered offscreen into real pygame surfaces (SDL dummy driver)."""

import threading
import time

import numpy as np
import pygame
import pytest

from hoexp.station.pfd import BLACK, GREEN, YELLOW, PrimaryFlightDisplay, open_window
from hoexp.station.pfd_render import RenderLoop, measure_frame_times, render_png

FS = 10.0


def pixels(pfd):
    """Frame as an array indexed [row, column, rgb]."""
    return pygame.surfarray.array3d(pfd.surface).transpose(1, 0, 2)


def columns_of(frame, color, rows, cols=None):
    """Mean column of the pixels of exactly `color` within the rows (and columns) given."""
    band = frame[rows] if cols is None else frame[rows, cols]
    hit = np.all(band == np.array(color, np.uint8), axis=-1)
    _, c = np.nonzero(hit)
    if c.size == 0:
        return None
    return c.mean() + (0 if cols is None else cols.start)


def marker_column(pfd, frame, color, y):
    """Mean column of a marker at row y, within the scale (not its off-scale arrows)."""
    inside = slice(pfd.margin_px - pfd.bar_half - 1, pfd.size[0] - pfd.margin_px + pfd.bar_half + 2)
    return columns_of(frame, color, slice(y - 1, y + 2), inside)


@pytest.fixture
def comp():
    return PrimaryFlightDisplay("compensatory", FS)


@pytest.fixture
def pursuit():
    return PrimaryFlightDisplay("pursuit", FS)


def error_column(pfd, e, f_t=0.0, x=0.0):
    pfd.draw(e, f_t, x)
    y = (pfd.y_top + pfd.y_centre) // 2  # above the reference symbol: only the error line is there
    return marker_column(pfd, pixels(pfd), GREEN, y)


def test_compensatory_error_at_centre_for_zero_and_right_for_positive(comp):
    w = comp.size[0]
    assert error_column(comp, 0.0) == pytest.approx(w / 2, abs=1)
    right, left = error_column(comp, 2.5), error_column(comp, -2.5)
    assert right == pytest.approx(w / 2 + 2.5 * comp.px_per_deg, abs=1)
    assert left == pytest.approx(w / 2 - 2.5 * comp.px_per_deg, abs=1)
    assert error_column(comp, 5.0) > right  # monotone


def test_full_scale_reaches_scale_ends(comp):
    assert error_column(comp, FS) == pytest.approx(comp.size[0] - comp.margin_px, abs=1)
    assert error_column(comp, -FS) == pytest.approx(comp.margin_px, abs=1)


def test_compensatory_frame_does_not_depend_on_target_or_output(comp):
    comp.draw(1.5, 0.0, 0.0)
    a = pixels(comp)
    comp.draw(1.5, 7.0, -3.0)
    b = pixels(comp)
    assert np.array_equal(a, b)
    assert not np.any(np.all(a == np.array(YELLOW, np.uint8), axis=-1))  # no target marker at all


def test_batch_of_one_arrays_are_accepted(comp):
    assert error_column(comp, np.array([2.0])) == pytest.approx(error_column(comp, 2.0))


def off_scale_pixels(pfd, frame, side, color):
    """Pixels of `color` beyond the end of the scale on `side` (+1 right, -1 left)."""
    x_end = pfd.to_px(side * FS)
    cols = slice(x_end + 3, pfd.size[0]) if side > 0 else slice(0, x_end - 3)
    return int(np.all(frame[:, cols] == np.array(color, np.uint8), axis=-1).sum())


@pytest.mark.parametrize("side", [1, -1])
def test_off_scale_clamps_to_the_edge_with_a_cue(comp, side):
    comp.draw(side * 0.9 * FS)
    assert off_scale_pixels(comp, pixels(comp), side, GREEN) == 0
    col = error_column(comp, side * 3 * FS)
    assert col == pytest.approx(comp.to_px(side * FS), abs=1)
    frame = pixels(comp)
    assert off_scale_pixels(comp, frame, side, GREEN) > 50  # the arrow
    assert off_scale_pixels(comp, frame, -side, GREEN) == 0


def test_non_finite_values_are_not_drawn(comp, pursuit):
    comp.draw(float("nan"))
    assert not np.any(np.all(pixels(comp) == np.array(GREEN, np.uint8), axis=-1))
    pursuit.draw(0.0, float("inf"), 1.0)
    frame = pixels(pursuit)
    assert not np.any(np.all(frame == np.array(YELLOW, np.uint8), axis=-1))
    assert np.any(np.all(frame == np.array(GREEN, np.uint8), axis=-1))


def pursuit_columns(pfd, f_t, x):
    pfd.draw(f_t - x, f_t, x)
    frame = pixels(pfd)
    target = marker_column(pfd, frame, YELLOW, pfd.y_top + 5)
    output = marker_column(pfd, frame, GREEN, (pfd.y_centre + pfd.y_scale) // 2)
    return target, output


@pytest.mark.parametrize("f_t,x", [(3.0, -1.5), (-4.0, 2.0), (0.0, 0.0), (6.2, 6.0)])
def test_pursuit_shows_target_and_output_separated_by_the_error(pursuit, f_t, x):
    target, output = pursuit_columns(pursuit, f_t, x)
    w = pursuit.size[0]
    assert target == pytest.approx(w / 2 + f_t * pursuit.px_per_deg, abs=1)
    assert output == pytest.approx(w / 2 + x * pursuit.px_per_deg, abs=1)
    assert target - output == pytest.approx((f_t - x) * pursuit.px_per_deg, abs=1.5)


def test_pursuit_off_scale_target(pursuit):
    target, output = pursuit_columns(pursuit, 25.0, 2.0)
    assert target == pytest.approx(pursuit.to_px(FS), abs=1)
    assert off_scale_pixels(pursuit, pixels(pursuit), 1, YELLOW) > 50
    assert off_scale_pixels(pursuit, pixels(pursuit), 1, GREEN) == 0


def test_scale_follows_the_plan(smoke_plan):
    name = next(iter(smoke_plan.conditions))
    pfd = PrimaryFlightDisplay.for_condition(smoke_plan, name, size=(1024, 768))
    assert pfd.display == smoke_plan.conditions[name].display
    assert pfd.to_px(smoke_plan.display.full_scale_deg) == 1024 - pfd.margin_px


def non_black(pfd, rect):
    frame = pixels(pfd)[rect.top : rect.bottom, rect.left : rect.right]
    return int(np.any(frame != np.array(BLACK, np.uint8), axis=-1).sum())


def test_feedback_screen_renders_rms_and_history(comp):
    rect = comp.draw_feedback(1.23, "C1 - training run 3", history=[2.0, 1.6])
    assert rect.width > 100 and non_black(comp, rect) > 200
    a = pixels(comp)[rect.top : rect.bottom, rect.left : rect.right].copy()
    comp.draw_feedback(4.56, "C1 - training run 3", history=[2.0, 1.6])
    b = pixels(comp)[rect.top : rect.bottom, rect.left : rect.right]
    assert a.shape != b.shape or not np.array_equal(a, b)  # the number is drawn, not a fixed image
    # the current run's bar (green) and the earlier ones (white) are below the text
    frame = pixels(comp)
    assert np.all(frame[rect.bottom + 150 :] == np.array(GREEN, np.uint8), axis=-1).sum() > 1000
    rect = comp.draw_feedback(float("nan"), "C1 - measurement run 1")
    assert non_black(comp, rect) > 200


def test_message_and_countdown_screens(comp):
    rect = comp.draw_message("Get ready", "condition C2")
    assert non_black(comp, rect) > 200
    three = comp.draw_countdown(2.2)
    digits_3 = pixels(comp)[three.top : three.bottom, three.left : three.right].copy()
    one = comp.draw_countdown(0.4)
    assert non_black(comp, one) > 200
    assert three.size != one.size or not np.array_equal(
        digits_3, pixels(comp)[one.top : one.bottom, one.left : one.right]
    )


def test_render_loop_newest_wins_and_update_never_blocks(comp):
    loop = RenderLoop(comp, rate_hz=240.0)
    with loop:
        while loop.frames < 3:
            time.sleep(0.001)
        worst = 0.0
        perf = time.perf_counter
        for i in range(10_000):
            e = -FS + 2 * FS * i / 9_999
            t0 = perf()
            loop.update(e, 0.0, -e)
            worst = max(worst, perf() - t0)
        last = (e, 0.0, -e)
        frames = loop.frames
        deadline = perf() + 5.0
        while (loop.frames < frames + 2 or loop.last_drawn != last) and perf() < deadline:
            time.sleep(0.001)
    assert loop.error is None
    assert loop.last_drawn == last
    assert worst < 0.05  # loose: only that the producer was never held up by a frame
    col = marker_column(comp, pixels(comp), GREEN, (comp.y_top + comp.y_centre) // 2)
    assert col == pytest.approx(comp.to_px(FS), abs=1)


def test_render_loop_switches_screens(pursuit):
    class Values:  # anything with e, f_t, x (Observation, TickSample)
        e, f_t, x = 2.0, 3.0, 1.0

    loop = RenderLoop(pursuit, rate_hz=120.0)
    loop.update_from(Values)
    loop.draw_once()
    assert loop.last_drawn == (2.0, 3.0, 1.0)
    loop.show_feedback(1.1, "P0 - training run 2", [1.5])
    loop.draw_once()
    assert np.any(np.all(pixels(pursuit) == np.array(GREEN, np.uint8), axis=-1))
    loop.show_countdown(3.0)
    loop.draw_once()
    loop.show_message("Well done", "next condition in a minute")
    loop.draw_once()
    loop.show_tracking()
    loop.draw_once()
    assert loop.frames == 5 and len(loop.draw_times_s) == 5


def test_render_loop_keeps_drawing_errors_away_from_the_producer(comp):
    def broken():
        raise RuntimeError("display lost")

    loop = RenderLoop(comp, rate_hz=200.0, present=broken).start()
    deadline = time.perf_counter() + 5.0
    while loop.error is None and time.perf_counter() < deadline:
        loop.update(1.0)
        time.sleep(0.001)
    loop.update(2.0)  # still fine after the thread died
    loop.stop()
    assert isinstance(loop.error, RuntimeError)
    assert not any(t.name == "hoexp-pfd" for t in threading.enumerate())


def test_window_surface_is_flipped(tmp_path):
    surface = open_window((320, 240))
    try:
        pfd = PrimaryFlightDisplay("pursuit", FS, surface=surface)
        assert pfd.size == (320, 240)
        loop = RenderLoop(pfd)
        assert loop.present is pygame.display.flip
        loop.draw_once()
    finally:
        pygame.display.quit()


def test_render_png_and_frame_times(tmp_path):
    path = render_png(tmp_path / "c.png", "compensatory", FS, e_deg=3.0)
    assert pygame.image.load(str(path)).get_size() == (800, 600)
    path = render_png(tmp_path / "f.png", feedback=dict(rms_e_deg=1.0, run_label="x", history=[1.2]))
    assert path.stat().st_size > 1000
    stats = measure_frame_times("pursuit", n_frames=50)
    assert 0 < stats["p50_ms"] <= stats["p99_ms"] <= stats["max_ms"]


def test_bad_arguments():
    with pytest.raises(ValueError, match="display"):
        PrimaryFlightDisplay("head-up", FS)
    with pytest.raises(ValueError, match="full_scale"):
        PrimaryFlightDisplay("pursuit", 0.0)


def test_break_screen_counts_down_in_minutes_and_seconds(comp):
    from hoexp.station.pfd import break_left_text

    assert [break_left_text(s) for s in (300, 299.2, 61, 60, 59.01, 0.2, 0, -3)] == [
        "5:00", "5:00", "1:01", "1:00", "1:00", "0:01", "0:00", "0:00",
    ]  # fmt: skip
    at_90 = comp.draw_break(90.0, "Break", "relax; the next run starts after the break")
    a = pixels(comp).copy()
    at_29 = comp.draw_break(28.5, "Break", "relax; the next run starts after the break")
    b = pixels(comp)
    assert non_black(comp, at_90) > 200 and non_black(comp, at_29) > 200
    # the title and subtitle stay, only the time changes
    assert np.array_equal(a[: at_90.top], b[: at_90.top]) and np.array_equal(a[at_90.bottom :], b[at_90.bottom :])
    assert not np.array_equal(a, b)
    assert np.all(a[at_90.top : at_90.bottom] == np.array(YELLOW, np.uint8), axis=-1).sum() > 500
    assert comp.draw_break(None, "Break") is None  # no time given: no countdown


def test_feedback_bars_are_labelled_by_kind(comp):
    """With labels the bars read T1 T2 M1 now; without (an older sender) 1 2 3 now."""
    from hoexp.station.palette import GREY

    w, h = comp.size
    bottom = round(0.86 * h)
    below = slice(bottom + 4, h)  # the labels' row under the bars and their axis

    def expected(names):
        ref = PrimaryFlightDisplay("compensatory", FS)
        ref.surface.fill(BLACK)
        slot = min(round(0.8 * w / len(names)), round(w / 8))
        x0 = (w - slot * len(names)) // 2
        for i, name in enumerate(names):
            img = ref.text(name, round(h / 28), GREY)
            ref.surface.blit(img, img.get_rect(midtop=(x0 + slot * i + slot // 2, bottom + 6)))
        return pixels(ref)[below]

    comp.draw_feedback(1.0, "C1 measurement 2", history=[2.0, 1.6, 1.1], labels=["T1", "T2", "M1"])
    labelled = pixels(comp)[below].copy()
    assert np.array_equal(labelled, expected(["T1", "T2", "M1", "now"]))
    comp.draw_feedback(1.0, "C1 measurement 2", history=[2.0, 1.6, 1.1])
    numbered = pixels(comp)[below].copy()
    assert np.array_equal(numbered, expected(["1", "2", "3", "now"])) and not np.array_equal(labelled, numbered)
    # labels that do not fit the history (one missing) fall back to numbers
    comp.draw_feedback(1.0, "C1 measurement 2", history=[2.0, 1.6, 1.1], labels=["T1", "T2"])
    assert np.array_equal(pixels(comp)[below], numbered)
