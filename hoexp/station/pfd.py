"""The primary flight display (PFD): compensatory and pursuit yaw displays (paper Figs. 1b, 2b).

Both displays share one horizontal scale spanning +-``full_scale_deg`` (the plan's
``display.full_scale_deg``) across the width. **Positive values are drawn to the right.**

* compensatory: only the error e = f_t - x, as a green vertical line moving against the fixed
  white reference symbol at the centre (e > 0: the line is right of the centre; a right stick
  deflection increases x and so moves it back).
* pursuit: the target f_t (yellow marker, top) and the output x (green aircraft symbol,
  bottom) on the same scale; the error is their horizontal separation (grey line).

Values beyond full scale are drawn at the scale's end with an outward arrow (the off-scale
cue); non-finite values are not drawn. The static scale is rendered once.
:class:`RenderLoop` draws at the display's rate from the newest values handed in with a
non-blocking :meth:`RenderLoop.update`, so drawing never holds up the 100 Hz tick.
"""

from __future__ import annotations

import math

import numpy as np
import pygame

from hoexp.station.palette import BLACK, GREEN, GREY, WHITE, YELLOW  # noqa: F401  (part of this API)

DISPLAYS = ("compensatory", "pursuit")


def open_window(size=(800, 600), fullscreen: bool = False, title: str = "hoexp PFD") -> pygame.Surface:
    """Open the PFD window (the caller owns it) and return its surface."""
    pygame.display.init()
    pygame.font.init()
    surface = pygame.display.set_mode(size, pygame.FULLSCREEN if fullscreen else 0)
    pygame.display.set_caption(title)
    pygame.mouse.set_visible(not fullscreen)
    return surface


def _nice_step(full_scale: float) -> float:
    """Smallest 1-2-5 step giving at most four labelled ticks per side."""
    exponent = math.floor(math.log10(full_scale / 4.0))
    for base in (1.0, 2.0, 5.0, 10.0):
        step = base * 10.0**exponent
        if full_scale / step <= 4.0 + 1e-9:
            return step
    return 10.0 ** (exponent + 1)


def _scalar(value) -> float:
    """A float from a scalar or the first element of an array (the batch-of-one values)."""
    if isinstance(value, (float, int)):  # numpy float64 included
        return float(value)
    return float(np.asarray(value, float).reshape(-1)[0])


def break_left_text(seconds_left: float) -> str:
    """The time left of a break as m:ss, rounded up to whole seconds (89.2 s: '1:30', 0: '0:00')."""
    left = max(0, math.ceil(seconds_left - 1e-9)) if math.isfinite(seconds_left) else 0
    minutes, seconds = divmod(left, 60)
    return f"{minutes}:{seconds:02d}"


