"""The operator console's terminal UI (Textual) over :class:`hoexp.console.ConsoleController`.

Keys: ``s`` start the next run, ``r`` repeat the last run, ``a`` abort the running run,
``p`` (re)start the platform, ``q`` quit. The table shows the subject's Latin-square order
and progress with the training-consistency decision; the status line shows the running
run, its tick lateness, the platform's liveliness and the last RMS error.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path

from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.widgets import DataTable, Footer, Header, OptionList, RichLog, Static

from hoexp.console.controller import ConsoleController
from hoexp.errors import HoexpError


class ConsoleApp(App):
    """Run one subject's session run by run."""

    CSS = "#status { height: 3; border: round $accent; } #log { height: 1fr; } DataTable { height: auto; }"
    BINDINGS = [
        Binding("s", "start", "start next"),
        Binding("r", "repeat", "repeat last"),
        Binding("a", "abort", "abort run"),
        Binding("p", "platform", "start platform"),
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
        self.title = f"hoexp console - {plan.name}"

    def compose(self) -> ComposeResult:
        yield Header()
        with Vertical():
            yield OptionList(*[f"subject {s}" for s in self.plan.design.subjects], id="subjects")
            yield DataTable(id="progress")
            yield Static("choose a subject", id="status")
            yield RichLog(id="log", wrap=True)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#progress", DataTable)
        table.add_columns("condition", "display / motion", "training RMS (deg)", "measurement", "decision")
        if self.subject is not None:
            self._open(self.subject)
        self.set_interval(0.2, self._refresh_status)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        if self.ctl is None:
            self._open(self.plan.design.subjects[event.option_index])

    def _say(self, text: str) -> None:
        self.query_one("#log", RichLog).write(text)

    def _open(self, subject: str) -> None:
        self.subject = subject
        self.query_one("#subjects", OptionList).display = False
        self.ctl = ConsoleController(
            self.plan_path,
            self.plan,
            subject,
            self.recordings,
            endpoint=self.endpoint,
            station=self.station,
            loop_args=self.loop_args,
            log=lambda m: (
                self.call_from_thread(self._say, m)
                if threading.current_thread() is not threading.main_thread()
                else self._say(m)
            ),
        )
        self._say(f"subject {subject}: order {' '.join(self.ctl.order)}")
        if self.start_platform_at_open:
            self.action_platform()
        self._refresh_table()

    def _refresh_table(self) -> None:
        table = self.query_one("#progress", DataTable)
        table.clear()
        progress, nxt = self.ctl.progress()
        for p in progress:
            cond = self.plan.conditions[p.condition]
            rms = " ".join(f"{r:.2f}" for r in p.training_rms) or "-"
            meas = f"{len(p.measurement_rms)}/{self.plan.training.measurement_runs}"
            table.add_row(
                p.condition,
                f"{cond.display} / K_mf {cond.motion.k_mf:g}",
                rms,
                meas,
                p.decision if p.training_done else "training",
            )
        self.next_run = nxt
        self._say(f"next: {nxt.condition} {nxt.run_id} - {nxt.why}" if nxt else "session complete")

    def _refresh_status(self) -> None:
        if self.ctl is None:
            return
        st = self.ctl.status
        last = self.ctl.last
        last_txt = (
            f"last {last['run_id']} RMS {last['rms_e_deg']:.3f} deg [{last['status']}]"
            if last and not math.isnan(last["rms_e_deg"])
            else (f"last {last['run_id']} [{last['status']}]" if last else "")
        )
        run_txt = (
            f"{st.get('state')} {st.get('run_id', '')} t={st.get('t', 0):.1f}s" if st.get("state") != "idle" else "idle"
        )
        late = st.get("max_lateness_ms")
        parts = [run_txt]
        if late is not None and st.get("state") == "running":
            parts.append(f"tick lateness {late:.2f} ms")
        parts.append(f"platform {'alive' if self.ctl.platform_alive else 'NOT alive'}")
        if last_txt:
            parts.append(last_txt)
        self.query_one("#status", Static).update(" | ".join(parts))

    # -- actions --------------------------------------------------------------------------
    def _launch(self, nxt, action: str) -> None:
        try:
            self.ctl.start_run(nxt, action)
        except HoexpError as exc:
            self._say(f"[red]{exc}")
            return
        self._say(f"{action}: {nxt.condition} {nxt.run_id}")
        threading.Thread(target=self._wait, daemon=True).start()

    def _wait(self) -> None:
        try:
            res = self.ctl.wait_run()
            msg = f"{res['condition']} {res['run_id']}: RMS e = {res['rms_e_deg']:.3f} deg [{res['status']}] {res.get('reason', '')}"
        except HoexpError as exc:
            msg = f"[red]{exc}"
        self.call_from_thread(self._say, msg)
        self.call_from_thread(self._refresh_table)

    def action_start(self) -> None:
        if self.ctl is None or self.next_run is None:
            return
        self._launch(self.next_run, "start")

    def action_repeat(self) -> None:
        if self.ctl is not None and (nxt := self.ctl.repeat_next()) is not None:
            self._launch(nxt, "repeat")

    def action_abort(self) -> None:
        if self.ctl is not None and self.ctl.running:
            self.ctl.abort()
            self._say("abort requested")

    def action_platform(self) -> None:
        try:
            self.ctl.start_platform()
            self._say("platform alive")
        except HoexpError as exc:
            self._say(f"[red]{exc}")

    def action_quit_console(self) -> None:
        if self.ctl is not None:
            self.ctl.close()
        self.exit(0)


def run_tui(plan_path, plan, subject, recordings, endpoint, station, loop_args) -> int:
    return ConsoleApp(plan_path, plan, subject, recordings, endpoint, station, loop_args).run() or 0
