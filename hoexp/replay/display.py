"""The participant's display as rerun entities: the PFD's static frame once, then its markers
(error bar, target and output symbols, off-scale arrows) per tick, from the recorded signals."""

from __future__ import annotations

import io
import math
import os
import time
from dataclasses import dataclass

import numpy as np
import rerun as rr

from hoexp.replay.timelines import time_columns
from hoexp.station.palette import GREEN as _GREEN
from hoexp.station.palette import GREY as _GREY
from hoexp.station.palette import YELLOW as _YELLOW

__all__ = ["DISPLAY_SIZE", "DisplayGeometry", "display_geometry", "send_display", "send_display_static"]

DISPLAY_SIZE = (800, 600)
"""Pixel frame of the replayed display (the PFD's default window size)."""


@dataclass(frozen=True)
class DisplayGeometry:
    """Where the PFD draws its markers (taken from :class:`hoexp.pfd.PrimaryFlightDisplay`)."""

    display: str
    full_scale_deg: float
    size: tuple[int, int]
    centre_px: float
    px_per_deg: float
    margin_px: int
    y_top: int
    y_centre: int
    y_scale: int
    bar_half: int
    background_png: bytes

    def column(self, values: np.ndarray) -> np.ndarray:
        """Pixel column of values (clamped to the scale's ends), as the PFD rounds it."""
        v = np.clip(np.nan_to_num(values, nan=0.0), -self.full_scale_deg, self.full_scale_deg)
        return np.round(self.centre_px + v * self.px_per_deg)


def display_geometry(display: str, full_scale_deg: float) -> DisplayGeometry:
    """Geometry and static background of the display `display` (``'compensatory'``/``'pursuit'``).

    The PFD class itself draws the background (scale, ticks, labels, compensatory reference),
    offscreen, so the replay shows exactly the participant's scale.
    """
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    from hoexp.station.pfd import PrimaryFlightDisplay

    pfd = PrimaryFlightDisplay(display, full_scale_deg, size=DISPLAY_SIZE)
    pfd.draw(math.nan, math.nan, math.nan)  # non-finite values draw nothing: the static frame
    buf = io.BytesIO()
    pygame.image.save(pfd.surface, buf, "background.png")
    return DisplayGeometry(
        display,
        pfd.full_scale_deg,
        pfd.size,
        pfd.centre_px,
        pfd.px_per_deg,
        pfd.margin_px,
        pfd.y_top,
        pfd.y_centre,
        pfd.y_scale,
        pfd.bar_half,
        buf.getvalue(),
    )


def send_display_static(rec: rr.RecordingStream, geom: DisplayGeometry) -> None:
    """The static part of the display: background image and the markers' colours and widths."""
    rec.log(
        "display/background",
        rr.EncodedImage(contents=geom.background_png, media_type="image/png", draw_order=-10.0),
        static=True,
    )
    h = geom.size[1]
    bar, thick = geom.bar_half + 0.5, max(3, round(h / 120)) / 2
    styles = {
        "e/bar": (_GREEN, bar),
        "e/off_scale": (_GREEN, 2.0),
        "e/line": (_GREY, 1.0),
        "f_t/bar": (_YELLOW, bar),
        "f_t/head": (_YELLOW, 2.0),
        "f_t/off_scale": (_YELLOW, 2.0),
        "x/wings": (_GREEN, thick),
        "x/bar": (_GREEN, bar),
        "x/off_scale": (_GREEN, 2.0),
    }
    wanted = ("e/bar", "e/off_scale") if geom.display == "compensatory" else [k for k in styles if k[:3] != "e/b"]
    for name in wanted:
        color, radius = styles[name]
        rec.log(f"display/{name}", rr.LineStrips2D.from_fields(colors=color, radii=radius), static=True)


def _strips(rec, entity: str, indexes, strips: np.ndarray, shown: np.ndarray, per_row: int = 1) -> None:
    """Send one row per tick: `per_row` strips where `shown`, none elsewhere (the marker vanishes)."""
    keep = np.repeat(shown, per_row)
    lengths = np.where(shown, per_row, 0)
    columns = rr.LineStrips2D.columns(strips=strips[keep]).partition(lengths)
    rec.send_columns(f"display/{entity}", indexes=indexes, columns=columns)
    time.sleep(0)  # let a thread waiting for the GIL (a live run's tick) in between


