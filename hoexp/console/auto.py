"""``hoexp console --auto``: the whole session unattended, with progress and time estimates."""

from __future__ import annotations

from hoexp.console import estimate as est
from hoexp.errors import FaultError, HoexpError
from hoexp.experiment.quality import status_text
from hoexp.experiment.session import journal

MAX_FAILED_STARTS = 3
"""Loop processes in a row that end without a result line before ``--auto`` gives up."""


def run_auto(ctl) -> list:
    """Run every remaining run of the session, as an operator pressing 'start next' would
    (breaks are journaled as due but not waited for: the simulated pilot needs none)."""
    journal(ctl.session_dir, "console_auto_start", order=ctl.order)
    ctl.start_platform()
    failed = 0
    while True:
        progress, nxt = ctl.progress()
        ctl.log(f"  progress: {est.session_line(ctl.estimate(progress))}")
        if nxt is None:
            ctl.session_complete = True
            break
        if ctl.break_due:
            ctl.log(f"  {ctl.break_text()}: not waited for in --auto")
            journal(ctl.session_dir, "break_skipped_auto", runs_since_break=ctl.runs_since_break)
            ctl.runs_since_break = 0
        ctl.log(f"  next: {nxt.condition} {nxt.run_id} ({nxt.why})")
        ctl.start_run(nxt)
        try:
            res = ctl.wait_run()
        except HoexpError as exc:  # the loop process died (killed, crashed): its file is recovered next
            ctl.log(f"  ! {exc}")
            failed += 1
            if nxt.attempt >= 3 or failed >= MAX_FAILED_STARTS:  # a loop that fails before its file exists
                raise FaultError(
                    f"{nxt.condition} {nxt.run_id}: the loop process failed {failed} time(s): {exc}"
                ) from None
            continue
        failed = 0
        ctl.log(
            f"  {res['condition']} {res['run_id']:<16} RMS e = {res['rms_e_deg']:6.3f} deg  "
            f"[{status_text(res['status'], res.get('quality'))}]" + (f" {res['reason']}" if res.get("reason") else "")
        )
        if res["status"] != "completed" and nxt.attempt >= 3:
            raise FaultError(f"{nxt.run_id}: three attempts failed (last: {res['reason']})")
    ctl.show("waiting", title="Session complete", subtitle="thank you")
    journal(ctl.session_dir, "console_auto_end")
    return progress
