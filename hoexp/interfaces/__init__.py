"""The interfaces of a hoexp station as contracts: every zenoh key, its encoding and schema.

This is the one table that the publishers (their zenoh encodings), the lab network's access
control (:data:`hoexp.station.lab.ROLES`) and ``docs/interfaces.md`` are made from. It imports
neither zenoh nor the rest of hoexp (only its generator, ``generate.py``, reads the recording
schema and the signal table). The files a lab needs to talk to a station without hoexp's
code travel with the package (``importlib.resources.files("hoexp.interfaces")``):

``motion.h``
    The fixed 56-byte setpoint/state layout (:data:`MOTION_FORMAT`) as a C struct.
``json/<name>.schema.json``
    A JSON Schema (draft 2020-12) per JSON message, generated from the pydantic models of
    :mod:`hoexp.interfaces.messages` (``python -m hoexp.interfaces`` rewrites them; a test checks).
``proto/hoexp/tick_sample.proto``, ``proto/hoexp/run_info.proto``, ``proto/foxglove/Log.proto``
    The protobuf schemas of a recording's channels, rendered from the descriptors a recording
    embeds (:mod:`hoexp.interfaces.proto`; a test compares them with a fresh recording's).

Versioning: a schema name ends in ``/<major>``. Adding an optional JSON field keeps the major
(receivers ignore fields they do not know); renaming, removing or retyping a field, changing a
unit or the MOTION layout makes a new major, with the new name in the encoding.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = [
    "DELIVERIES",
    "INTERFACES",
    "MOTION_FIELDS",
    "MOTION_FORMAT",
    "MOTION_SCHEMA",
    "MOTION_SIZE",
    "RELEASE_TICK",
    "DISPLAY_FRAME_FIELDS",
    "DISPLAY_FRAME_FORMAT",
    "DISPLAY_FRAME_SCHEMA",
    "DISPLAY_VALUES_FIELDS",
    "DISPLAY_VALUES_FORMAT",
    "DISPLAY_VALUES_SCHEMA",
    "Interface",
    "encoding_text",
    "role_keys",
]

MOTION_FORMAT = "<16sq4d"
"""Python :mod:`struct` format of a setpoint and a state: little-endian, no padding, 56 bytes."""
MOTION_SIZE = struct.calcsize(MOTION_FORMAT)
"""56: token 16 + k 8 + four doubles."""
MOTION_SCHEMA = "hoexp.Motion/1"
"""Schema name of the MOTION payload (in its zenoh encoding)."""
MOTION_FIELDS: tuple[tuple[str, int, str, str, str], ...] = (
    ("token", 0, "uint8[16]", "", "the run's random token (16 bytes, opaque)"),
    ("k", 16, "int64", "tick", "tick index of the setpoint; in a state: of the setpoint applied last (-1: none)"),
    ("t", 24, "float64", "s", "run time of that tick; NaN in a state re-published without a new setpoint"),
    ("yaw", 32, "float64", "deg", "yaw angle"),
    ("rate", 40, "float64", "deg/s", "yaw rate"),
    ("acc", 48, "float64", "deg/s^2", "yaw acceleration"),
)
"""(name, byte offset, type, unit, meaning) of each MOTION field, in order."""
RELEASE_TICK = -1
"""A setpoint with this tick (and the owner's token; other values ignored) hands the platform back."""

DISPLAY_VALUES_FORMAT = "<qddddq"
"""The loop's per-tick display values (``display/values``, 48 bytes little-endian)."""
DISPLAY_VALUES_SCHEMA = "hoexp.DisplayValues/1"
DISPLAY_VALUES_FIELDS: tuple[tuple[str, int, str, str, str], ...] = (
    ("k", 0, "int64", "tick", "tick index of the values, 0 at the start of the run"),
    ("t", 8, "float64", "s", "run time of that tick"),
    ("e", 16, "float64", "deg", "tracking error e = f_t - x"),
    ("f_t", 24, "float64", "deg", "target f_t"),
    ("x", 32, "float64", "deg", "output (yaw) x"),
    ("published_ns", 40, "int64", "ns", "wall clock (Unix ns) when the loop put the message"),
)
"""(name, byte offset, type, unit, meaning) of each display-values field."""
DISPLAY_FRAME_FORMAT = "<qqqqff"
"""The display's per-frame report (``display/frame``, 40 bytes little-endian)."""
DISPLAY_FRAME_SCHEMA = "hoexp.DisplayFrame/1"
DISPLAY_FRAME_FIELDS: tuple[tuple[str, int, str, str, str], ...] = (
    ("frame", 0, "int64", "", "frame number since the display process started"),
    ("k", 8, "int64", "tick", "tick whose values the frame showed; -1 on a between-run screen"),
    ("flip_ns", 16, "int64", "ns", "wall clock (Unix ns) right after the frame was flipped"),
    ("published_ns", 24, "int64", "ns", "published_ns of the values shown (0 on a between-run screen)"),
    ("draw_ms", 32, "float32", "ms", "time to draw and flip the frame"),
    ("period_ms", 36, "float32", "ms", "the display's nominal frame period (1 / refresh rate)"),
)
"""(name, byte offset, type, unit, meaning) of each display-frame field."""


@dataclass(frozen=True)
class Interface:
    """One key expression below ``hoexp/<station>/``."""

    key: str
    """Below ``hoexp/<station>/``, e.g. ``motion/setpoint``."""
    publisher: str
    """The role that publishes it (:data:`hoexp.station.lab.ROLES`)."""
    kind: str
    """``put`` (samples) or ``token`` (a liveliness token)."""
    encoding: str
    """Zenoh encoding (MIME type); "" for a token."""
    schema: str
    """Schema name with its major version, the encoding's schema part; "" for a token."""
    rate: str
    """When it is published."""
    payload: str
    """What a sample holds, with units."""
    delivery: str = ""
    """For a ``put``: ``drop`` (a stream whose next sample supersedes this one: zenoh may drop it
    when the link is congested, the put never waits) or ``block`` (every sample counts: the put
    waits for room on the link rather than lose it). "" for a token."""

    @property
    def encoding_text(self) -> str:
        """The zenoh encoding as a string, ``<mime>;<schema>`` (what ``str(sample.encoding)`` gives)."""
        return f"{self.encoding};{self.schema}" if self.schema else self.encoding


_BINARY, _JSON = "application/octet-stream", "application/json"

INTERFACES: dict[str, Interface] = {
    i.key: i
    for i in (
        Interface(
            "motion/setpoint",
            "loop",
            "put",
            _BINARY,
            MOTION_SCHEMA,
            "every tick (100 Hz) of a run; a release (k = -1) when a run ends",
            "MOTION: token, k, t s, yaw deg, rate deg/s, acc deg/s^2 (the washout's output for tick k)",
            "drop",
        ),
        Interface(
            "platform/state",
            "platform",
            "put",
            _BINARY,
            MOTION_SCHEMA,
            "every tick period (100 Hz), setpoints or not",
            "MOTION: token and k of the setpoint applied last, its t (NaN if none new), yaw deg, rate deg/s, acc deg/s^2",
            "drop",
        ),
        Interface(
            "platform/alive",
            "platform",
            "token",
            "",
            "",
            "declared while the platform can move",
            "a liveliness token, no payload",
        ),
        Interface(
            "platform/rejected",
            "platform",
            "put",
            _JSON,
            "hoexp.PlatformRejected/1",
            "per refused setpoint: the first 10 of each reason, then every 100th",
            "reason, k, count",
            "drop",
        ),
        Interface(
            "loop/status",
            "loop",
            "put",
            _JSON,
            "hoexp.LoopStatus/1",
            "5 Hz during a run (every 20th tick); once when it ends",
            "running: run_id, condition, k, t s, in_window, max_lateness_ms, overruns, platform_alive, "
            "e_trace_deg (e deg, last 5 s at 10 Hz), e_trace_dt_s; idle: last",
            "drop",
        ),
        Interface(
            "recording/closed",
            "loop",
            "put",
            _JSON,
            "hoexp.RecordingClosed/1",
            "once per run, after its file is closed",
            "path, plan, subject, condition, run_id, run_kind, status (+ reason, rms_e_deg deg)",
            "block",
        ),
        Interface(
            "display/screen",
            "loop",
            "put",
            _JSON,
            "hoexp.DisplayScreen/1",
            "when the participant's screen changes: countdown before a run, tracking, feedback after it",
            "screen (waiting, countdown, tracking, feedback, break), title, subtitle, seconds s, display, "
            "full_scale_deg deg, rms_e_deg deg, history deg",
            "block",
        ),
        Interface(
            "display/values",
            "loop",
            "put",
            _BINARY,
            DISPLAY_VALUES_SCHEMA,
            "every tick (100 Hz) of a run with the session display",
            "DISPLAY_VALUES: k, t s, e deg, f_t deg, x deg, published_ns (Unix ns)",
            "drop",
        ),
        Interface(
            "display/frame",
            "display",
            "put",
            _BINARY,
            DISPLAY_FRAME_SCHEMA,
            "every frame the display process draws (its refresh rate, e.g. 60 Hz)",
            "DISPLAY_FRAME: frame, k shown, flip_ns (Unix ns), published_ns of the values, draw_ms, period_ms",
            "drop",
        ),
        Interface(
            "display/alive",
            "display",
            "token",
            "",
            "",
            "declared while the participant's display process runs",
            "a liveliness token, no payload",
        ),
        Interface(
            "analysis/summary",
            "analysis",
            "put",
            _JSON,
            "hoexp.AnalysisSummary/1",
            "once per analysed measurement run",
            "file, subject, condition, run_id, critical_c, n_models, selected orders and VAF % per c",
            "block",
        ),
        Interface(
            "analysis/error",
            "analysis",
            "put",
            _JSON,
            "hoexp.AnalysisError/1",
            "per announcement or file the service could not analyse",
            "path, error",
            "block",
        ),
        Interface(
            "analysis/alive",
            "analysis",
            "token",
            "",
            "",
            "declared while the analysis service runs",
            "a liveliness token, no payload",
        ),
        Interface(
            "router/alive",
            "router",
            "token",
            "",
            "",
            "declared while `hoexp router` (the station's dedicated router) runs",
            "a liveliness token, no payload",
        ),
    )
}
"""Every key of a station, in the order of ``docs/interfaces.md``."""


def encoding_text(key: str) -> str:
    """The zenoh encoding of `key` (below ``hoexp/<station>/``) as text; KeyError for a key not in the table."""
    return INTERFACES[key].encoding_text


DELIVERIES = ("drop", "block")
"""The values of :attr:`Interface.delivery` for a put."""


def role_keys(role: str, kind: str = "put") -> tuple[str, ...]:
    """The keys `role` publishes (``kind="put"``) or declares tokens on (``kind="token"``), in table order."""
    return tuple(i.key for i in INTERFACES.values() if i.publisher == role and i.kind == kind)
