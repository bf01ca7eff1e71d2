"""Rerun blueprints: how the viewer lays out a replayed run, and how it plots a raw MCAP file.

* :func:`run_blueprint` for recordings made by :mod:`hoexp.replay` / :mod:`hoexp.replay_live`:
  time-series panels (target and output, error, disturbance and control, motion setpoint against
  platform state, tick timing), the 2D display as the participant saw it, the run's metadata,
  plan and events, and (optionally) a tab with the analysis results.
* :func:`mcap_blueprint` for a run file opened by rerun's **own** MCAP loader
  (``rerun mcap convert run.mcap --application-id hoexp-mcap``): the ``/tick`` messages arrive
  as one struct component ``hoexp.TickSample:message``; the blueprint plots single fields of it
  through component mappings (rerun 0.46: a target and a list of sources) with selectors such
  as ``.e``.

A blueprint applies to every recording of its application id, so one blueprint serves all runs
of a session (compensatory and pursuit runs: the 2D view shows whichever markers exist).
"""

from __future__ import annotations

import os

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import ComponentMappingSource, ComponentSourceKind, VisualizerComponentMapping

from hoexp.replay.log import APPLICATION_ID, DISPLAY_SIZE, SIGNALS, TIMELINE

__all__ = ["MCAP_APPLICATION_ID", "MCAP_PANELS", "PANELS", "mcap_blueprint", "run_blueprint", "save_blueprint"]

PANELS: dict[str, tuple[str, ...]] = {
    "target f_t and output x, deg": ("f_t", "x"),
    "error e, deg": ("e",),
    "disturbance f_d and control u, deg": ("f_d", "u"),
    "motion: setpoint vs platform yaw, deg": ("setpoint_yaw", "platform_yaw"),
    "motion: setpoint vs platform rate, deg/s": ("setpoint_rate", "platform_rate"),
    "motion: setpoint vs platform acc, deg/s^2": ("setpoint_acc", "platform_acc"),
    "tick timing, s": ("tick_lateness", "tick_compute"),
}
"""Time-series panel title -> the tick fields it plots (shared by both blueprints)."""
MCAP_APPLICATION_ID = "hoexp-mcap"
"""Application id to give ``rerun mcap convert`` so that :func:`mcap_blueprint` applies."""
MCAP_PANELS = PANELS
"""The raw-MCAP blueprint plots the same panels."""


def _time_axis(span_s: float | None) -> rrb.TimeAxis:
    """Plots show 0 .. `span_s` (replay: the longest run), or the newest 20 s (None: live)."""
    if span_s is None:
        span = rrb.TimeRange(
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-20.0),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=1.0),
        )
    else:
        span = rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=0.0), end=rrb.TimeRangeBoundary.absolute(seconds=float(span_s))
        )
    return rrb.TimeAxis(view_range=span)  # a globally linked axis would ignore view_range


def _series(title: str, fields: tuple[str, ...], span_s: float | None = 90.0) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        name=title,
        origin="/signals",
        contents=[f"/signals/{f}" for f in fields],
        axis_x=_time_axis(span_s),
        plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop),
    )


def _motion_tabs(series) -> rrb.Tabs:
    motion = [series(t, f) for t, f in PANELS.items() if t.startswith("motion")]
    return rrb.Tabs(*motion, name="motion", active_tab=0)


def _display_view() -> rrb.Spatial2DView:
    w, h = DISPLAY_SIZE
    return rrb.Spatial2DView(
        name="display as the participant saw it",
        origin="/display",
        background=[0, 0, 0],
        visual_bounds=rrb.VisualBounds2D(x_range=[0, w], y_range=[0, h]),
    )


def _chart(path: str, title: str) -> rrb.Spatial2DView:
    from hoexp.replay.analysis import CHART_SIZE

    return rrb.Spatial2DView(
        name=title,
        origin=f"/analysis/{path}",
        visual_bounds=rrb.VisualBounds2D(x_range=[0, CHART_SIZE[0]], y_range=[0, CHART_SIZE[1]]),
    )


def _analysis_tab() -> rrb.Container:
    charts = [
        _chart(path, title)
        for path, title in (
            ("bode/H_pe_magnitude", "|H_pe|, dB"),
            ("bode/H_px_magnitude", "|H_px|, dB"),
            ("bode/H_pe_phase", "phase H_pe, deg"),
            ("bode/H_px_phase", "phase H_px, deg"),
        )
    ]
    summary = rrb.TextDocumentView(name="selected models", origin="/analysis/summary")
    sweep = [
        _chart(path, title)
        for path, title in (
            ("output_response", "selected models with H_px, % vs c"),
            ("vaf", "VAF of the selected model, % vs c"),
        )
    ]
    return rrb.Horizontal(
        rrb.Grid(*charts, grid_columns=2, name="Bode"),
        rrb.Vertical(*sweep, summary),
        column_shares=[2, 1],
        name="analysis",
    )


