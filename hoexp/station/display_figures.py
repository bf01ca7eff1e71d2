"""Frame figures of a run with the session display: frames, intervals, drops, display lag.

Pure numpy; used by the loop for the run summary and by anyone reading a recording's
``/display/frame`` channel (:attr:`hoexp.recording.reader.Run.frames`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DROPPED_FACTOR", "frame_figures"]

DROPPED_FACTOR = 1.5
"""A frame interval longer than this many nominal periods counts as a dropped frame."""


def frame_figures(frames: dict) -> dict:
    """Figures of the tracking frames (k >= 0) of a run.

    Parameters
    ----------
    frames : dict of str to array
        ``frame``, ``k``, ``flip_ns``, ``published_ns``, ``period_ms`` per frame
        (:attr:`hoexp.recording.reader.Run.frames`, or lists of the same).

    Returns
    -------
    dict
        ``frames`` (tracking frames), ``interval_median_ms``, ``interval_max_ms`` (between
        consecutive flips, ms), ``dropped_frames`` (intervals > 1.5 nominal periods),
        ``lag_median_ms``, ``lag_p95_ms``, ``lag_max_ms`` (publication of the values shown to
        the flip, ms); NaN where there are too few frames (JSON: null).
    """
    k = np.asarray(frames.get("k", ()), dtype=np.int64)
    mask = k >= 0
    flip = np.asarray(frames.get("flip_ns", ()), dtype=np.int64)[mask]
    published = np.asarray(frames.get("published_ns", ()), dtype=np.int64)[mask]
    period = np.asarray(frames.get("period_ms", ()), dtype=np.float64)[mask]
    order = np.argsort(np.asarray(frames.get("frame", ()), dtype=np.int64)[mask], kind="stable")
    flip, published, period = flip[order], published[order], period[order]
    nan = float("nan")
    out = dict(
        frames=int(len(flip)),
        interval_median_ms=nan,
        interval_max_ms=nan,
        dropped_frames=0,
        lag_median_ms=nan,
        lag_p95_ms=nan,
        lag_max_ms=nan,
    )
    if len(flip) >= 2:
        interval_ms = np.diff(flip) / 1e6
        nominal = float(np.median(period)) if len(period) else nan
        out.update(
            interval_median_ms=float(np.median(interval_ms)),
            interval_max_ms=float(interval_ms.max()),
            dropped_frames=int(np.count_nonzero(interval_ms > DROPPED_FACTOR * nominal)),
        )
    good = published > 0
    if good.any():
        lag_ms = (flip[good] - published[good]) / 1e6
        out.update(
            lag_median_ms=float(np.median(lag_ms)),
            lag_p95_ms=float(np.percentile(lag_ms, 95)),
            lag_max_ms=float(lag_ms.max()),
        )
    return out
