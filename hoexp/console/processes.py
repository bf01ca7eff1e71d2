"""The station processes an operator console owns for a session: the station's router
(``hoexp router``), the motion-platform stand-in (``hoexp platform``) and the participant's
display (``hoexp display``).

Each is known by its liveliness token. :meth:`OwnedProcess.ensure` uses one that already holds the
token (started by hand with its own options, or on another machine of a lab network), and
otherwise starts it on this machine and waits for the token; the console stops what it started
when it closes, so the participant's window stays up from the session's first run to its last.
Output of a started process goes to ``<session>/console-<name>.log``, named when it fails. One
that dies is started again by :class:`hoexp.console.keeper.Keeper` (:meth:`OwnedProcess.respawn`).
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

from hoexp.errors import FaultError, HoexpError
from hoexp.experiment.session import journal

__all__ = ["OwnedProcess"]

_GRACE_S = 0.5  # time for a token that exists already to arrive (history of the liveliness subscriber)


class OwnedProcess:
    """One station process the console needs, found by its token or started.

    Parameters
    ----------
    name : str
        ``platform`` or ``display`` (journal events ``operator_start_<name>``, the log file's name).
    argv : list of str
        The command that starts it (``python -m hoexp <name> PLAN --endpoint ... --station ...``).
    is_alive : callable
        True while its liveliness token is present.
    token_key : str
        The token's key, for messages.
    session_dir : Path
        The subject's folder (journal, log file).
    env : dict, optional
        Environment variables added to the console's for the process (``HOEXP_ZENOH_MODE=client``).
    """

    def __init__(
        self,
        name: str,
        argv: list[str],
        is_alive: Callable[[], bool],
        token_key: str,
        session_dir: Path,
        env: dict[str, str] | None = None,
    ):
        self.name, self.argv, self.is_alive, self.token_key = name, list(argv), is_alive, token_key
        self.session_dir = Path(session_dir)
        self.env = dict(env or {})
        self.proc: subprocess.Popen | None = None
        self.log_path = self.session_dir / f"console-{name}.log"
        self.stopped = False
        """True once :meth:`stop` stopped ours on purpose (the keeper then leaves it be)."""
        self._lock = threading.Lock()  # spawn and stop, from the console's thread and the keeper's

    @property
    def started_here(self) -> bool:
        """True while a process this console started runs."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.started_here else None

    def _wait_alive(self, deadline: float) -> bool:
        while not self.is_alive():
            if time.monotonic() > deadline or (self.proc is not None and self.proc.poll() is not None):
                return False
            time.sleep(0.05)
        return True

    def _token_within(self, seconds: float) -> bool:
        deadline = time.monotonic() + seconds
        while not self.is_alive():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def ensure(self, timeout_s: float = 20.0) -> None:
        """Make sure the process is alive: use the one holding the token, else start it here.

        Raises
        ------
        HoexpError
            On a lab network (``HOEXP_ZENOH_CONFIG``) when no such process holds the token: it runs on
            its own machine and is started there.
        FaultError
            When the process started here exits or does not hold its token within `timeout_s`.
        """
        if self.is_alive() or self._token_within(_GRACE_S):
            return  # ours, or one that runs already (by hand, or elsewhere on the lab network)
        if self.started_here:  # ours runs but holds no token (hung): replace it, never run two
            self.stop()
        if os.environ.get("HOEXP_ZENOH_CONFIG"):  # a lab network: it runs on its own machine
            if self._token_within(timeout_s):
                return
            raise HoexpError(
                f"no {self.name} on the network holds {self.token_key}; start `hoexp {self.name} PLAN "
                f"--zenoh-config {self.name}.json5` on its machine"
            )
        self.spawn()
        if not self._wait_alive(time.monotonic() + timeout_s):
            why = "exited" if self.proc.poll() is not None else f"held no {self.token_key} after {timeout_s:g} s"
            self.stop()
            raise FaultError(f"the {self.name} process {why}; its output: {self.log_path} ({self._last_line()})")

    def spawn(self) -> int:
        """Start the process here (no waiting for its token), journaled ``operator_start_<name>``; its pid."""
        with self._lock:
            self._spawn_locked()
        journal(self.session_dir, f"operator_start_{self.name}", pid=self.proc.pid, log=str(self.log_path))
        return self.proc.pid

    def _spawn_locked(self) -> None:
        self.session_dir.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "ab") as out:
            self.proc = subprocess.Popen(
                self.argv,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                env={**os.environ, **self.env} if self.env else None,
            )
        self.stopped = False

    def died(self) -> int | None:
        """The exit status of the process started here if it ended by itself (not by :meth:`stop`), else None."""
        proc = self.proc
        if proc is None or self.stopped:
            return None
        return proc.poll()

    def respawn(self, **fields) -> int | None:
        """Start it again if it died by itself (journaled ``process_restart``); the new pid, or None
        if there was nothing to do (it runs, or was stopped on purpose meanwhile)."""
        with self._lock:
            if self.died() is None:
                return None
            old = self.proc
            self._spawn_locked()
        journal(
            self.session_dir,
            "process_restart",
            name=self.name,
            old_pid=old.pid,
            exit_status=old.returncode,
            pid=self.proc.pid,
            log=str(self.log_path),
            **fields,
        )
        return self.proc.pid

    def last_line(self) -> str:
        """The last line of its output (for messages)."""
        return self._last_line()

    def _last_line(self) -> str:
        try:
            lines = self.log_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        except OSError:
            return "unreadable"
        return lines[-1][:300] if lines else "empty"

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the process if this console started it (SIGTERM, then SIGKILL); the keeper leaves it stopped."""
        with self._lock:
            self.stopped = True
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=timeout_s)