class PrimaryFlightDisplay:
    """Draws the tracking display and the between-run screens onto a pygame Surface.

    Parameters
    ----------
    display : {'compensatory', 'pursuit'}
        The condition's display (``Condition.display``).
    full_scale_deg : float
        Half-width of the scale, deg (``Plan.display.full_scale_deg``).
    size : (int, int)
        Size of the offscreen surface created when `surface` is None.
    surface : pygame.Surface, optional
        Where to draw, e.g. the window from :func:`open_window`; its size wins over `size`.
    """

    def __init__(self, display: str, full_scale_deg: float, size=(800, 600), surface: pygame.Surface | None = None):
        if display not in DISPLAYS:
            raise ValueError(f"display must be one of {DISPLAYS}, got {display!r}")
        if not (full_scale_deg > 0 and math.isfinite(full_scale_deg)):
            raise ValueError(f"full_scale_deg must be a positive number, got {full_scale_deg!r}")
        pygame.font.init()
        self.display = display
        self.full_scale_deg = float(full_scale_deg)
        self.surface = surface if surface is not None else pygame.Surface(size)
        w, h = self.surface.get_size()
        self.size = (w, h)
        self.margin_px = max(48, round(0.075 * w))
        """Room left and right of the scale for the off-scale arrows."""
        self.centre_px = w / 2.0
        self.px_per_deg = (w / 2.0 - self.margin_px) / self.full_scale_deg
        self.y_centre = round(0.45 * h)
        """Height of the reference symbol (compensatory) and the output symbol (pursuit)."""
        self.y_scale = round(0.62 * h)
        self.y_top = round(0.22 * h)
        self.bar_half = max(2, round(w / 266))  # odd line width 2*bar_half+1: its mean column is the value
        self._fonts: dict[int, pygame.font.Font] = {}
        self._text_cache: dict[tuple, pygame.Surface] = {}
        self._background = self._render_scale()

    @classmethod
    def for_condition(cls, plan, condition: str, size=(800, 600), surface=None) -> PrimaryFlightDisplay:
        """The display of `condition` with the plan's scale."""
        return cls(plan.conditions[condition].display, plan.display.full_scale_deg, size, surface)

    # -- geometry -----------------------------------------------------------------------------
    def to_px(self, value_deg: float) -> int:
        """Column of a value on the scale, clamped to the scale's ends."""
        v = min(max(value_deg, -self.full_scale_deg), self.full_scale_deg)
        return int(round(self.centre_px + v * self.px_per_deg))

    def _font(self, size: int) -> pygame.font.Font:
        if size not in self._fonts:
            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]

    def text(self, string: str, size: int, color=WHITE) -> pygame.Surface:
        """A rendered text surface, cached (between-run screens repeat their texts)."""
        key = (string, size, color)
        cached = self._text_cache.get(key)
        if cached is None:
            if len(self._text_cache) > 512:
                self._text_cache.clear()
            cached = self._text_cache[key] = self._font(size).render(string, True, color)
        return cached

    def _render_scale(self) -> pygame.Surface:
        """The static part of the tracking display: scale, ticks, labels and (compensatory) the
        fixed centre reference, rendered once."""
        w, h = self.size
        bg = pygame.Surface((w, h))
        bg.fill(BLACK)
        fs, y = self.full_scale_deg, self.y_scale
        pygame.draw.line(bg, WHITE, (self.to_px(-fs), y), (self.to_px(fs), y), 3)
        major = _nice_step(fs)
        minor = major / 5.0
        label_size = max(14, round(h / 27))
        n = int(math.floor(fs / minor + 1e-9))
        for i in range(-n, n + 1):
            v = i * minor
            is_major = i % 5 == 0
            length = round(h / 30) if is_major else round(h / 60)
            px = self.to_px(v)
            pygame.draw.line(bg, WHITE, (px, y), (px, y - length), 3 if is_major else 1)
            if is_major:
                label = self.text(f"{v:g}", label_size)
                bg.blit(label, label.get_rect(midtop=(px, y + 8)))
        for end in (-fs, fs):  # end stops, whether or not they fall on a tick
            px = self.to_px(end)
            pygame.draw.line(bg, WHITE, (px, y + 6), (px, y - round(h / 20)), 3)
        unit = self.text("deg", label_size, GREY)
        bg.blit(unit, unit.get_rect(topright=(self.to_px(fs), y + 12 + label_size)))
        if self.display == "compensatory":
            self._draw_aircraft(bg, round(self.centre_px), WHITE)
        surface = pygame.display.get_surface()
        if surface is not None and surface is self.surface:
            bg = bg.convert()
        return bg

    def _draw_aircraft(self, target: pygame.Surface, px: int, color, dot: bool = True) -> None:
        """Wings either side of a gap at the centre height, with a centre dot."""
        w, h = self.size
        wing, gap, thick = round(w / 11), round(w / 40), max(3, round(h / 120))
        y = self.y_centre
        pygame.draw.rect(target, color, (px - gap - wing, y - thick // 2, wing, thick))
        pygame.draw.rect(target, color, (px + gap + 1, y - thick // 2, wing, thick))
        if dot:
            pygame.draw.rect(target, color, (px - thick // 2, y + gap, thick, thick))

    def _off_scale(self, value: float, y: int, color) -> bool:
        """Outward arrow beyond the scale end for values past full scale; True if drawn."""
        if abs(value) <= self.full_scale_deg:
            return False
        side = 1 if value > 0 else -1
        base = self.to_px(side * self.full_scale_deg) + side * round(self.margin_px * 0.2)
        tip = base + side * round(self.margin_px * 0.55)
        half = round(self.margin_px * 0.3)
        pygame.draw.polygon(self.surface, color, [(base, y - half), (tip, y), (base, y + half)])
        return True

    def _vbar(self, px: int, y0: int, y1: int, color) -> None:
        pygame.draw.rect(self.surface, color, (px - self.bar_half, y0, 2 * self.bar_half + 1, y1 - y0))

    # -- tracking display ---------------------------------------------------------------------
    def draw(self, e_deg, f_t_deg=0.0, x_deg=0.0) -> None:
        """Draw one tracking frame (the caller flips the window).

        Parameters
        ----------
        e_deg : float or array
            Error e = f_t - x, deg (the only value the compensatory display shows).
        f_t_deg, x_deg : float or array
            Target and output, deg (pursuit only).
        """
        s = self.surface
        s.blit(self._background, (0, 0))
        if self.display == "compensatory":
            e = _scalar(e_deg)
            if math.isfinite(e):
                self._vbar(self.to_px(e), self.y_top, self.y_scale - 2, GREEN)
                self._off_scale(e, self.y_centre, GREEN)
            return
        f_t, x = _scalar(f_t_deg), _scalar(x_deg)
        y_mid = (self.y_top + self.y_centre) // 2
        if math.isfinite(f_t) and math.isfinite(x):
            pygame.draw.line(s, GREY, (self.to_px(x), y_mid), (self.to_px(f_t), y_mid), 2)
        if math.isfinite(f_t):
            px, head = self.to_px(f_t), round(self.size[1] / 40)
            self._vbar(px, self.y_top, y_mid, YELLOW)
            pygame.draw.polygon(s, YELLOW, [(px - head, y_mid), (px + head, y_mid), (px, y_mid + head)])
            self._off_scale(f_t, self.y_top + head, YELLOW)
        if math.isfinite(x):
            px = self.to_px(x)
            self._draw_aircraft(s, px, GREEN, dot=False)
            self._vbar(px, self.y_centre - 2, self.y_scale - 2, GREEN)
            self._off_scale(x, self.y_centre, GREEN)

    # -- between-run screens ------------------------------------------------------------------
    def _centred(self, string: str, size: int, y: int, color=WHITE) -> pygame.Rect:
        img = self.text(string, size, color)
        return self.surface.blit(img, img.get_rect(center=(self.size[0] // 2, y)))

    def draw_message(self, title: str, subtitle: str = "") -> pygame.Rect:
        """A "get ready" style screen; returns the title's rectangle."""
        w, h = self.size
        self.surface.fill(BLACK)
        rect = self._centred(title, round(h / 8), round(0.42 * h))
        if subtitle:
            self._centred(subtitle, round(h / 17), round(0.58 * h), GREY)
        return rect

    def draw_countdown(self, seconds_left: float, title: str = "Get ready") -> pygame.Rect:
        """Whole seconds left (rounded up) in large digits; returns the digits' rectangle."""
        w, h = self.size
        self.surface.fill(BLACK)
        self._centred(title, round(h / 12), round(0.25 * h), GREY)
        n = max(0, math.ceil(seconds_left - 1e-9))
        return self._centred(str(n), round(h / 2.5), round(0.57 * h), YELLOW)

    def draw_break(self, seconds_left: float | None, title: str = "Break", subtitle: str = "") -> pygame.Rect | None:
        """A break: the title, the time left as m:ss (rounded up to whole seconds) in large
        digits and the subtitle below; returns the time's rectangle (None: no time given)."""
        w, h = self.size
        self.surface.fill(BLACK)
        self._centred(title, round(h / 8), round(0.28 * h))
        rect = None
        if seconds_left is not None:
            rect = self._centred(break_left_text(seconds_left), round(h / 4), round(0.52 * h), YELLOW)
        if subtitle:
            self._centred(subtitle, round(h / 17), round(0.74 * h), GREY)
        return rect

    def draw_feedback(self, rms_e_deg: float, run_label: str, history=(), labels=()) -> pygame.Rect:
        """RMS error of the run just done, with the earlier runs of this condition as bars.

        Parameters
        ----------
        rms_e_deg : float
            RMS tracking error of the measurement window, deg (nan: run ended early).
        run_label : str
            Shown as the title, e.g. ``"C1 - training run 3"``.
        history : sequence of float
            RMS errors of the previous runs of this condition, oldest first.
        labels : sequence of str
            The bar of each earlier run, e.g. ``T1``, ``T2``, ``M1`` (training, measurement); without
            one label per value the bars are numbered 1, 2, ... The run just done is ``now``.

        Returns
        -------
        pygame.Rect
            Where the RMS text was drawn.
        """
        w, h = self.size
        self.surface.fill(BLACK)
        self._centred(run_label, round(h / 14), round(0.10 * h), GREY)
        good = math.isfinite(rms_e_deg)
        rms_text = f"RMS error  {rms_e_deg:.2f} deg" if good else "run ended early: no score"
        rect = self._centred(rms_text, round(h / 9), round(0.24 * h), GREEN if good else YELLOW)
        values = [float(v) for v in history] + [float(rms_e_deg)]
        names = [str(label) for label in labels] if len(labels) == len(values) - 1 else []
        names = (names or [str(i + 1) for i in range(len(values) - 1)]) + ["now"]
        finite = [v for v in values if math.isfinite(v)]
        if len(values) < 2 or not finite:
            return rect
        prev = [v for v in values[:-1] if math.isfinite(v)]
        if good and prev:
            change = 100.0 * (rms_e_deg - prev[-1]) / prev[-1] if prev[-1] > 0 else 0.0
            self._centred(
                f"previous {prev[-1]:.2f} deg  ({change:+.0f} %)    best before {min(prev):.2f} deg",
                round(h / 20),
                round(0.34 * h),
                WHITE,
            )
        top, bottom = round(0.44 * h), round(0.86 * h)
        slot = min(round(0.8 * w / len(values)), round(w / 8))
        x0 = (w - slot * len(values)) // 2
        vmax = max(finite)
        small = round(h / 28)
        for i, v in enumerate(values):
            cx = x0 + slot * i + slot // 2
            last = i == len(values) - 1
            color = GREEN if last else WHITE
            if math.isfinite(v):
                bar = max(2, round((bottom - top) * v / vmax))
                pygame.draw.rect(self.surface, color, (cx - slot // 3, bottom - bar, 2 * (slot // 3), bar))
                img = self.text(f"{v:.2f}", small, color)
                self.surface.blit(img, img.get_rect(midbottom=(cx, bottom - bar - 4)))
            img = self.text(names[i], small, GREY)
            self.surface.blit(img, img.get_rect(midtop=(cx, bottom + 6)))
        pygame.draw.line(self.surface, GREY, (x0, bottom), (x0 + slot * len(values), bottom), 1)
        return rect
