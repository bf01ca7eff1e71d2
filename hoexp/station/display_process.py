"""The participant's display for a whole session (``hoexp display PLAN``).

One process owns the participant's window from the first run of a session to the last, so the
screen never goes away between runs. It shows what the loop asks for on
``hoexp/<station>/display/screen`` (:class:`hoexp.interfaces.messages.DisplayScreen`): waiting
for the next run, the get-ready countdown, the tracking display (drawn at the display's frame
rate from the newest ``display/values``), the RMS feedback with its trend, a break with the time
left. After a feedback or break screen's `seconds` it returns to "waiting" by itself.

For every frame drawn it puts a 40-byte report on ``display/frame`` (frame number, the tick k
shown, the flip's wall time, when those values were published, draw time, nominal period), which
the loop records in the run's MCAP file. It holds the liveliness token ``display/alive`` while it
runs. Everything received is checked (:mod:`hoexp.station.display_messages`); a malformed message
is dropped, counted and logged, never a crash.

pygame draws on the main thread (the one place every platform allows it); zenoh's callbacks only
store the newest screen and values (single assignments).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from hoexp.errors import HoexpError
from hoexp.plan.window import WindowSettings
from hoexp.station.display_messages import FRAME, Drops, Frame, parse_screen, unpack_values
from hoexp.station.transport import declare_publisher, decode_json, encoding_problem, key

__all__ = ["DisplayProcess", "open_session_window"]

WAITING = {"screen": "waiting", "title": "Please wait", "subtitle": "the next run starts soon"}


def open_session_window(window: WindowSettings, title: str = "hoexp participant display"):
    """Open the window (pygame 2; ``display=`` picks the monitor) and return its surface."""
    import pygame

    pygame.display.init()
    pygame.font.init()
    n = pygame.display.get_num_displays()
    if window.monitor >= n:
        raise HoexpError(f"--monitor {window.monitor}: this machine has {n} monitor(s) (allowed: 0 to {n - 1})")
    if window.fullscreen:
        surface = pygame.display.set_mode((0, 0), pygame.FULLSCREEN, display=window.monitor)
    else:
        surface = pygame.display.set_mode(window.size_px, 0, display=window.monitor)
    pygame.display.set_caption(title)
    pygame.mouse.set_visible(not window.fullscreen)
    return surface


class DisplayProcess:
    """The session display: window, subscriptions, frame reports, screenshots.

    Parameters
    ----------
    session : zenoh.Session
    station : str
    window : WindowSettings
        Resolved window settings (plan, then command line).
    screenshot_dir : path, optional
        Save a PNG of the screen at each change of screen (``NNN-<screen>.png``).
    log : callable
        Where drops and screen changes are reported (one line each).
    """

    def __init__(self, session, station: str, window: WindowSettings, screenshot_dir=None, log=print):
        import pygame

        self.pygame = pygame
        self.window = window
        self.period_s = 1.0 / window.refresh_hz
        self.log = log
        self.drops = Drops(log)
        self.surface = open_session_window(window)
        self.size = self.surface.get_size()
        self.screenshot_dir = Path(screenshot_dir) if screenshot_dir else None
        if self.screenshot_dir is not None:
            self.screenshot_dir.mkdir(parents=True, exist_ok=True)
        self.screenshots: list[Path] = []
        self._shot_due = ""
        self._pfds: dict = {}
        self._pending = parse_screen(WAITING)  # the newest command, from zenoh's thread
        self._values = None  # the newest Values, from zenoh's thread
        self.screen = None
        self.until = math.inf  # perf_counter deadline of a countdown, feedback or break
        self.frames = 0
        self.screen_changes = 0
        self._screen_key = key(station, "display", "screen")
        self._values_key = key(station, "display", "values")
        self._frame_pub = declare_publisher(session, key(station, "display", "frame"), express=True)
        self._subs = [
            session.declare_subscriber(self._screen_key, self._on_screen),
            session.declare_subscriber(self._values_key, self._on_values),
        ]
        self._token = session.liveliness().declare_token(key(station, "display", "alive"))

    # -- zenoh threads: check, then one assignment -------------------------------------------
    def _on_screen(self, sample) -> None:
        try:
            self._pending = parse_screen(decode_json(sample, max_bytes=16 * 1024))
        except ValueError as exc:
            self.drops(self._screen_key, str(exc))

    def _on_values(self, sample) -> None:
        problem = encoding_problem(sample, self._values_key)
        try:
            if problem:
                raise ValueError(problem)
            self._values = unpack_values(sample.payload.to_bytes())
        except ValueError as exc:
            self.drops(self._values_key, str(exc))

    # -- drawing (main thread) -----------------------------------------------------------------
    def _pfd(self, display: str, full_scale_deg: float):
        from hoexp.station.pfd import PrimaryFlightDisplay

        pfd = self._pfds.get((display, full_scale_deg))
        if pfd is None:
            if len(self._pfds) > 16:
                self._pfds.clear()
            pfd = self._pfds[(display, full_scale_deg)] = PrimaryFlightDisplay(
                display, full_scale_deg, surface=self.surface
            )
        return pfd

    def _take_screen(self, now: float) -> bool:
        """Switch to a newly commanded screen, or back to waiting after a timed one; True if changed."""
        pending = self._pending
        if pending is not None:
            self._pending = None
            self.screen = pending
            self.until = now + pending.seconds if pending.seconds is not None else math.inf
            if pending.screen != "tracking":
                self._values = None  # values of an earlier run are never shown in the next
            return True
        if self.screen.screen in ("feedback", "break") and now >= self.until:
            self.screen, self.until = parse_screen(WAITING), math.inf
            return True
        return False

    def draw_frame(self, now: float | None = None) -> Frame:
        """Draw and flip one frame of the current screen; returns its report. `now`: the frame's
        time on the perf_counter clock (default: the clock; tests pass their own)."""
        start = time.perf_counter()
        t0 = start if now is None else now
        changed = self._take_screen(t0)
        s = self.screen
        pfd = self._pfd(s.display, s.full_scale_deg)
        k, published = -1, 0
        if s.screen == "tracking":
            v = self._values
            if v is None:
                pfd.draw(math.nan, math.nan, math.nan)
            else:
                pfd.draw(v.e_deg, v.f_t_deg, v.x_deg)
                k, published = v.k, v.published_ns
        elif s.screen == "countdown":
            pfd.draw_countdown(max(self.until - t0, 0.0) if s.seconds is not None else 0.0, s.title or "Get ready")
        elif s.screen == "feedback":
            rms = math.nan if s.rms_e_deg is None else s.rms_e_deg
            history = [math.nan if h is None else h for h in s.history]
            pfd.draw_feedback(rms, s.title, history)
        elif s.screen == "break":  # the time left counts down whatever the subtitle says
            pfd.draw_break(max(self.until - t0, 0.0) if s.seconds is not None else None, s.title or "Break", s.subtitle)
        else:
            pfd.draw_message(s.title or WAITING["title"], s.subtitle)
        self.pygame.display.flip()
        flip_ns = time.time_ns()
        report = Frame(self.frames, k, flip_ns, published, (time.perf_counter() - start) * 1e3, self.period_s * 1e3)
        self._frame_pub.put(FRAME.pack(*report))
        self.frames += 1
        if changed:
            self.screen_changes += 1
            self._shot_due = s.screen
        if self._shot_due and (s.screen != "tracking" or k >= 0):  # tracking: the first frame with values
            self._screenshot(self._shot_due)
            self._shot_due = ""
        return report

    def _screenshot(self, name: str) -> None:
        if self.screenshot_dir is None:
            return
        path = self.screenshot_dir / f"{self.screen_changes:03d}-{name}.png"
        self.pygame.image.save(self.surface, str(path))
        self.screenshots.append(path)

    def run(self, stop) -> None:
        """Draw frames at absolute deadlines of the frame period until `stop` (a threading.Event) is set."""
        pygame = self.pygame
        next_t = time.perf_counter()
        while not stop.is_set():
            for event in pygame.event.get():  # keep the window responsive; closing it is not the participant's
                if event.type == pygame.QUIT:
                    self.log("hoexp display: the window's close button is ignored; stop the process instead")
            self.draw_frame()
            next_t += self.period_s
            delay = next_t - time.perf_counter()
            if delay < 0:  # overran: skip the missed deadlines
                next_t += math.ceil(-delay / self.period_s) * self.period_s
                delay = next_t - time.perf_counter()
            stop.wait(max(delay, 0.0))

    def close(self) -> None:
        for thing in (self._token, *self._subs, self._frame_pub):
            try:
                thing.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
        self.pygame.display.quit()
