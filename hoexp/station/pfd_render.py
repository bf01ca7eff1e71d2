"""Drawing the PFD off the tick: the render thread, frame-time measurement, PNG export.

:class:`RenderLoop` draws a :class:`hoexp.station.pfd.PrimaryFlightDisplay` at the display's rate
from the newest values handed in with a non-blocking :meth:`RenderLoop.update`.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pygame

from hoexp.station.pfd import PrimaryFlightDisplay


class RenderLoop:
    """Draws a :class:`PrimaryFlightDisplay` at the display's rate, decoupled from the tick.

    The producer (the 100 Hz tick) hands in values with :meth:`update`: one attribute store
    of a tuple, atomic under the GIL, so it never waits for a lock or a frame (single slot,
    newest wins; values not drawn in time are skipped). The screen shown (tracking, message,
    countdown, feedback) is switched the same way. Drawing errors end the loop and are kept
    in :attr:`error`, never raised into the producer.

    Parameters
    ----------
    pfd : PrimaryFlightDisplay
    rate_hz : float
        Frames per second (the monitor's refresh rate, typically 60).
    present : callable, optional
        Called after each frame; default: ``pygame.display.flip`` if `pfd` draws on the
        window, else nothing (offscreen).
    """

    def __init__(self, pfd: PrimaryFlightDisplay, rate_hz: float = 60.0, present=None):
        self.pfd = pfd
        self.period_s = 1.0 / rate_hz
        if present is None and pfd.surface is pygame.display.get_surface():
            present = pygame.display.flip
        self.present = present
        self._slot = (0.0, 0.0, 0.0)
        self._screen = ("tracking",)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames = 0
        self.last_drawn = None
        """The (e, f_t, x) of the newest tracking frame drawn."""
        self.draw_times_s: list[float] = []
        self.error: BaseException | None = None

    def update(self, e, f_t=0.0, x=0.0) -> None:
        """Hand in the newest display values (deg); never blocks."""
        self._slot = (e, f_t, x)

    def update_from(self, values) -> None:
        """Hand in ``values.e``, ``values.f_t``, ``values.x`` (an Observation or a TickSample)."""
        self._slot = (values.e, values.f_t, values.x)

    def show_tracking(self) -> None:
        self._screen = ("tracking",)

    def show_message(self, title: str, subtitle: str = "") -> None:
        self._screen = ("message", title, subtitle)

    def show_countdown(self, seconds: float, title: str = "Get ready") -> None:
        """Count down from `seconds` (wall time from now)."""
        self._screen = ("countdown", time.perf_counter() + seconds, title)

    def show_feedback(self, rms_e_deg: float, run_label: str, history=(), labels=()) -> None:
        self._screen = ("feedback", rms_e_deg, run_label, tuple(history), tuple(labels))

    def draw_once(self) -> None:
        """Draw the current screen once (what the thread does each frame)."""
        screen, pfd = self._screen, self.pfd
        t0 = time.perf_counter()
        if screen[0] == "tracking":
            values = self._slot
            pfd.draw(*values)
            self.last_drawn = values
        elif screen[0] == "message":
            pfd.draw_message(screen[1], screen[2])
        elif screen[0] == "countdown":
            pfd.draw_countdown(screen[1] - t0, screen[2])
        else:
            pfd.draw_feedback(*screen[1:])
        if self.present is not None:
            self.present()
        if len(self.draw_times_s) < 100_000:
            self.draw_times_s.append(time.perf_counter() - t0)
        self.frames += 1

    def run(self) -> None:
        """Draw frames at absolute deadlines until :meth:`stop` (blocking; the thread's body,
        or call it on the main thread where the platform wants the window used)."""
        next_t = time.perf_counter()
        try:
            while not self._stop.is_set():
                self.draw_once()
                next_t += self.period_s
                delay = next_t - time.perf_counter()
                if delay < 0:  # frame overran: skip the missed deadlines
                    next_t += math.ceil(-delay / self.period_s) * self.period_s
                    delay = next_t - time.perf_counter()
                self._stop.wait(max(delay, 0.0))
        except Exception as err:  # kept for the owner; the tick must never see it
            self.error = err

    def start(self) -> RenderLoop:
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="hoexp-pfd", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> RenderLoop:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def measure_frame_times(display: str, n_frames: int = 2000, size=(800, 600), full_scale_deg: float = 10.0) -> dict:
    """Time `n_frames` offscreen tracking frames sweeping across (and past) the scale.

    Returns p50, p99 and max draw time in milliseconds.
    """
    pfd = PrimaryFlightDisplay(display, full_scale_deg, size)
    times = np.empty(n_frames)
    perf = time.perf_counter
    for i in range(n_frames):
        t = i * 0.01
        f_t = 1.2 * full_scale_deg * math.sin(0.7 * t)
        x = 1.1 * full_scale_deg * math.sin(0.7 * t - 0.4)
        t0 = perf()
        pfd.draw(f_t - x, f_t, x)
        times[i] = perf() - t0
    ms = 1e3 * times
    return dict(
        display=display,
        size=tuple(size),
        frames=n_frames,
        p50_ms=float(np.percentile(ms, 50)),
        p99_ms=float(np.percentile(ms, 99)),
        max_ms=float(ms.max()),
    )


def render_png(
    path,
    display: str = "compensatory",
    full_scale_deg: float = 10.0,
    e_deg: float = 0.0,
    f_t_deg: float = 0.0,
    x_deg: float = 0.0,
    *,
    size=(800, 600),
    feedback: dict | None = None,
) -> Path:
    """Save one frame as PNG: the tracking display, or the feedback screen if `feedback`
    (keyword arguments of :meth:`PrimaryFlightDisplay.draw_feedback`) is given."""
    pfd = PrimaryFlightDisplay(display, full_scale_deg, size)
    if feedback is not None:
        pfd.draw_feedback(**feedback)
    else:
        pfd.draw(e_deg, f_t_deg, x_deg)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pygame.image.save(pfd.surface, str(path))
    return path