def run_blueprint(
    *, analysis: bool = False, open_analysis: bool = False, span_s: float | None = 90.0, live: bool = False
) -> rrb.Blueprint:
    """The layout of a replayed (or live) run.

    Parameters
    ----------
    analysis : bool
        Add an *analysis* tab with the Bode and c-sweep charts logged by
        :func:`hoexp.replay_analysis.log_analysis`.
    open_analysis : bool
        Open on the analysis tab rather than the run tab.
    span_s : float
        The plots show run time 0 .. `span_s` s (give the longest run's length).
    live : bool
        The plots follow the newest 20 s instead (live view).

    Returns
    -------
    rerun.blueprint.Blueprint
    """

    def series(title, fields):
        return _series(title, fields, None if live else span_s)

    plots = rrb.Vertical(
        *(series(t, f) for t, f in PANELS.items() if not t.startswith(("motion", "tick"))),
        _motion_tabs(series),
        series("tick timing, s", PANELS["tick timing, s"]),
        row_shares=[1.2, 1, 1, 1, 0.8],
        name="signals",
    )
    side = rrb.Vertical(
        _display_view(),
        rrb.Tabs(
            rrb.TextDocumentView(name="run", origin="/run/info"),
            rrb.TextLogView(name="events", origin="/run/events"),
            rrb.TextDocumentView(name="plan", origin="/run/plan"),
            active_tab=0,
        ),
        row_shares=[1, 1],
    )
    run = rrb.Horizontal(plots, side, column_shares=[3, 2], name="run")
    root = rrb.Tabs(run, _analysis_tab(), active_tab=int(open_analysis)) if analysis else run
    # rerun 0.46 dropped the time panel's play state from blueprints (older ones lose it on
    # load): a saved file opens paused at its end; hoexp.replay_cli.pause_viewer pauses a
    # replay streamed to a viewer; a live view follows the newest data.
    return rrb.Blueprint(
        root,
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        auto_layout=False,
    )


def _mcap_series(title: str, fields: tuple[str, ...]) -> rrb.TimeSeriesView:
    visualizers = [
        rr.SeriesLines(names=SIGNALS[f][0], colors=SIGNALS[f][1]).visualizer(
            mappings=[
                VisualizerComponentMapping(
                    "Scalars:scalars",
                    sources=[
                        ComponentMappingSource(
                            ComponentSourceKind.SourceComponent, source="hoexp.TickSample:message", selector=f".{f}"
                        )
                    ],
                )
            ]
        )
        for f in fields
    ]
    return rrb.TimeSeriesView(
        name=title,
        origin="/",
        contents=["/tick"],
        overrides={"/tick": visualizers},
        axis_x=rrb.TimeAxis(link="LinkToGlobal"),
        plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop),
    )


def mcap_blueprint() -> rrb.Blueprint:
    """Plots of the custom protobuf fields of a run file opened by rerun's own MCAP loader.

    Each panel maps ``Scalars:scalars`` of the ``/tick`` entity to a field of the
    ``hoexp.TickSample:message`` struct with a selector (``.f_t``, ``.x``, ...). The events
    (``/run/events``, a ``TextLog``) show in a log view. Use it with recordings whose application
    id is :data:`MCAP_APPLICATION_ID` (``rerun mcap convert run.mcap --application-id hoexp-mcap``).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    plots = rrb.Vertical(
        *(_mcap_series(t, f) for t, f in PANELS.items() if not t.startswith(("motion", "tick"))),
        _motion_tabs(_mcap_series),
        _mcap_series("tick timing, s", PANELS["tick timing, s"]),
        name="signals (raw MCAP)",
    )
    side = rrb.Vertical(
        rrb.TextLogView(name="events", origin="/run/events"),
        rrb.DataframeView(name="run info and metadata", origin="/", contents=["/run/info", "/__mcap_metadata"]),
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, side, column_shares=[3, 2]),
        rrb.TimePanel(timeline="message_log_time", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        auto_layout=False,
    )


def save_blueprint(blueprint: rrb.Blueprint, path: str | os.PathLike, application_id: str = APPLICATION_ID) -> None:
    """Write `blueprint` as an ``.rbl`` file for `application_id` (open it next to the data)."""
    blueprint.save(application_id, os.fspath(path))
