"""The operator console's terminal UI (Textual) over :class:`hoexp.console.controller.ConsoleController`.

Keys: ``s`` start the next run, ``r`` repeat the last run, ``a`` abort the running run,
``k`` skip the next run, ``e`` end the session, (each of these four asks for a reason, which
is journaled), ``b`` start / end a break, ``n`` add a note, ``d`` the subject's details,
``p`` (re)start the platform, ``q`` (or ctrl+q) quit.

Stopping is motion first (:mod:`hoexp.console.stopping`): ``a`` stops the run at once (the
platform ramps to neutral from the loop's next tick) and asks for the reason afterwards
(Escape: no reason given); the reason goes into the recording. Quitting during a run asks
first (``y``), then stops the run ("console closed") and closes; Ctrl-C, SIGTERM and SIGHUP
(the terminal closed) do the same without asking, and so does the console crashing. The app
exits 130 when closing it stopped a run, 0 otherwise; it stops the processes it started.

Panels: the conditions in the subject's order with each run's RMS error (T training, M
measurement) and the training rule's decision; the session's progress and time left; the
running run's progress bar; the live trace of e (last 5 s); the station's health (platform,
analysis service, tick lateness and overruns); the break timer; the subject's details and
notes; the analysis service's last result per run; and the log.
"""

from __future__ import annotations

import asyncio
import signal
import threading
from collections import deque
from pathlib import Path

from rich.markup import escape
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.widgets import DataTable, Footer, Header, OptionList, RichLog, Static

from hoexp.console import estimate as est
from hoexp.console.controller import ConsoleController
from hoexp.console.screens import DetailsScreen, LineScreen
from hoexp.console.stopping import stop_for_close
from hoexp.console.tui_stop import StopKeys
from hoexp.errors import HoexpError
from hoexp.experiment import quality


