"""The session display's messages: packing, and checking everything the display receives.

Three keys below ``hoexp/<station>/display/`` (:data:`hoexp.interfaces.INTERFACES`):

``screen``
    JSON :class:`hoexp.interfaces.messages.DisplayScreen` (loop -> display), a few per run.
``values``
    48 bytes :data:`~hoexp.interfaces.DISPLAY_VALUES_FORMAT` (loop -> display), every tick:
    k, t s, e deg, f_t deg, x deg, published_ns (wall clock, Unix ns).
``frame``
    40 bytes :data:`~hoexp.interfaces.DISPLAY_FRAME_FORMAT` (display -> loop), every frame:
    frame, k shown, flip_ns, published_ns of the values shown, draw_ms, period_ms.

Receivers call :func:`parse_screen`, :func:`unpack_values` or :func:`unpack_frame`, which raise
ValueError saying why for anything malformed (wrong encoding or size, non-finite or out-of-range
numbers, unknown screen names, oversized texts); :class:`Drops` counts and logs those, so that a
bad message is dropped and never stops a process.
"""

from __future__ import annotations

import math
import struct
import sys
from collections import Counter
from typing import NamedTuple

from hoexp.interfaces import DISPLAY_FRAME_FORMAT, DISPLAY_VALUES_FORMAT

__all__ = [
    "FRAME",
    "MAX_DEG",
    "VALUES",
    "Drops",
    "Frame",
    "Values",
    "pack_frame",
    "pack_values",
    "parse_screen",
    "unpack_frame",
    "unpack_values",
]

VALUES = struct.Struct(DISPLAY_VALUES_FORMAT)
FRAME = struct.Struct(DISPLAY_FRAME_FORMAT)
MAX_DEG = 1e6
"""Largest |e|, |f_t|, |x| accepted, deg (the display clamps to its scale anyway)."""
MAX_TICK = 10**9
"""Largest tick accepted (about 116 days at 100 Hz)."""


class Values(NamedTuple):
    """One tick's display values (deg) and when the loop published them (Unix ns)."""

    k: int
    t_s: float
    e_deg: float
    f_t_deg: float
    x_deg: float
    published_ns: int


class Frame(NamedTuple):
    """One drawn frame, as the display reports it."""

    frame: int
    k: int
    flip_ns: int
    published_ns: int
    draw_ms: float
    period_ms: float


def pack_values(k: int, t_s: float, e_deg: float, f_t_deg: float, x_deg: float, published_ns: int) -> bytes:
    """The 48-byte ``display/values`` payload."""
    return VALUES.pack(k, t_s, e_deg, f_t_deg, x_deg, published_ns)


def pack_frame(frame: Frame) -> bytes:
    """The 40-byte ``display/frame`` payload."""
    return FRAME.pack(*frame)


def _size(raw: bytes, expected: int, what: str) -> None:
    if len(raw) != expected:
        raise ValueError(f"{what} of {len(raw)} bytes (expected {expected})")


def unpack_values(raw: bytes) -> Values:
    """Checked display values: 48 bytes, 0 <= k <= 1e9, finite t >= 0, |values| <= 1e6 deg, published_ns > 0."""
    _size(raw, VALUES.size, "display values")
    v = Values(*VALUES.unpack(raw))
    if not 0 <= v.k <= MAX_TICK:
        raise ValueError(f"display values with tick {v.k} (allowed 0 to {MAX_TICK})")
    if not (math.isfinite(v.t_s) and v.t_s >= 0):
        raise ValueError(f"display values with run time {v.t_s!r} (a finite number >= 0 is allowed)")
    for name in ("e_deg", "f_t_deg", "x_deg"):
        value = getattr(v, name)
        if not (math.isfinite(value) and abs(value) <= MAX_DEG):
            raise ValueError(f"display values with {name} = {value!r} (finite, |value| <= {MAX_DEG:g} deg)")
    if v.published_ns <= 0:
        raise ValueError(f"display values with published_ns = {v.published_ns} (a Unix time in ns is expected)")
    return v


def unpack_frame(raw: bytes) -> Frame:
    """A checked frame report: 40 bytes, frame >= 0, k >= -1, flip_ns > 0, finite non-negative times."""
    _size(raw, FRAME.size, "display frame")
    f = Frame(*FRAME.unpack(raw))
    if f.frame < 0 or f.k < -1 or f.k > MAX_TICK or f.flip_ns <= 0 or f.published_ns < 0:
        raise ValueError(f"display frame with frame {f.frame}, k {f.k}, flip_ns {f.flip_ns}: out of range")
    for name in ("draw_ms", "period_ms"):
        value = getattr(f, name)
        if not (math.isfinite(value) and 0 <= value <= 1e5):
            raise ValueError(f"display frame with {name} = {value!r} (0 to 1e5 ms)")
    return f


def parse_screen(data: dict):
    """A :class:`~hoexp.interfaces.messages.DisplayScreen` from a decoded JSON object; ValueError
    (one line naming the field) for an unknown screen, a value out of its bounds, a text too long."""
    from pydantic import ValidationError

    from hoexp.interfaces.messages import DisplayScreen

    try:
        return DisplayScreen.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        raise ValueError(f"display screen: {where}: {first['msg']} (got {str(first.get('input'))[:60]!r})") from None


class Drops:
    """Counts dropped messages by reason; logs the first `first` of each reason, then every `every`-th."""

    def __init__(self, log=None, first: int = 10, every: int = 100):
        self.counts: Counter[str] = Counter()
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.first, self.every = first, every

    def __call__(self, key: str, reason: str) -> None:
        kind = reason.split(" (")[0][:80]
        self.counts[kind] += 1
        n = self.counts[kind]
        if n <= self.first or n % self.every == 0:
            self.log(f"hoexp display: dropped a message on {key}: {reason} ({n} so far)")

    @property
    def total(self) -> int:
        return sum(self.counts.values())
