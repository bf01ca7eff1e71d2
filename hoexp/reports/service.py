"""The analysis service: identify every recording the moment it is closed.

It subscribes to ``hoexp/<station>/recording/closed`` (the session runner announces each
closed run there), identifies completed measurement runs, publishes a summary on
``hoexp/<station>/analysis/summary`` and writes the same files as ``hoexp analyze`` (a JSON
per run, ``runs.csv`` and the figures, from all runs analysed so far). A corrupt or
truncated file gets an event on ``hoexp/<station>/analysis/error`` and the service carries on.
It holds the liveliness token ``hoexp/<station>/analysis/alive`` while it runs.

Trust: an announcement is untrusted input. It must be a JSON object of at most 64 KiB whose
``path`` names a regular ``.mcap`` file inside the recordings root (``..``, absolute paths
elsewhere, symlinks out, FIFOs and devices are refused, and the error says nothing about what
exists outside the root); a bad message gets an error event and never stops the worker. The
queue is bounded; an announcement that does not fit gets an error event (the file is picked up
by the catch-up scan at the next start). The service only reads recordings; it never runs
anything found in them.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

from hoexp.errors import HoexpError, RecordingError
from hoexp.recording.confine import recording_inside
from hoexp.reports.report import analyze_recording, safe_stem, write_json
from hoexp.station.transport import decode_json, key, publish_json


def summary_of(result: dict) -> dict:
    """What is published: the run, its critical c and the selected orders and VAF per c."""
    return dict(
        file=result["file"],
        subject=result["subject"],
        condition=result["condition"],
        run_id=result["run_id"],
        critical_c=result["critical_c"],
        n_models=result["n_models"],
        selected=[
            {k: s[k] for k in ("c", "n_a", "n_be", "n_bx", "n_ke", "n_kx", "VAF", "has_output_response")}
            for s in result["selected"]
        ],
    )


ANNOUNCEMENT_FIELDS = {
    "path": str,
    "plan": str,
    "subject": str,
    "condition": str,
    "run_id": str,
    "run_kind": str,
    "status": str,
}
"""The fields of a ``recording/closed`` announcement and their JSON types (``path`` is required)."""
MAX_QUEUE = 1000
"""Announcements waiting for the worker at most."""


def check_announcement(note) -> dict:
    """The announcement if it has the schema of :data:`ANNOUNCEMENT_FIELDS`; ValueError otherwise."""
    if not isinstance(note, dict):
        raise ValueError(f"an announcement is a JSON object, got {type(note).__name__}")
    if not isinstance(note.get("path"), str):
        raise ValueError("an announcement needs 'path', a string")
    bad = [k for k, t in ANNOUNCEMENT_FIELDS.items() if k in note and not isinstance(note[k], t)]
    if bad:
        raise ValueError(f"announcement fields of the wrong type: {', '.join(bad)} (strings expected)")
    return note


class AnalysisService:
    """Subscribe, analyse one recording at a time on a worker thread, publish, write files.

    Parameters
    ----------
    session : zenoh.Session
    station : str
    out : Path
        Report folder (as ``hoexp analyze --out``).
    recordings : Path
        The recordings root: only files inside it are read.
    grid, c_values
        ARX grid and c values (default: the recorded plan's).
    log : callable(str)
    catch_up : bool
        At start, queue every completed measurement run under `recordings` that has no result
        yet (what was announced while the service was down is not lost).
    """

    def __init__(
        self,
        session,
        station: str,
        out: Path,
        *,
        recordings: Path,
        grid=None,
        c_values=None,
        log=print,
        catch_up: bool = True,
    ):
        self.session, self.station, self.out = session, station, Path(out)
        self.recordings = Path(recordings).resolve()
        self.grid, self.c_values, self.log = grid, c_values, log
        (self.out / "runs").mkdir(parents=True, exist_ok=True)
        self.queue: queue.Queue = queue.Queue(maxsize=MAX_QUEUE)
        self.done = 0
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(key(station, "recording", "closed"), self._on_closed)
        # the console shows whether the service runs (hoexp/<station>/analysis/alive)
        self._token = session.liveliness().declare_token(key(station, "analysis", "alive"))
        self._catch_up = catch_up
        self._worker = threading.Thread(target=self._work, name="analysis", daemon=True)
        self._worker.start()

    def healthy(self) -> bool:
        """True while the worker thread runs (``hoexp analysis-service`` exits non-zero otherwise)."""
        return self._worker.is_alive()

    def _error(self, path, message: str) -> None:
        self.log(f"error: {message}")
        publish_json(
            self.session,
            key(self.station, "analysis", "error"),
            {"path": path if isinstance(path, str) else None, "error": message},
        )

    def enqueue_backlog(self, recordings: Path) -> int:
        """Queue every completed measurement run under `recordings` without a result yet."""
        from hoexp.reports.report import measurement_runs

        if not recordings.exists():
            return 0
        files, _ = measurement_runs([recordings])
        n = 0
        for f in files:
            self._put({"path": str(f.resolve()), "run_kind": "measurement", "status": "completed", "backlog": True})
            n += 1
        self.log(f"backlog: {n} completed measurement runs under {recordings} checked for missing results")
        return n

    def _put(self, note: dict) -> None:
        try:
            self.queue.put_nowait(note)
        except queue.Full:
            self._error(
                note.get("path"),
                f"{MAX_QUEUE} announcements are waiting; this one is dropped "
                "(the catch-up scan at the next start analyses it)",
            )

    def _on_closed(self, sample) -> None:
        try:
            self._put(check_announcement(decode_json(sample)))
        except ValueError as exc:
            self._error(None, f"bad announcement: {exc}")

    def _work(self) -> None:
        if self._catch_up:  # on the worker: the service is ready (and subscribed) at once
            self.enqueue_backlog(self.recordings)
        while not self._stop.is_set():
            try:
                note = self.queue.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                self.handle(note)
            except Exception as exc:  # noqa: BLE001  (one bad message never stops the service)
                self._error(
                    note.get("path") if isinstance(note, dict) else None,
                    f"could not analyse ({type(exc).__name__}: {exc})",
                )

    def handle(self, note: dict) -> dict | None:
        """Analyse one announced recording; returns the summary (None if skipped or failed)."""
        try:
            note = check_announcement(note)
        except ValueError as exc:
            self._error(None, f"bad announcement: {exc}")
            return None
        path = note["path"]
        if note.get("run_kind", "measurement") != "measurement" or note.get("status", "completed") != "completed":
            self.log(f"skip {path}: {note.get('run_kind')} run, status {note.get('status')}")
            return None
        try:
            file = recording_inside(self.recordings, path)
            from hoexp.recording import read_run

            md = read_run(file).metadata
            stem = safe_stem(md.get("plan_name"), md.get("subject"), md.get("condition"), md.get("run_id"))
            target = self.out / "runs" / f"{stem}.json"
            if target.exists():  # analysed before (a restart, or announced twice): never written twice
                import json

                previous = json.loads(target.read_text())
                if Path(previous.get("file", "")).resolve() != file:
                    raise RecordingError(
                        f"{file} has the identity of {previous.get('file')} (plan, subject, "
                        f"condition, run id {stem}), analysed before; not analysed again"
                    )
                self.log(f"already analysed: {file}")
                if note.get("backlog"):
                    return None
                summary = summary_of(previous)
                publish_json(self.session, key(self.station, "analysis", "summary"), summary)
                return summary
            result = analyze_recording(file, grid=self.grid, c_values=self.c_values)
        except (RecordingError, HoexpError, ValueError, OSError) as exc:
            self._error(path, str(exc))
            return None
        write_json(target, result)
        summary = summary_of(result)
        publish_json(self.session, key(self.station, "analysis", "summary"), summary)
        self.done += 1
        self.log(f"analysed {file}: critical c = {result['critical_c']}")
        try:
            self._refresh_report()
        except Exception as exc:  # noqa: BLE001  (figures are a convenience; the JSON and summary are out)
            self.log(f"report refresh failed: {exc}")
        return summary

    def _refresh_report(self) -> None:
        import json

        from hoexp.reports.pipeline import write_report

        runs = [json.loads(p.read_text()) for p in sorted((self.out / "runs").glob("*.json"))]
        write_report(self.out, runs, [], json_files=False)  # each result file is written once, above

    def close(self) -> None:
        self._stop.set()
        self._worker.join(timeout=5)
        self._sub.undeclare()
        self._token.undeclare()
