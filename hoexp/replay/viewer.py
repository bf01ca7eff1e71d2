"""``hoexp replay``: open recordings in the Rerun viewer, stream them to one, or save ``.rrd`` files.

Library functions (used by the command, the live sink and the tests):

* :func:`convert` - one recording to one ``.rrd`` file (no viewer needed);
* :func:`replay` - files and folders to a viewer (spawned or running) or to ``.rrd`` files;
* :func:`attach_sink`, :func:`spawn_viewer`, :func:`check_viewer` - where a recording goes;
* :func:`pause_viewer` - pause a viewer's replayed recordings at run time 0 (rerun 0.46's
  blueprints have no play state any more, so this goes through the viewer's own API).

Every port hoexp opens binds to loopback: a spawned viewer is started with
``--bind 127.0.0.1`` (``rr.spawn`` would listen on all interfaces), and ``--connect`` defaults
to ``rerun+http://127.0.0.1:9876/proxy``.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlparse

from hoexp.errors import FaultError, HoexpError, RecordingError, UsageError

__all__ = [
    "DEFAULT_CONNECT",
    "DEFAULT_PORT",
    "attach_sink",
    "check_viewer",
    "convert",
    "pause_viewer",
    "replay",
    "rerun_executable",
    "spawn_viewer",
]

DEFAULT_PORT = 9876
DEFAULT_CONNECT = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
SPAWNED: dict[int, subprocess.Popen] = {}
"""Viewers started by :func:`spawn_viewer` in this process, by port (each in its own process group)."""


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (next to the Python executable, else on PATH)."""
    here = Path(sys.executable).with_name("rerun")
    found = str(here) if here.exists() else shutil.which("rerun")
    if not found:
        raise HoexpError("the rerun viewer (`rerun`, from rerun-sdk) is not installed in this environment")
    return found


def _host_port(url: str) -> tuple[str, int]:
    parsed = urlparse(url)
    if parsed.scheme not in ("rerun", "rerun+http", "rerun+https") or parsed.path.rstrip("/") != "/proxy":
        raise UsageError(f"--connect {url}: expected a viewer address like {DEFAULT_CONNECT}")
    return parsed.hostname or "127.0.0.1", parsed.port or DEFAULT_PORT


def _listening(host: str, port: int, timeout: float = 1.0) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def check_viewer(url: str) -> str:
    """Check that a viewer (or ``rerun --serve-grpc`` proxy) listens at `url`; return the url.

    Raises
    ------
    HoexpError
        If the address is malformed or nothing accepts connections there.
    """
    host, port = _host_port(url)
    if not _listening(host, port):
        raise HoexpError(
            f"no rerun viewer is listening at {url}; start one with "
            f"`rerun --bind 127.0.0.1 --port {port}`, or leave out --connect to spawn one"
        )
    return url


