"""The console's connection to the station, and what it keeps running.

:func:`connect` makes the console a client of the station's router (``hoexp router``, started
here if none runs; :func:`link_state` tells a lost connection from a dead process), and
:func:`motion_refusal` keeps a run with motion from starting while no platform is alive.

The console keeps what it started running: a router, platform or display process that it
started and that dies is started again, with a line in the log and ``process_restart`` in the
journal, at most :data:`MAX_RESTARTS` times in :data:`WINDOW_S`; after that it gives up
(``process_given_up``, a line saying what to do) until the operator starts it again (``p``).

Processes found running (started by hand, or on another machine of a lab network) are not the
console's to restart: the health panel shows them NOT alive and ``p`` starts the console's own.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

from hoexp.console.processes import OwnedProcess
from hoexp.errors import FaultError, HoexpError
from hoexp.experiment.session import journal
from hoexp.station.transport import MODE_ENV, connected_routers, key, open_session

__all__ = [
    "CHILD_ENV", "Keeper", "MAX_RESTARTS", "WINDOW_S", "connect", "link_state", "motion_refusal", "owned_processes",
    "start_router",
]  # fmt: skip

MAX_RESTARTS = 3
"""Restarts of one process within :data:`WINDOW_S` before the console gives up on it."""
WINDOW_S = 60.0
PERIOD_S = 0.5
"""How often the keeper looks (a dead process is restarted within this and its start-up time)."""


class Keeper:
    """Watch the console's own processes and restart the dead ones, bounded.

    Parameters
    ----------
    owned : iterable of OwnedProcess
        In the order they are restarted (the router first: the others connect to it).
    log : callable(str)
        The console's log (plain text).
    closed : callable() -> bool
        True once the console has closed: the keeper's thread ends.
    """

    def __init__(self, owned: Iterable[OwnedProcess], log: Callable[[str], None], closed: Callable[[], bool]):
        self.owned = list(owned)
        self.log, self.closed = log, closed
        self.enabled = True
        """False: :meth:`check` is not called by the thread (tests step it by hand)."""
        self._restarts: dict[str, deque] = {p.name: deque() for p in self.owned}
        self.given_up: dict[str, str] = {}
        """Process name -> why the keeper stopped restarting it (until it runs again)."""
        self._given_up_proc: dict[str, object] = {}
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="hoexp-keeper", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self.closed():
            if self.enabled:
                try:
                    self.check()
                except Exception as exc:  # noqa: BLE001 - a full disk for the journal: say so, keep watching
                    self.log(f"keeper: {type(exc).__name__}: {exc}")
            time.sleep(PERIOD_S)

    def check(self, now: float | None = None) -> list[str]:
        """One look: restart each dead process that may be; the names restarted."""
        now = time.monotonic() if now is None else now
        restarted = []
        for p in self.owned:
            if self._given_up_proc.get(p.name) is not None and p.proc is not self._given_up_proc[p.name]:
                self._given_up_proc.pop(p.name)  # the operator started it again: watch the new one, afresh
                self.given_up.pop(p.name, None)
                self._restarts[p.name].clear()
            status = p.died()
            if status is None or p.name in self.given_up:
                continue
            times = self._restarts[p.name]
            while times and now - times[0] > WINDOW_S:
                times.popleft()
            old_pid = p.proc.pid
            if len(times) >= MAX_RESTARTS:
                why = (
                    f"the {p.name} process died {MAX_RESTARTS + 1} times within {WINDOW_S:g} s (last: pid {old_pid}, "
                    f"exit {status}); not restarting it again. Its output: {p.log_path} ({p.last_line()})"
                )
                self.given_up[p.name], self._given_up_proc[p.name] = why, p.proc
                journal(p.session_dir, "process_given_up", name=p.name, pid=old_pid, exit_status=status)
                self.log(why + self._hint(p.name))
                continue
            pid = p.respawn(restart=len(times) + 1, of=MAX_RESTARTS, window_s=WINDOW_S)
            if pid is None:
                continue  # stopped on purpose meanwhile (the console closes)
            times.append(now)
            restarted.append(p.name)
            self.log(
                f"the {p.name} process (pid {old_pid}) exited ({status}); started it again as pid {pid} "
                f"(restart {len(times)} of {MAX_RESTARTS} within {WINDOW_S:g} s; output: {p.log_path})"
            )
        return restarted

    @staticmethod
    def _hint(name: str) -> str:
        return " Press p to start it again once its cause is fixed."


# -- the console's connection to the station ----------------------------------------------------
CHILD_ENV = {MODE_ENV: "client"}
"""Added to the environment of every process the console starts: a client of the router, never the router."""


def owned_processes(ctl) -> tuple[OwnedProcess, OwnedProcess, OwnedProcess]:
    """The router, platform and display a console may start (each found by its token first)."""
    return tuple(
        OwnedProcess(
            part,
            ctl._hoexp(part) if part == "router" else ctl._hoexp(part, str(ctl.plan_path)),
            lambda part=part: getattr(ctl.health, f"{part}_alive"),
            key(ctl.station, part, "alive"),
            ctl.session_dir,
            env=None if part == "router" else CHILD_ENV,
        )
        for part in ("router", "platform", "display")
    )


def connect(endpoint: str, router: OwnedProcess, timeout_s: float = 20.0):
    """The console's zenoh session, a client of the station's router: the one that runs (by hand,
    another console's, or a lab network's, whose config says where), else `router` started here."""
    if os.environ.get("HOEXP_ZENOH_CONFIG"):
        return open_session(endpoint)
    try:
        return open_session(endpoint, mode="client", wait_s=0)
    except HoexpError:
        pass  # nothing listens: the station's router is ours to run
    box: list = []

    def opened():
        try:
            box.append(open_session(endpoint, mode="client", wait_s=0.5))
        except HoexpError:
            return False
        return True

    start_router(router, opened, timeout_s)
    return box[0]


def start_router(router: OwnedProcess, connected: Callable[[], bool], timeout_s: float = 20.0) -> None:
    """Start `router` here and poll `connected` until it is True; FaultError naming the router's
    output if it exits or `timeout_s` passes first."""
    if router.started_here:  # ours runs but serves nobody: replace it
        router.stop()
    router.spawn()
    deadline = time.monotonic() + timeout_s
    while not connected():
        if router.proc.poll() is not None or time.monotonic() > deadline:
            why = "exited" if router.proc.poll() is not None else f"took no connection within {timeout_s:g} s"
            router.stop()
            raise FaultError(f"the router process {why}; its output: {router.log_path} ({router.last_line()})")
        time.sleep(0.05)


def link_state(ctl) -> str:
    """``ok`` (a client of ``hoexp router``), ``lost`` (no router connected: the console's
    connection to the station is gone) or ``other`` (connected, but the router holds no
    ``router/alive`` token: a process started by hand before the console, or a lab's zenohd)."""
    if ctl.zsession is None or (ctl.is_client and connected_routers(ctl.zsession) == 0):
        return "lost"
    return "ok" if ctl.health.router_alive else "other"


def motion_refusal(ctl, nxt) -> str | None:
    """Why a run of `nxt` must not start now (its condition moves the platform, the loop drives the
    ``hoexp platform`` process, and none is alive), or None."""
    if not ctl.plan.conditions[nxt.condition].has_motion or (_option(ctl.loop_args, "--platform") == "model"):
        return None
    state = link_state(ctl)
    if state == "lost":
        return (
            f"not starting {nxt.condition} {nxt.run_id}: the connection to the station is lost (no router on "
            f"{ctl.endpoint}), so no platform can be reached; press p once the router runs again"
        )
    if ctl.health.platform_alive:
        return None
    given_up = ctl.keeper.given_up.get("platform")
    return (
        f"not starting {nxt.condition} {nxt.run_id}: condition {nxt.condition} moves the platform and no platform "
        f"is alive ({ctl.platform.token_key}); press p to start it"
        + (" (the console stopped restarting it: see its output)" if given_up else "")
    )


def _option(args: list[str], name: str) -> str | None:
    return args[args.index(name) + 1] if name in args[:-1] else None
