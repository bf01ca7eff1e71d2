"""The loop's side of the session display (``hoexp run --display session``).

The participant's window belongs to the ``hoexp display`` process, which lives for the whole
session. For each run the loop

* refuses to start unless the display's liveliness token ``hoexp/<station>/display/alive`` is
  present (:meth:`SessionDisplay.require_alive`): a run never goes ahead without the screen;
* sends the screens (``display/screen``: countdown, tracking, feedback) and, every tick, the
  display values (``display/values``, 48 bytes; a non-blocking zenoh put that drops rather
  than waits under congestion);
* records the display's per-frame reports (``display/frame``) into the run's MCAP file
  (channel ``/display/frame``) and summarises them (:func:`hoexp.station.display_figures.frame_figures`).

A display that vanishes mid-run ends the run as invalid (:attr:`SessionDisplay.lost`).
"""

from __future__ import annotations

import time

from hoexp.errors import HoexpError
from hoexp.station.display_figures import frame_figures
from hoexp.station.display_messages import VALUES, Drops, unpack_frame
from hoexp.station.transport import declare_publisher, encoding_problem, key, publish_json

__all__ = ["SessionDisplay"]


MAX_FRAMES_PER_RUN = 200_000
"""Frame reports recorded per run at most (a 360 Hz display for over 9 minutes); more are dropped."""


class SessionDisplay:
    """Publishes a run's screens and values to the display process and records its frames.

    Parameters
    ----------
    session : zenoh.Session
    station : str
        Station name in the keys.
    """

    def __init__(self, session, station: str):
        self.session, self.station = session, station
        self._screen_key = key(station, "display", "screen")
        self._frame_key = key(station, "display", "frame")
        self._values_key = key(station, "display", "values")
        self._values = declare_publisher(session, self._values_key, express=True)
        self._put = self._values.put
        self._pack = VALUES.pack
        self._now_ns = time.time_ns
        self._alive = False
        self._seen_alive = False
        self.writer = None
        self.frames: dict[str, list] = {n: [] for n in ("frame", "k", "flip_ns", "published_ns", "period_ms")}
        self.drops = Drops()
        self._live = session.liveliness().declare_subscriber(
            key(station, "display", "alive"), self._on_token, history=True
        )
        self._sub = session.declare_subscriber(self._frame_key, self._on_frame)

    # -- zenoh threads ------------------------------------------------------------------------
    def _on_token(self, sample) -> None:
        import zenoh

        self._alive = sample.kind == zenoh.SampleKind.PUT
        self._seen_alive = self._seen_alive or self._alive

    def _on_frame(self, sample) -> None:
        writer = self.writer
        if writer is None:
            return
        problem = encoding_problem(sample, self._frame_key)
        try:
            if problem:
                raise ValueError(problem)
            f = unpack_frame(sample.payload.to_bytes())
        except ValueError as exc:
            self.drops(self._frame_key, str(exc))
            return
        if len(self.frames["frame"]) >= MAX_FRAMES_PER_RUN:  # a flood: bounded memory and writer queue
            self.drops(self._frame_key, f"more than {MAX_FRAMES_PER_RUN} frame reports in one run")
            return
        for name in self.frames:
            self.frames[name].append(getattr(f, name))
        record = f._asdict()
        record["received_ns"] = time.time_ns()
        try:
            writer.write_frame(record)
        except Exception:  # noqa: BLE001 - a failed disk is the tick's business (it stops the run)
            pass

    # -- the loop's side ----------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        """True while the display's liveliness token is present."""
        return self._alive

    @property
    def lost(self) -> bool:
        """True once a display seen alive has gone (checked by the tick)."""
        return self._seen_alive and not self._alive

    def require_alive(self, timeout_s: float = 5.0) -> None:
        """Wait up to `timeout_s` (between runs) for the display's token; HoexpError without it."""
        deadline = time.monotonic() + timeout_s
        while not self._alive and time.monotonic() < deadline:
            time.sleep(0.01)
        if not self._alive:
            raise HoexpError(
                f"no participant display is alive on station {self.station!r} (key "
                f"{key(self.station, 'display', 'alive')}); start it with `hoexp display PLAN` before "
                "`hoexp run --display session`, or choose --display window or none"
            )

    def show(self, screen: str, **fields) -> None:
        """Put a ``display/screen`` command (JSON :class:`~hoexp.interfaces.messages.DisplayScreen`)."""
        publish_json(self.session, self._screen_key, dict(screen=screen, **fields))

    def put_values(self, s) -> None:
        """Put one tick's display values (a scalar TickSample); never blocks (dropped under congestion).

        A put that fails (the zenoh session closing, the router gone) is counted, not raised into
        the tick; the display's liveliness token decides whether the run can go on."""
        try:
            self._put(self._pack(s.k, s.t, s.e, s.f_t, s.x, self._now_ns()))
        except Exception as exc:  # noqa: BLE001 - zenoh's errors are not one class
            self.drops(self._values_key, f"put failed: {type(exc).__name__}: {exc}")

    def attach(self, writer) -> None:
        """Record frame reports into `writer` (``write_frame``; a ThreadedWriter queues them) from now on."""
        for values in self.frames.values():
            values.clear()
        self.writer = writer

    def detach(self) -> dict:
        """Stop recording frames; returns the run's :func:`~hoexp.station.display_figures.frame_figures`."""
        self.writer = None
        return self.figures()

    def figures(self) -> dict:
        copies = {name: list(values) for name, values in self.frames.items()}
        n = min(len(v) for v in copies.values())  # a report being appended on zenoh's thread
        return frame_figures({name: v[:n] for name, v in copies.items()})

    def close(self) -> None:
        self.writer = None
        for thing in (self._sub, self._live, self._values):
            try:
                thing.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