def spawn_viewer(port: int = DEFAULT_PORT, *, timeout_s: float = 20.0) -> str:
    """Start a detached rerun viewer listening on 127.0.0.1:`port` (or reuse one already there).

    Returns
    -------
    str
        The viewer's address, ``rerun+http://127.0.0.1:<port>/proxy``.

    Raises
    ------
    HoexpError
        If the viewer cannot be started (no display, missing graphics driver) or does not listen
        within `timeout_s`.
    """
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if _listening("127.0.0.1", port, 0.5):
        return url
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise HoexpError(
            "no display to open the rerun viewer on (DISPLAY is not set); "
            "use --save OUT.rrd, or --connect to a viewer running elsewhere"
        )
    log = tempfile.TemporaryFile()  # noqa: SIM115 - the viewer outlives this call; read only on failure
    proc = subprocess.Popen(
        [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon", "--memory-limit", "75%"],
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=log,
        start_new_session=True,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )

    def failed() -> HoexpError:
        log.seek(0)
        tail = [line for line in log.read().decode(errors="replace").splitlines() if "rror" in line][-2:]
        log.close()
        return FaultError(
            f"the rerun viewer exited at start (status {proc.returncode}): "
            + (" / ".join(tail) or "no message")
            + "; use --save OUT.rrd where no display is available"
        )

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise failed()
        if _listening("127.0.0.1", port, 0.2):
            # The gRPC server listens before the window opens: give a failing window time to fail.
            grace = time.monotonic() + 2.0
            while time.monotonic() < grace:
                if proc.poll() is not None:
                    raise failed()
                time.sleep(0.1)
            SPAWNED[port] = proc
            log.close()  # the viewer keeps writing to its own descriptor of the (unlinked) file
            return url
        time.sleep(0.1)
    raise FaultError(f"the rerun viewer did not listen on 127.0.0.1:{port} within {timeout_s:.0f} s")


def attach_sink(rec, *, save=None, connect: str | None = None, blueprint=None) -> None:
    """Send `rec` to a file (`save`) or to the viewer at `connect` (checked first), with `blueprint`."""
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(os.fspath(save), default_blueprint=blueprint)
    elif connect is not None:
        rec.connect_grpc(check_viewer(connect), default_blueprint=blueprint)
    else:
        raise ValueError("attach_sink needs save or connect")


def pause_viewer(url: str, recording_ids, *, timeout_s: float = 10.0) -> bool:
    """Pause the viewer at `url` at run time 0 for each recording of `recording_ids` (best effort).

    A viewer follows a streamed recording to its newest data; rerun 0.46 dropped the time
    panel's play state from blueprints, so the replay pauses it through ``rerun.Viewer``.

    Returns
    -------
    bool
        False if `url` is no viewer (a ``rerun --serve-grpc`` proxy has no viewer control) or
        the recordings did not arrive within `timeout_s`; nothing is raised.
    """
    import rerun as rr

    from hoexp.replay.log import TIMELINE

    wanted = set(recording_ids)
    try:
        viewer = rr.Viewer.connect(url)
        deadline = time.monotonic() + timeout_s
        while True:  # store ids are "Recording:<application id>:<recording id>"
            stores = {r.store_id.rsplit(":", 1)[-1]: r.store_id for r in viewer.get_state().recordings}
            if wanted <= set(stores) or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        for rid in sorted(wanted & set(stores)):
            viewer.set_time(TIMELINE, duration=0.0, play_state="paused", recording=stores[rid])
    except Exception:  # noqa: BLE001 - a nicety: the data are in the viewer already
        return False
    return wanted <= set(stores)


def _send_run(run, *, save=None, connect=None, blueprint=None, result=None, others=()) -> str:
    from hoexp.replay import log as rp

    rec = rp.new_recording(rp.recording_id_for(run.metadata, run.start_time_ns, run.path))
    attach_sink(rec, save=save, connect=connect, blueprint=blueprint)
    try:
        rp.log_run(rec, run)
        if result is not None:
            from hoexp.replay.analysis import log_analysis

            log_analysis(rec, result, others=others)
        rec.flush(timeout_sec=60.0)
    finally:
        rec.disconnect()
    return rec.get_recording_id()


def _span(run) -> float:
    """Plot span of a run: its last tick time, at least 1 s."""
    return max(float(run.signals["t"][-1]) if run.n_ticks else 0.0, 1.0)


def convert(path, out, *, result: dict | None = None, others=()) -> Path:
    """Convert one recording to an ``.rrd`` file with the replay blueprint.

    Parameters
    ----------
    path : path-like
        An MCAP run file.
    out : path-like
        The ``.rrd`` file to write (replaced if it exists).
    result : dict, optional
        Its analysis result, logged under ``/analysis`` (and the blueprint gets the analysis tab).
    others : list of dict
        Further results for the output-response fraction of the condition.

    Returns
    -------
    Path
    """
    from hoexp.recording import read_run
    from hoexp.replay.blueprint import run_blueprint

    run = read_run(path)
    blueprint = run_blueprint(analysis=result is not None, span_s=_span(run))
    _send_run(run, save=out, blueprint=blueprint, result=result, others=others)
    return Path(out)


def _merge(parts: list[Path], out: Path) -> None:
    done = subprocess.run(
        [rerun_executable(), "rrd", "merge", *map(str, parts), "-o", str(out)],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if done.returncode != 0:
        raise FaultError(f"rerun rrd merge failed for {out}: {done.stderr.strip()[-400:]}")


def replay(
    paths,
    *,
    save=None,
    connect: str | None = None,
    port: int = DEFAULT_PORT,
    results=None,
    analyze: bool = False,
    log=print,
) -> list[str]:
    """Replay recordings: one rerun recording per run, all of application ``hoexp``.

    Parameters
    ----------
    paths : path or list of paths
        MCAP files and folders (searched recursively, as :func:`hoexp.recording.expand_paths`).
    save : path-like, optional
        ``*.rrd``: one file holding every run's recording (several runs are merged with
        ``rerun rrd merge``); any other path: a folder with one ``.rrd`` per run.
    connect : str, optional
        Address of a running viewer. Without `save` and `connect` a viewer is spawned on
        127.0.0.1:`port`. A viewer is paused at run time 0 afterwards (:func:`pause_viewer`).
    results : list of dict, optional
        Analysis results; each run gets the one matching it (:func:`~hoexp.replay_analysis.match_result`).
    analyze : bool
        Identify every measurement run now (slow: about a second per run) and log the result.
    log : callable
        Progress lines.

    Returns
    -------
    list of str
        The recording ids sent.
    """
    from hoexp.recording import expand_paths, read_run
    from hoexp.replay.analysis import match_result
    from hoexp.replay.blueprint import run_blueprint

    files = expand_paths(paths)
    if not files:
        raise RecordingError(f"no recordings (*.mcap) found in {paths}")
    runs = [read_run(f) for f in files]  # every file is checked before anything is sent
    results = list(results or [])
    if analyze:
        from hoexp.reports.report import analyze_recording

        for run in runs:
            if run.metadata.get("run_kind") == "measurement" and run.complete and match_result(results, run) is None:
                results.append(analyze_recording(run.path))
    blueprint = run_blueprint(analysis=bool(results), span_s=max(_span(run) for run in runs))
    if save is None and connect is None:
        connect = spawn_viewer(port)
    save = Path(save) if save is not None else None
    merged = save is not None and save.suffix == ".rrd" and len(runs) > 1
    tmp = Path(tempfile.mkdtemp(prefix=".hoexp-replay-", dir=save.parent if save else None)) if merged else None
    roots = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths)]
    ids, parts = [], []
    try:
        for i, run in enumerate(runs):
            if save is None:
                target = None
            elif merged:
                target = tmp / f"{i:05d}.rrd"
            elif save.suffix == ".rrd":
                target = save
            else:
                root = next((r for r in roots if r.is_dir() and r.resolve() in run.path.resolve().parents), None)
                rel = run.path.resolve().relative_to(root.resolve()) if root else Path(run.path.name)
                target = save / rel.with_suffix(".rrd")
            result = match_result(results, run)
            ids.append(
                _send_run(
                    run,
                    save=target,
                    connect=None if target else connect,
                    result=result,
                    blueprint=blueprint if not merged or i == 0 else None,
                    others=results,
                )
            )
            parts.append(target)
            log(f"{run.path} -> {target or connect}" + (" (with analysis)" if result else ""))
        if merged:
            _merge(parts, save)
            log(f"{len(parts)} recordings in {save}")
        if save is None and not pause_viewer(connect, ids):
            log(f"(the recordings at {connect} could not be paused; the viewer follows the newest data)")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return ids
