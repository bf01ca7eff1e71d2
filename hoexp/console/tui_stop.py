"""The console UI's keys that stop a run (a mixin of :class:`hoexp.console.tui.ConsoleApp`).

``a`` stops at once and asks why afterwards; ``q`` and ctrl+q ask first during a run; Ctrl-C
(and SIGTERM, SIGHUP, SIGINT to the console, installed by the app) stops and closes without
asking. The stop itself is :mod:`hoexp.console.stopping`'s, motion first.
"""

from __future__ import annotations

import os
import threading

from rich.markup import escape

from hoexp.console.screens import ConfirmScreen, LineScreen
from hoexp.console.stopping import stop_for_close
from hoexp.errors import HoexpError

EXIT_GRACE_S = 5.0
"""After closing, how long the app may take to exit before the process ends itself, s."""


class StopKeys:
    """Actions of the stopping keys; the app provides ``ctl``, ``_say``, ``push_screen``, ``exit``."""

    stopped_run = False
    """True once closing the console stopped a run (the exit status is then 130)."""
    closing = False
    returned: threading.Event | None = None
    """Set by the process's :func:`~hoexp.console.tui.run_tui` when ``App.run`` has returned; with it,
    closing ends the process itself if the app has not returned EXIT_GRACE_S after closing (None: an
    app inside another program, e.g. a test's, which is never ended that way)."""

    def action_abort(self) -> None:
        """Stop the run now (motion first), then ask why."""
        if self.ctl is None or not self.ctl.running or self.ctl.stopping is not None:
            return
        run = self.ctl.current
        try:
            self.ctl.abort()
        except HoexpError as exc:  # journaled after the stop: the stop itself has gone out
            self._say(f"[red]{escape(str(exc))}[/]")
        self._say(f"[yellow]stopped {run.condition} {run.run_id}[/]: the platform returns to neutral")
        self.push_screen(
            LineScreen(f"{run.condition} {run.run_id} was aborted: why?", "reason, Enter: record it, Escape: none"),
            lambda v: self._reason(v or ""),
        )

    def _reason(self, reason: str) -> None:
        try:
            self.ctl.give_reason(reason)
            self._say(f"abort reason: {escape(reason) or 'no reason given'}")
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/] (recorded without a reason)")
            self.ctl.give_reason("")

    def action_quit_console(self) -> None:
        """``q`` and ctrl+q: during a run, ask first; then stop it ("console closed") and close."""
        if self.ctl is None or not self.ctl.running:
            self.close_console()
            return
        run = self.ctl.current
        question = f"{run.condition} {run.run_id} is running: quit and abort it (reason: console closed)?"
        self.push_screen(ConfirmScreen(question), lambda yes: yes and self.close_console())

    async def action_quit(self) -> None:  # ctrl+q (Textual's binding)
        self.action_quit_console()

    def action_help_quit(self) -> None:  # Ctrl-C (Textual's binding): stop and close, no question
        self.close_console()

    def close_console(self) -> None:
        """Stop a running run first (motion first, reason "console closed"), then close the controller
        (it waits for the loop's ramp and stops the processes it started) off the UI thread, then exit."""
        if self.closing:
            return
        self.closing = True
        self.stopped_run = stop_for_close(self.ctl)
        if self.stopped_run:
            self._say("[yellow]run stopped (console closed); closing when the platform is at neutral[/]")

        def close() -> None:
            if self.ctl is not None:
                self.ctl.close()
            code = 130 if self.stopped_run else 0
            # Asking the app to exit may never return: after SIGHUP (the terminal closed) Textual's
            # main loop can block writing to the dead terminal (seen with py-spy: waiting to put to its
            # output queue, full, that nothing drains), also while the app shuts down, after it stopped
            # "running". Everything that matters is done (the run stopped, the processes stopped, the
            # lock released), so a console whose App.run has not returned EXIT_GRACE_S later ends the
            # process itself, with the same status.
            threading.Thread(target=self._exit_app, args=(code,), name="console-exit", daemon=True).start()
            if self.returned is not None and not self.returned.wait(EXIT_GRACE_S):
                os._exit(code)

        threading.Thread(target=close, name="console-close", daemon=True).start()

    def _exit_app(self, code: int) -> None:
        if not self.is_running:  # stopped already (a test's app): asking would leave a coroutine never run
            return
        try:
            self.call_from_thread(self.exit, code)
        except RuntimeError:  # the app has stopped already
            pass