class ConsoleApp(StopKeys, App):
    """Run one subject's session run by run."""

    CSS = """
    #main { height: auto; }
    #left { width: 1fr; height: auto; }
    #right { width: 60; height: auto; }
    .panel { border: round $accent; height: auto; padding: 0 1; }
    #break.due { border: round $warning; color: $warning; }
    #log { height: 1fr; min-height: 6; border: round $primary; }
    DataTable { height: auto; }
    """
    BINDINGS = [
        Binding("s", "start", "start next"),
        Binding("r", "repeat", "repeat"),
        Binding("a", "abort", "abort"),
        Binding("k", "skip", "skip"),
        Binding("e", "end_session", "end session"),
        Binding("b", "break", "break"),
        Binding("n", "note", "note"),
        Binding("d", "details", "subject"),
        Binding("p", "platform", "platform"),
        Binding("q", "quit_console", "quit"),
    ]

    def __init__(
        self,
        plan_path: Path,
        plan,
        subject: str | None,
        recordings: Path,
        endpoint: str,
        station: str,
        loop_args,
        *,
        start_platform: bool = True,
    ):
        super().__init__()
        self.plan_path, self.plan, self.subject = plan_path, plan, subject
        self.recordings, self.endpoint, self.station, self.loop_args = recordings, endpoint, station, loop_args
        self.start_platform_at_open = start_platform
        self.ctl: ConsoleController | None = None
        self.next_run = None
        self.progress_rows: list = []
        self.messages: deque = deque(maxlen=500)
        """What the log shows (with markup), the latest last."""
        self.title = f"hoexp console - {plan.name}"
        self.stopped_run = False
        """True once closing the console stopped a run (the exit status is then 130)."""
        self.closing = False

    def compose(self) -> ComposeResult:
        yield Header()
        yield OptionList(*[f"subject {s}" for s in self.plan.design.subjects], id="subjects")
        yield DataTable(id="progress")
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield Static("choose a subject", id="session", classes="panel")
                yield Static("", id="run", classes="panel", markup=False)
                yield Static("", id="trace", classes="panel", markup=False)
            with Vertical(id="right"):
                yield Static("", id="health", classes="panel", markup=False)
                yield Static("", id="break", classes="panel", markup=False)
                yield Static("", id="subject", classes="panel", markup=False)
                yield Static("", id="analysis", classes="panel", markup=False)
        yield RichLog(id="log", wrap=True, markup=True)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#progress", DataTable)
        table.add_columns("condition", "K_mf", "RMS e per run (deg; ! below quality)", "measurement", "decision")
        for pid in ("session", "run", "trace", "health", "break", "subject", "analysis"):
            self.query_one(f"#{pid}", Static).border_title = pid
        if self.subject is not None:
            self._open(self.subject)
        self.set_interval(0.2, self._refresh_status)
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):  # the path of Ctrl-C: stop first, then close
            try:
                loop.add_signal_handler(signum, self.close_console)
            except (NotImplementedError, RuntimeError, ValueError):  # not the main thread (tests), no such signal
                pass

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        if self.ctl is None:
            self._open(self.plan.design.subjects[event.option_index])

    def _say(self, text: str) -> None:
        self.messages.append(text)
        self.query_one("#log", RichLog).write(text)

    def _log_any_thread(self, text: str) -> None:
        text = escape(text)  # the controller's messages are plain text
        if threading.current_thread() is threading.main_thread():
            self._say(text)
        else:
            self.call_from_thread(self._say, text)

    def _open(self, subject: str) -> None:
        self.subject = subject
        self.query_one("#subjects", OptionList).display = False
        try:
            self.ctl = ConsoleController(
                self.plan_path,
                self.plan,
                subject,
                self.recordings,
                endpoint=self.endpoint,
                station=self.station,
                loop_args=self.loop_args,
                log=self._log_any_thread,
            )
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
            return
        self.sub_title = f"subject {subject}"
        self._say(f"subject {subject}: order {' '.join(self.ctl.order)}")
        if self.start_platform_at_open:
            self.action_platform()
        self._refresh_table()

    def _refresh_table(self) -> None:
        table = self.query_one("#progress", DataTable)
        table.clear()
        progress, nxt = self.ctl.progress()
        self.progress_rows = progress
        for p in progress:
            cond = self.plan.conditions[p.condition]
            meas = f"{len(p.measurement_rms)}/{self.plan.training.measurement_runs}"
            table.add_row(
                p.condition + (" <" if nxt and nxt.condition == p.condition else ""),
                f"{cond.motion.k_mf:g}",
                est.trend_text(p),
                meas,
                p.decision if p.training_done else f"training: {p.decision}",
            )
        self.next_run = nxt
        self.ctl.session_complete = nxt is None
        if self.ctl.ended is not None:
            self._say(f"[yellow]session ended by the operator: {escape(self.ctl.ended)}[/]")
        else:
            self._say(
                f"next: {nxt.condition} {nxt.run_id} - {escape(nxt.why)}" if nxt else "[green]session complete[/]"
            )
            if nxt is None:
                self.ctl.show("waiting", title="Session complete", subtitle="thank you")
        self._refresh_status()

    def _refresh_status(self) -> None:
        ctl = self.ctl
        if ctl is None:
            return
        try:
            session = self.query_one("#session", Static)
        except NoMatches:  # the app is shutting down (its widgets are gone) and the 0.2 s timer ticked once more
            return
        left = ctl.break_left_s()
        if left is not None and left <= 0:
            ctl.end_break()
            self._say("[green]break over[/]")
        e = ctl.estimate(self.progress_rows)
        done = self.next_run is None
        head = "[green]session complete[/] | " if done else ("[yellow]session ended[/] | " if ctl.ended else "")
        nxt = "" if done else f"\nnext: {self.next_run.condition} {self.next_run.run_id} ({self.next_run.kind})"
        total = e.runs_done + e.runs_left_min
        session.update(f"{head}{est.session_line(e)}\n{est.bar(e.runs_done / total if total else 1.0, 40)}{nxt}")
        self.query_one("#run", Static).update(ctl.run_text())
        trace = ctl.trace
        finite = [v for v in trace if v is not None]
        span = f"{len(trace) * (ctl.status.get('trace_dt_s') or 0.1):.0f} s" if trace else "-"
        self.query_one("#trace", Static).update(
            f"e, last {span} (full scale ±{self.plan.display.full_scale_deg:g} deg)\n"
            + (est.sparkline(trace, 50, self.plan.display.full_scale_deg) if trace else "(no trace yet)")
            + (f"\nnow {finite[-1]:+.2f} deg, |e| max {max(abs(v) for v in finite):.2f} deg" if finite else "")
        )
        self.query_one("#health", Static).update(ctl.health_text().replace(" | ", "\n"))
        brk = self.query_one("#break", Static)
        brk.update(ctl.break_text())
        brk.set_class(ctl.break_due or left is not None, "due")
        fields = ctl.details.get("fields", {})
        lines = [", ".join(f"{k}: {v}" for k, v in fields.items()) or "no details yet (d)"]
        if ctl.details.get("notes"):
            lines.append(ctl.details["notes"][:200])
        lines += [f"{t[11:19]} {text}" for t, text in ctl.notes[-4:]]
        self.query_one("#subject", Static).update("\n".join(lines))
        self.query_one("#analysis", Static).update("\n".join(ctl.health.analysis_lines()) or "no results yet")

    # -- actions --------------------------------------------------------------------------
    def _ask(self, title: str, then) -> None:
        """Ask for a line of text; `then(text)` unless cancelled."""
        self.push_screen(
            LineScreen(title, "reason (optional), Enter: go, Escape: cancel"), lambda v: v is None or then(v)
        )

    def _launch(self, nxt, action: str, reason: str = "") -> None:
        try:
            self.ctl.start_run(nxt, action, reason)
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
            return
        self._say(f"{action}: {nxt.condition} {nxt.run_id}" + (f" ({escape(reason)})" if reason else ""))
        threading.Thread(target=self._wait, daemon=True).start()

    def _wait(self) -> None:
        try:
            res = self.ctl.wait_run()
            color = {"completed": "green", "aborted": "yellow"}.get(res["status"], "red")
            rms = res["rms_e_deg"]
            rms_txt = f"RMS e = {rms:.3f} deg " if rms == rms else ""
            reason = res.get("reason") or ""
            status = "" if reason.startswith(res["status"]) else f"{res['status']} "  # "aborted aborted by ..."
            msg = f"{res['condition']} {res['run_id']}: {rms_txt}[{color}]{status}{escape(reason)}[/]"
            if (below := quality.status_text(res["status"], res.get("quality"))) != res["status"]:
                msg += f"\n[yellow]{res['run_id']}: {escape(below)}; repeat it with r[/]"
        except HoexpError as exc:
            msg = f"[red]{escape(str(exc))}[/]"
        if self.closing or not self.is_running:  # the app is closing or gone: nothing to show it on
            return
        try:
            self.call_from_thread(self._say, msg)
            self.call_from_thread(self._refresh_table)
        except RuntimeError:  # the app stopped meanwhile
            pass

    def action_start(self) -> None:
        if self.ctl is None or self.next_run is None or self.ctl.running:
            return
        if self.ctl.break_due:
            self._say("[yellow]a break is due (b starts it); starting the run anyway[/]")
            self.ctl.runs_since_break = 0
        self._launch(self.next_run, "start")

    def action_repeat(self) -> None:
        if self.ctl is not None and not self.ctl.running and (nxt := self.ctl.repeat_next()) is not None:
            self._ask(f"repeat {nxt.condition} {nxt.run_id}: why?", lambda r: self._launch(nxt, "repeat", r))

    def action_skip(self) -> None:
        if self.ctl is not None and not self.ctl.running and (nxt := self.next_run) is not None:
            what = "the remaining training of" if nxt.kind == "training" else "the run"
            slot = nxt.run_id.split("-a")[0]
            self._ask(f"skip {what} {nxt.condition} {slot}: why?", lambda r: self._skip(nxt, r))

    def _skip(self, nxt, reason: str) -> None:
        try:
            self.ctl.skip(nxt, reason)
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
            return
        slot = nxt.run_id.split("-a")[0]
        self._say(f"[yellow]skipped[/] {nxt.condition} {slot} ({escape(reason) or 'no reason given'})")
        self._refresh_table()

    def action_end_session(self) -> None:
        if self.ctl is not None and self.ctl.ended is None:
            self._ask("end the session: why?", self._end)

    def _end(self, reason: str) -> None:
        try:
            self.ctl.end_session(reason)
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
            return
        self._refresh_table()

    def action_break(self) -> None:
        if self.ctl is None:
            return
        try:
            if self.ctl.break_left_s() is not None:
                self.ctl.end_break()
                self._say("break ended early")
            else:
                self.ctl.start_break()
                self._say(f"break of {est.format_duration(self.plan.session.break_s)} started")
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
        self._refresh_status()

    def action_note(self) -> None:
        if self.ctl is not None:
            self.push_screen(LineScreen("note (journaled with the time)"), lambda v: v is None or self._note(v))

    def _note(self, text: str) -> None:
        try:
            self.ctl.add_note(text)
            self._say(f"note: {escape(text)}")
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")
        self._refresh_status()

    def action_details(self) -> None:
        if self.ctl is not None:
            self.push_screen(DetailsScreen(self.ctl.details), lambda v: v is None or self._details(v))

    def _details(self, details: dict) -> None:
        try:
            path = self.ctl.save_details(details["fields"], details["notes"])
            self._say(f"subject details saved: {escape(str(path))}")
        except HoexpError as exc:
            self._say(f"[red]{exc}[/] (not saved; d to try again)")
        self._refresh_status()

    def action_platform(self) -> None:
        if self.ctl is None:
            return
        try:
            self.ctl.start_platform()
            self._say("platform alive" + (" | participant's display alive" if self.ctl.display_session else ""))
        except HoexpError as exc:
            self._say(f"[red]{escape(str(exc))}[/]")


def run_tui(plan_path, plan, subject, recordings, endpoint, station, loop_args) -> int:
    """Run the console's UI; exit status 130 if closing it stopped a run, else 0 (1 after a crash).

    Whatever ends the app (a crash included), a run still going is stopped and the controller closed."""
    app = ConsoleApp(plan_path, plan, subject, recordings, endpoint, station, loop_args)
    app.returned = threading.Event()  # this process ends itself if closing leaves the app stuck
    try:
        app.run()
    finally:
        app.returned.set()
        if not app.closing:  # not closed through close_console: a crash, or the app ended otherwise
            app.stopped_run = stop_for_close(app.ctl)
        if app.ctl is not None:
            app.ctl.close()  # once: a second call does nothing
    if app.stopped_run:
        return 130
    return app.return_code or 0
