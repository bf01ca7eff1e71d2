"""The analysis service: identify every recording the moment it is closed.

It subscribes to ``hoexp/<station>/recording/closed`` (the session runner announces each
closed run there), identifies completed measurement runs, publishes a summary on
``hoexp/<station>/analysis/summary`` and writes the same files as ``hoexp analyze`` (a JSON
per run, ``runs.csv`` and the figures, from all runs analysed so far). A corrupt or
truncated file gets an event on ``hoexp/<station>/analysis/error`` and the service carries on.
The service only reads recordings; it never runs anything found in them.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

from hoexp.errors import HoexpError, RecordingError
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


class AnalysisService:
    """Subscribe, analyse one recording at a time on a worker thread, publish, write files.

    Parameters
    ----------
    session : zenoh.Session
    station : str
    out : Path
        Report folder (as ``hoexp analyze --out``).
    grid, c_values
        ARX grid and c values (default: the recorded plan's).
    log : callable(str)
    """

    def __init__(
        self, session, station: str, out: Path, *, grid=None, c_values=None, log=print, recordings: Path | None = None
    ):
        self.session, self.station, self.out = session, station, Path(out)
        self.grid, self.c_values, self.log = grid, c_values, log
        (self.out / "runs").mkdir(parents=True, exist_ok=True)
        self.queue: queue.Queue = queue.Queue()
        self.done = 0
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(key(station, "recording", "closed"), self._on_closed)
        self._worker = threading.Thread(target=self._work, name="analysis", daemon=True)
        if recordings is not None:
            self.enqueue_backlog(Path(recordings))
        self._worker.start()

    def enqueue_backlog(self, recordings: Path) -> int:
        """Queue every completed measurement run under `recordings` without a result yet
        (after a restart: what was announced while the service was down is not lost)."""
        from hoexp.reports.report import measurement_runs

        if not recordings.exists():
            return 0
        files, _ = measurement_runs([recordings])
        n = 0
        for f in files:
            self.queue.put(
                {"path": str(f.resolve()), "run_kind": "measurement", "status": "completed", "backlog": True}
            )
            n += 1
        self.log(f"backlog: {n} completed measurement runs under {recordings} checked for missing results")
        return n

    def _on_closed(self, sample) -> None:
        try:
            self.queue.put(decode_json(sample))
        except ValueError as exc:
            publish_json(
                self.session,
                key(self.station, "analysis", "error"),
                {"path": None, "error": f"bad announcement: {exc}"},
            )

    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                note = self.queue.get(timeout=0.2)
            except queue.Empty:
                continue
            self.handle(note)

    def handle(self, note: dict) -> dict | None:
        """Analyse one announced recording; returns the summary (None if skipped or failed)."""
        path = note.get("path")
        if note.get("run_kind", "measurement") != "measurement" or note.get("status", "completed") != "completed":
            self.log(f"skip {path}: {note.get('run_kind')} run, status {note.get('status')}")
            return None
        try:
            if not isinstance(path, str):
                raise RecordingError(f"announcement without a recording path: {note}")
            from hoexp.recording import read_run

            md = read_run(Path(path)).metadata
            target = self.out / "runs" / f"{safe_stem(md.get('subject'), md.get('condition'), md.get('run_id'))}.json"
            if target.exists():  # analysed before (a restart, or announced twice): never written twice
                import json

                self.log(f"already analysed: {path}")
                if note.get("backlog"):
                    return None
                summary = summary_of(json.loads(target.read_text()))
                publish_json(self.session, key(self.station, "analysis", "summary"), summary)
                return summary
            result = analyze_recording(Path(path), grid=self.grid, c_values=self.c_values)
        except (RecordingError, HoexpError, ValueError, OSError) as exc:
            self.log(f"error: {exc}")
            publish_json(self.session, key(self.station, "analysis", "error"), {"path": path, "error": str(exc)})
            return None
        write_json(target, result)
        summary = summary_of(result)
        publish_json(self.session, key(self.station, "analysis", "summary"), summary)
        self.done += 1
        self.log(f"analysed {path}: critical c = {result['critical_c']}")
        try:
            self._refresh_report()
        except Exception as exc:  # figures are a convenience; the JSON and the summary are out already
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
