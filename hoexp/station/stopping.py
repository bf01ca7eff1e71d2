"""How the loop process (``hoexp run``) is stopped: signals and the console's reason.

SIGTERM (the console's abort, ``kill``), SIGINT (Ctrl-C in the terminal) and SIGHUP (the
terminal closed) all take one path: :func:`interrupt` sets the run's
:class:`~hoexp.sim.clock.StopRequest` and, once the run has begun (``stop.armed``), nothing
else: the next tick starts the ramp of the platform to neutral, the ticks are recorded through
it, the platform is released and the run ends as ``aborted``. Before the run has begun (start-up,
the countdown: nothing moves yet) the handler raises :class:`KeyboardInterrupt` as before. A
second signal during the ramp is noted in the recording's ``stopped`` event; it never skips
the ramp.

With ``--reason-from-stdin`` (the console starts every loop process so) the loop's standard
input is the console's side channel, :class:`ReasonInbox`: the console stops first and asks the
operator afterwards; the reason arrives as one JSON line ``{"reason": "..."}``, possibly seconds
after the ramp ended, and goes into the recording's ``run_end``. The loop waits for it at most
:data:`REASON_WAIT_S`, and no longer than the console lives: end of file (the console closed or
crashed) means "console closed", and during a run it also stops the run.
"""

from __future__ import annotations

import json
import signal
import threading

from hoexp.sim.clock import StopRequest

SIGNALS = {
    signal.SIGTERM: "SIGTERM",
    signal.SIGINT: "SIGINT (Ctrl-C)",
    signal.SIGHUP: "SIGHUP (terminal closed)",
}
"""The signals that stop a run, and the reason each leaves in ``run_end`` (without the console)."""

REASON_WAIT_S = 120.0
"""Longest wait of a stopped run for the console's reason, s (the file is flushed meanwhile)."""

CONSOLE_CLOSED = "console closed"

ABORTED = threading.Event()
"""Set by :func:`interrupt`: an interrupt that a library swallowed while the process started still
aborts the run before its first tick."""

CURRENT = StopRequest()
"""The stop request of the run this process records (:func:`new_run` gives a fresh one)."""


def new_run() -> StopRequest:
    """A fresh stop request for the next run; the handlers from now on set it."""
    global CURRENT
    CURRENT = StopRequest()
    return CURRENT


def interrupt(signum, frame) -> None:
    """The handler of SIGTERM, SIGINT and SIGHUP (see the module's docstring)."""
    ABORTED.set()
    stop = CURRENT
    stop.request(SIGNALS.get(signum, f"signal {signum}"))
    if not stop.armed:
        raise KeyboardInterrupt


def install() -> dict:
    """Install :func:`interrupt` for the stopping signals; returns the previous handlers."""
    return {s: signal.signal(s, interrupt) for s in SIGNALS}


def restore(previous: dict) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


class ReasonInbox:
    """The console's reason for a stop, read from `stream` (the loop's stdin) on a daemon thread.

    Parameters
    ----------
    stream : text file
        One JSON object per line, ``{"reason": "..."}`` (the last one counts); other lines are ignored.
    stop : StopRequest
        Requested ("console closed") when the stream ends: the console is gone.
    """

    def __init__(self, stream, stop: StopRequest):
        self.stream, self.stop = stream, stop
        self.reason: str | None = None
        self.closed = False
        self._got = threading.Event()
        threading.Thread(target=self._read, name="reason-inbox", daemon=True).start()

    def _read(self) -> None:
        try:
            for line in self.stream:
                try:
                    msg = json.loads(line)
                except ValueError:
                    continue
                if isinstance(msg, dict) and isinstance(msg.get("reason"), str):
                    self.reason = msg["reason"][:500]
                    self._got.set()
        except (OSError, ValueError):  # a closed or undecodable stream: the console is gone
            pass
        self.closed = True
        self.stop.request(CONSOLE_CLOSED)  # only noted if the run was stopped already or is over
        self._got.set()

    def wait(self, stop: StopRequest, timeout_s: float = REASON_WAIT_S) -> str:
        """The reason for `stop`: the console's line, "console closed" (end of file), or, after
        `timeout_s`, what stopped the run and that no reason came."""
        if not self._got.wait(timeout_s):
            return f"{stop.what}; no reason from the console within {timeout_s:g} s"
        return self.reason if self.reason is not None else CONSOLE_CLOSED