def _off_scale(geom: DisplayGeometry, values: np.ndarray, y: float) -> tuple[np.ndarray, np.ndarray]:
    """Outward arrows beyond the scale ends (closed triangles), and where they are drawn."""
    side = np.sign(np.nan_to_num(values))
    shown = np.isfinite(values) & (np.abs(values) > geom.full_scale_deg)
    base = geom.column(side * geom.full_scale_deg) + side * round(geom.margin_px * 0.2)
    tip = base + side * round(geom.margin_px * 0.55)
    half = round(geom.margin_px * 0.3)
    n = len(values)
    pts = np.empty((n, 4, 2))
    pts[:, [0, 3], 0], pts[:, 1, 0], pts[:, 2, 0] = base[:, None], tip, base
    pts[:, [0, 3], 1], pts[:, 1, 1], pts[:, 2, 1] = y - half, y, y + half
    return pts, shown


def _vbar(px: np.ndarray, y0: float, y1: float) -> np.ndarray:
    pts = np.empty((len(px), 2, 2))
    pts[:, :, 0] = (px + 0.5)[:, None]  # the bar covers columns px-bar_half..px+bar_half
    pts[:, 0, 1], pts[:, 1, 1] = y0, y1
    return pts


def send_display(rec: rr.RecordingStream, signals: dict[str, np.ndarray], geom: DisplayGeometry) -> None:
    """Send the display's moving markers for every tick, as the PFD draws them.

    Compensatory: only the error e (green bar against the fixed reference). Pursuit: target
    f_t (yellow bar and head), output x (green aircraft) and the grey line between them.
    Values past full scale are drawn at the scale end with an outward arrow; non-finite values
    are not drawn (an empty row, so the marker disappears at that tick).
    """
    if len(signals["t"]) == 0:
        return
    idx = time_columns(signals)
    if geom.display == "compensatory":
        e = np.asarray(signals["e"], np.float64)
        _strips(rec, "e/bar", idx, _vbar(geom.column(e), geom.y_top, geom.y_scale - 2), np.isfinite(e))
        _strips(rec, "e/off_scale", idx, *_off_scale(geom, e, geom.y_centre))
        return
    f_t, x = (np.asarray(signals[k], np.float64) for k in ("f_t", "x"))
    w, h = geom.size
    y_mid, head = (geom.y_top + geom.y_centre) // 2, round(h / 40)
    px_t, px_x = geom.column(f_t), geom.column(x)
    n = len(f_t)
    line = np.empty((n, 2, 2))
    line[:, 0, 0], line[:, 1, 0], line[:, :, 1] = px_x, px_t, y_mid
    _strips(rec, "e/line", idx, line, np.isfinite(f_t) & np.isfinite(x))
    _strips(rec, "f_t/bar", idx, _vbar(px_t, geom.y_top, y_mid), np.isfinite(f_t))
    tri = np.empty((n, 4, 2))
    tri[:, :, 0] = px_t[:, None] + np.array([-head, head, 0, -head])
    tri[:, :, 1] = y_mid + np.array([0, 0, head, 0])
    _strips(rec, "f_t/head", idx, tri, np.isfinite(f_t))
    _strips(rec, "f_t/off_scale", idx, *_off_scale(geom, f_t, geom.y_top + head))
    wing, gap, thick = round(w / 11), round(w / 40), max(3, round(h / 120))
    y_wing = geom.y_centre - thick // 2 + thick / 2
    wings = np.empty((n, 2, 2, 2))  # tick, wing, point, xy
    wings[:, 0, 0, 0], wings[:, 0, 1, 0] = px_x - gap - wing, px_x - gap
    wings[:, 1, 0, 0], wings[:, 1, 1, 0] = px_x + gap + 1, px_x + gap + 1 + wing
    wings[..., 1] = y_wing
    _strips(rec, "x/wings", idx, wings.reshape(2 * n, 2, 2), np.isfinite(x), per_row=2)
    _strips(rec, "x/bar", idx, _vbar(px_x, geom.y_centre - 2, geom.y_scale - 2), np.isfinite(x))
    _strips(rec, "x/off_scale", idx, *_off_scale(geom, x, geom.y_centre))
