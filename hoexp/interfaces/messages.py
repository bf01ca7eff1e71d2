"""The JSON messages of a station as pydantic models: one source for their JSON Schemas and checks.

Every JSON message hoexp puts on zenoh is one of these (the schema name, with its major version,
is in the sample's encoding: ``application/json;hoexp.RecordingClosed/1``). Numbers are finite:
where hoexp has no finite value (an aborted run's RMS error, a VAF that could not be computed)
the field is ``null`` (:func:`hoexp.station.transport.publish_json` turns NaN and infinities into
``null``; ``critical_c`` spells an infinite value ``"inf"``/``"-inf"``). The models allow fields
they do not name (a newer minor version may add some; receivers ignore them).

``python -m hoexp.interfaces`` writes :func:`json_schema` of each to ``json/<name>.schema.json``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, RootModel, TypeAdapter, model_validator

__all__ = [
    "MESSAGES",
    "AnalysisError",
    "AnalysisSummary",
    "DisplayFigures",
    "DisplayScreen",
    "LoopStatus",
    "LoopStatusIdle",
    "LoopStatusRunning",
    "PlatformRejected",
    "RecordingClosed",
    "SelectedModel",
    "json_schema",
]

RunStatus = Literal["completed", "invalid", "aborted"]


class _Message(BaseModel):
    model_config = ConfigDict(extra="allow")


class PlatformRejected(_Message):
    """platform/rejected: a setpoint the platform refused."""

    reason: str = Field(description="why, in words (e.g. 'non-finite setpoint', 'setpoint of another run ...')")
    k: int | None = Field(description="tick of the refused setpoint; null if it could not be read (wrong size)")
    count: int = Field(ge=1, description="setpoints refused for this reason since the platform started")


SCREENS = ("waiting", "countdown", "tracking", "feedback", "break")
"""The participant's screens (``display/screen``)."""
MAX_TEXT = 200
"""Longest title or subtitle a display accepts, characters."""
MAX_HISTORY = 100
"""Most earlier RMS values a feedback screen shows."""

Text = Annotated[str, Field(max_length=MAX_TEXT)]
Degrees = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]
MAX_LABEL = 8
"""Longest label of a feedback bar, characters."""
Label = Annotated[str, Field(max_length=MAX_LABEL)]


class DisplayScreen(_Message):
    """display/screen: what the participant's display shows until the next screen command."""

    screen: Literal["waiting", "countdown", "tracking", "feedback", "break"] = Field(
        description="waiting for the next run; get-ready countdown; the tracking display (drawn from "
        "display/values); RMS feedback with the trend; a break with the time left"
    )
    title: Text = Field(default="", description="the screen's title, e.g. 'Get ready' or 'C3 training 1'")
    subtitle: Text = Field(default="", description="a second line")
    seconds: float | None = Field(
        default=None,
        ge=0,
        le=3600,
        allow_inf_nan=False,
        description="countdown and break: s left from receipt; feedback: s shown before 'waiting'",
    )
    display: Literal["compensatory", "pursuit"] = Field(
        default="compensatory", description="countdown/tracking: the condition's display"
    )
    full_scale_deg: float = Field(
        default=10.0, gt=0, le=180, allow_inf_nan=False, description="countdown/tracking: half-width of the scale, deg"
    )
    rms_e_deg: float | None = Field(
        default=None, ge=0, le=1e6, allow_inf_nan=False, description="feedback: this run's RMS error, deg; null: none"
    )
    history: list[Degrees | None] = Field(
        default_factory=list, max_length=MAX_HISTORY, description="feedback: earlier RMS errors, deg, oldest first"
    )
    history_labels: list[Label] = Field(
        default_factory=list,
        max_length=MAX_HISTORY,
        description="feedback: the label of each history bar (T1, T2: training; M1: measurement), one per "
        "history value; empty (older senders): the bars are numbered 1, 2, ...",
    )

    @model_validator(mode="after")
    def _one_label_per_bar(self):
        if self.history_labels and len(self.history_labels) != len(self.history):
            raise ValueError(
                f"history_labels has {len(self.history_labels)} labels for {len(self.history)} history values"
            )
        return self


class DisplayFigures(_Message):
    """The display-frame figures of one run (from the display/frame messages it recorded)."""

    frames: int = Field(ge=0, description="tracking frames drawn during the run")
    interval_median_ms: float | None = Field(description="median interval between those frames' flips, ms")
    interval_max_ms: float | None = Field(description="largest interval between flips, ms")
    dropped_frames: int = Field(ge=0, description="intervals longer than 1.5 nominal frame periods")
    lag_median_ms: float | None = Field(description="median time from the values' publication to the flip, ms")
    lag_p95_ms: float | None = Field(description="95th percentile of that lag, ms")
    lag_max_ms: float | None = Field(description="largest lag, ms")


class QualityFailure(_Message):
    """One figure of a run that broke its limit in the plan's ``quality`` section."""

    figure: str = Field(description="e.g. dropped_frame_fraction, display_lag_p95_ms, overruns")
    value: float = Field(description="the run's figure")
    limit: float = Field(description="the plan's limit it is above")
    text: str = Field(description="in words, e.g. 'dropped 38 % of display frames > 5 %'")


