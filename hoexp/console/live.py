"""What the console receives over zenoh, validated: the loop's status (with its e trace) and
the analysis service's results and errors. A message that does not fit is dropped (counted),
never shown half-read. Pure functions and a small state holder; no terminal, no zenoh.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

MAX_TRACE = 64
"""Values of a status's e trace at most (the loop sends 50)."""
MAX_TEXT = 500
"""Characters kept of any string received."""
MAX_ANALYSIS_RUNS = 200
"""Runs whose last analysis result the console keeps."""


def _text(v, limit: int = MAX_TEXT) -> str | None:
    return v[:limit] if isinstance(v, str) else None


def _num(v) -> float | None:
    """A finite number, or None (an int too large for a float, e.g. 10**400, is None too)."""
    if not isinstance(v, int | float) or isinstance(v, bool):
        return None
    try:
        return float(v) if math.isfinite(v) else None
    except OverflowError:
        return None


def check_status(msg) -> dict | None:
    """A ``loop/status`` message reduced to what the console shows, or None if it does not fit
    (not an object, unknown state, missing or wrong-typed fields, an e trace too long)."""
    if not isinstance(msg, dict):
        return None
    if msg.get("state") == "idle":
        last = msg.get("last")
        if not isinstance(last, dict) or _text(last.get("run_id")) is None:
            return None
        return {"state": "idle", "run_id": _text(last["run_id"]), "status": _text(last.get("status"))}
    if msg.get("state") != "running":
        return None
    run_id, t = _text(msg.get("run_id"), 64), _num(msg.get("t"))
    if run_id is None or t is None or t < 0:
        return None
    out = {
        "state": "running",
        "run_id": run_id,
        "condition": _text(msg.get("condition"), 64),
        "t": t,
        "in_window": msg.get("in_window") is True,
        "max_lateness_ms": _num(msg.get("max_lateness_ms")),
        "overruns": msg.get("overruns") if isinstance(msg.get("overruns"), int) else None,
        "platform_alive": msg.get("platform_alive") if isinstance(msg.get("platform_alive"), bool) else None,
        "trace": [],
        "trace_dt_s": None,
    }
    trace = msg.get("e_trace_deg")
    if isinstance(trace, list) and len(trace) <= MAX_TRACE:
        out["trace"] = [_num(v) for v in trace]
        dt = _num(msg.get("e_trace_dt_s"))
        out["trace_dt_s"] = dt if dt and dt > 0 else None
    return out


def check_analysis(kind: str, msg) -> dict | None:
    """An ``analysis/summary`` or ``analysis/error`` message reduced to one line's worth, or None."""
    if not isinstance(msg, dict):
        return None
    if kind == "error":
        error = _text(msg.get("error"))
        if error is None:
            return None
        path = _text(msg.get("path"))
        return {"kind": "error", "run": _run_of(path), "text": error}
    run_id, cond = _text(msg.get("run_id"), 64), _text(msg.get("condition"), 64)
    c = msg.get("critical_c")
    if run_id is None or not (c is None or c in ("inf", "-inf") or _num(c) is not None):
        return None
    selected = msg.get("selected")
    vaf = None
    if isinstance(selected, list) and selected and isinstance(selected[-1], dict):
        vaf = _num(selected[-1].get("VAF"))
    text = f"critical c = {c if isinstance(c, str) or c is None else f'{c:.3g}'}" + (
        f", VAF {vaf:.1f} %" if vaf is not None else ""
    )
    return {"kind": "summary", "run": f"{cond or '?'} {run_id}", "text": text}


def _run_of(path: str | None) -> str:
    """``C3 measurement-02`` from a recording's path, or the path's last part."""
    if not path:
        return "?"
    parts = path.replace("\\", "/").rstrip("/").split("/")
    stem = parts[-1][:-5] if parts[-1].endswith(".mcap") else parts[-1]
    return f"{parts[-2]} {stem}" if len(parts) >= 2 else stem


@dataclass
class Health:
    """The station's health as the console sees it."""

    platform_alive: bool = False
    analysis_alive: bool = False
    display_alive: bool = False
    router_alive: bool = False
    """``hoexp router``'s token (the station's dedicated router)."""
    analysis: OrderedDict = field(default_factory=OrderedDict)
    """Run ("C3 measurement-02") -> its last analysis result or error."""
    dropped: int = 0
    """Messages refused by :func:`check_status` / :func:`check_analysis`."""

    def add_analysis(self, item: dict | None) -> None:
        if item is None:
            self.dropped += 1
            return
        self.analysis.pop(item["run"], None)
        self.analysis[item["run"]] = item
        while len(self.analysis) > MAX_ANALYSIS_RUNS:
            self.analysis.popitem(last=False)

    def analysis_lines(self, last: int = 4) -> list[str]:
        items = list(self.analysis.values())[-last:]
        return [f"{'ERROR' if i['kind'] == 'error' else 'ok'} {i['run']}: {i['text']}" for i in items]
