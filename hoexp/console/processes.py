"""The station processes an operator console owns for a session: the motion-platform stand-in
(``hoexp platform``) and the participant's display (``hoexp display``).

Each is known by its liveliness token. :meth:`OwnedProcess.ensure` uses one that already holds the
token (started by hand with its own options, or on another machine of a lab network), and
otherwise starts it on this machine and waits for the token; the console stops what it started
when it closes, so the participant's window stays up from the session's first run to its last.
Output of a started process goes to ``<session>/console-<name>.log``, named when it fails.
"""

from __future__ import annotations

import os
import subprocess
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
    """

    def __init__(self, name: str, argv: list[str], is_alive: Callable[[], bool], token_key: str, session_dir: Path):
        self.name, self.argv, self.is_alive, self.token_key = name, list(argv), is_alive, token_key
        self.session_dir = Path(session_dir)
        self.proc: subprocess.Popen | None = None
        self.log_path = self.session_dir / f"console-{name}.log"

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
        self.session_dir.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "ab") as out:
            self.proc = subprocess.Popen(
                self.argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
            )
        journal(self.session_dir, f"operator_start_{self.name}", pid=self.proc.pid, log=str(self.log_path))
        if not self._wait_alive(time.monotonic() + timeout_s):
            why = "exited" if self.proc.poll() is not None else f"held no {self.token_key} after {timeout_s:g} s"
            self.stop()
            raise FaultError(f"the {self.name} process {why}; its output: {self.log_path} ({self._last_line()})")

    def _last_line(self) -> str:
        try:
            lines = self.log_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        except OSError:
            return "unreadable"
        return lines[-1][:300] if lines else "empty"

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the process if this console started it (SIGTERM, then SIGKILL)."""
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=timeout_s)