class RunQuality(_Message):
    """A run's quality verdict (hoexp.experiment.quality): its figures against the plan's limits."""

    verdict: Literal["ok", "below quality"]
    failed: list[QualityFailure] = Field(default_factory=list, description="the broken limits, empty if ok")
    figures: dict[str, float | None] = Field(
        default_factory=dict, description="every figure judged; null where it does not apply to the run"
    )


class RecordingClosed(_Message):
    """recording/closed: a run's file is closed (the analysis service picks up completed measurement runs)."""

    path: str = Field(description="the MCAP file, absolute or relative to the recordings root")
    plan: str = Field(description="plan name")
    subject: str
    condition: str
    run_id: str = Field(description="e.g. training-01, measurement-03, measurement-03-a2")
    run_kind: Literal["training", "measurement"]
    status: RunStatus
    reason: str | None = Field(default=None, description="why the run is invalid or aborted ('' if completed)")
    rms_e_deg: float | None = Field(default=None, description="RMS tracking error of the window, deg; null if none")
    recording_error: str | None = Field(default=None, description="the write error that stopped the recording")
    display_frames: DisplayFigures | None = Field(
        default=None, description="with the session display (hoexp run --display session): its frame figures"
    )
    quality: RunQuality | None = Field(
        default=None, description="the run's quality verdict (status stays completed); null before it was judged"
    )


class LoopStatusRunning(_Message):
    """loop/status during a run."""

    state: Literal["running"]
    run_id: str
    condition: str
    k: int = Field(ge=0, description="tick")
    t: float = Field(description="run time, s")
    in_window: bool = Field(description="inside the measurement window (after the run-in)")
    max_lateness_ms: float = Field(description="largest tick lateness since the previous status, ms")
    platform_alive: bool | None = Field(
        description="the platform's liveliness token is present; null without zenoh platform"
    )
    overruns: int | None = Field(
        default=None, ge=0, description="ticks so far that started more than one tick period late"
    )
    e_trace_deg: list[float | None] | None = Field(
        default=None,
        max_length=64,
        description="tracking error e, deg, of the last seconds (at most 64 values, oldest first, every "
        "e_trace_dt_s; null where not finite), for the console's live trace",
    )
    e_trace_dt_s: float | None = Field(default=None, gt=0, description="time between e_trace_deg values, s")


class LoopStatusIdle(_Message):
    """loop/status after a run: the loop process is about to exit."""

    state: Literal["idle"]
    last: RecordingClosed = Field(description="the run that just ended (as announced on recording/closed)")


class LoopStatus(RootModel[Annotated[LoopStatusRunning | LoopStatusIdle, Field(discriminator="state")]]):
    """loop/status: state is running or idle."""


class SelectedModel(_Message):
    """The ARX model selected at one value of the mBIC weight c."""

    c: float
    n_a: int
    n_be: int
    n_bx: int
    n_ke: int
    n_kx: int
    VAF: float | None = Field(description="variance accounted for, %, on the second half; null if not finite")
    has_output_response: bool = Field(description="the model has an output (x) response: n_bx > 0")


class AnalysisSummary(_Message):
    """analysis/summary: one measurement run identified."""

    file: str = Field(description="the analysed MCAP file")
    subject: str | None
    condition: str | None
    run_id: str | None
    critical_c: float | Literal["inf", "-inf"] | None = Field(
        description="smallest c above which no selected model has an output response (0: none has one; "
        "'inf': the model selected as c -> inf has one); null if not finite otherwise"
    )
    n_models: int = Field(ge=0, description="models fitted on the ARX grid")
    selected: list[SelectedModel] = Field(description="the model selected at each c of the plan")


class AnalysisError(_Message):
    """analysis/error: an announcement or recording the service could not analyse."""

    path: str | None = Field(description="the announced path, if the announcement had one")
    error: str


MESSAGES: dict[str, Any] = {
    "hoexp.PlatformRejected/1": PlatformRejected,
    "hoexp.LoopStatus/1": LoopStatus,
    "hoexp.RecordingClosed/1": RecordingClosed,
    "hoexp.AnalysisSummary/1": AnalysisSummary,
    "hoexp.AnalysisError/1": AnalysisError,
    "hoexp.DisplayScreen/1": DisplayScreen,
}
"""Schema name (as in the zenoh encoding) -> model."""


def json_schema(name: str) -> dict:
    """The JSON Schema (draft 2020-12) of message `name` (a key of :data:`MESSAGES`)."""
    schema = TypeAdapter(MESSAGES[name]).json_schema()
    schema.pop("title", None)
    doc = (schema.pop("description", None) or MESSAGES[name].__doc__ or "").strip()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": schema_file(name),
        "title": name,
        "description": doc,
        **schema,
    }


def schema_file(name: str) -> str:
    """File name of message `name`'s schema: hoexp.RecordingClosed/1 -> RecordingClosed.v1.schema.json."""
    base, _, major = name.removeprefix("hoexp.").partition("/")
    return f"{base}.v{major}.schema.json"
