"""Stream a run to the Rerun viewer while it runs, without delaying the tick.

:class:`RerunLiveSink` is an ``on_tick`` hook for :func:`hoexp.run.execute_run`. Called from the
tick, it only appends the sample to a deque. A background thread wakes ``rate_hz`` times a
second, takes every buffered sample and hands the batch, as one block of float64 columns, to a
**sender process** (``python -m hoexp.replay_live``) through a pipe; that process sends the
columns (``send_columns``) to the same ``/signals`` and ``/display`` entities that
``hoexp replay`` writes, so a live view and a replay look alike::

    sink = RerunLiveSink.for_spec(spec, connect=DEFAULT_CONNECT)   # or save="live.rrd"
    try:
        execute_run(spec, path, source, platform, clock=clock, on_tick=sink)
    finally:
        sink.close()

Why a process: rerun's ``send_columns`` holds the GIL while it converts and queues a chunk
(measured here: 40-75 us typically, up to 3-6 ms now and then), and a sender *thread* in the loop
process delayed the 100 Hz tick by that much (p99 start lateness 0.01 -> 0.4-3 ms). In the loop
process the thread now only builds one small array and writes it to a pipe (tens of us, a few
times a second). Sending problems (viewer gone, ...) never reach the tick: they are counted in
``errors`` and the samples are dropped.
"""

from __future__ import annotations

import collections
import json
import os
import select
import struct
import subprocess
import sys
import tempfile
import threading
import uuid
from pathlib import Path
from typing import Self

import numpy as np

from hoexp.sim.signals import TICK_FIELDS, TickSample

__all__ = ["RerunLiveSink", "live_factory"]

_HEADER = struct.Struct("<cI")  # message kind, payload length


def _write(stream, kind: bytes, payload: bytes) -> None:
    stream.write(_HEADER.pack(kind, len(payload)) + payload)
    stream.flush()


def _read(stream) -> tuple[bytes | None, bytes]:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None, b""
    kind, size = _HEADER.unpack(head)
    return kind, stream.read(size)


class RerunLiveSink:
    """Live rerun view of one run; use as ``on_tick`` of :func:`hoexp.run.execute_run`.

    Parameters
    ----------
    plan : hoexp.plan.Plan
        The run's plan (display kind and scale of `condition`).
    condition : str
        Condition id.
    subject, run_id, run_kind : str
        Shown in the recording's name and metadata panel.
    info : dict, optional
        The run's info dict (:meth:`hoexp.run.RunSpec.info`); fills the metadata panel fully.
    save : path-like, optional
        Write the live recording to this ``.rrd`` file.
    connect : str, optional
        Address of a running viewer (checked at construction).
    spawn : bool
        Spawn a viewer on 127.0.0.1:`port` and connect to it. Without `save`, `connect` and
        `spawn` the sink connects to :data:`hoexp.replay_cli.DEFAULT_CONNECT`.
    port : int
        Port of the spawned viewer.
    rate_hz : float
        How often the background thread hands the buffered samples on (default 5 per second).
    recording_id : str, optional
        Default: a new random id (a live view is a recording of its own).
    start_timeout_s : float
        How long to wait for the sender process to be ready.

    Raises
    ------
    HoexpError
        If no viewer listens at `connect`, one cannot be spawned, or the sender cannot start.
    """

    def __init__(
        self,
        plan,
        condition: str,
        *,
        subject: str = "",
        run_id: str = "",
        run_kind: str = "",
        info: dict | None = None,
        save=None,
        connect: str | None = None,
        spawn: bool = False,
        port: int | None = None,
        rate_hz: float = 5.0,
        recording_id: str | None = None,
        start_timeout_s: float = 60.0,
    ):
        from hoexp.errors import FaultError
        from hoexp.replay.viewer import DEFAULT_CONNECT, DEFAULT_PORT, check_viewer, spawn_viewer

        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period_s = 1.0 / rate_hz
        md = dict(info or {})
        md.setdefault("plan_name", plan.name)
        for key, value in (("subject", subject), ("condition", condition), ("run_id", run_id), ("run_kind", run_kind)):
            md[key] = value or md.get(key, "")
        md.setdefault("extra_json", json.dumps({"condition": plan.conditions[condition].model_dump()}))
        md["run_id"] = f"{md['run_id'] or 'run'} (live)"
        self.metadata = md
        if spawn and save is None and connect is None:
            connect = spawn_viewer(port or DEFAULT_PORT)
        elif save is None and connect is None:
            connect = DEFAULT_CONNECT
        if save is None:
            check_viewer(connect)
        self.recording_id = recording_id or str(uuid.uuid4())
        config = {
            "metadata": {k: v for k, v in md.items() if isinstance(v, (str, int, float, bool))},
            "display": plan.conditions[condition].display,
            "full_scale_deg": plan.display.full_scale_deg,
            "save": os.fspath(save) if save is not None else None,
            "connect": None if save else connect,
            "recording_id": self.recording_id,
        }
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - the sender's stderr, read on failure only
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "hoexp.replay.live"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env={**os.environ, "PYTHONPATH": _path()},
        )
        _write(self._proc.stdin, b"C", json.dumps(config).encode())
        ready, _, _ = select.select([self._proc.stdout], [], [], start_timeout_s)
        line = self._proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if line != "ready":
            self._proc.kill()
            self._proc.wait()
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace").strip().splitlines()[-2:]
            self._log.close()
            raise FaultError(f"the rerun live sender did not start ({line or 'no answer'}): " + " / ".join(tail))
        self._samples: collections.deque = collections.deque()
        self._events: collections.deque = collections.deque()
        self.queued = 0
        """Samples handed to the sender process so far."""
        self.sent = 0
        """Samples the sender process sent (known after :meth:`close`)."""
        self.errors = 0
        """Batches that could not be handed on or sent (their samples are dropped)."""
        self.last_error: BaseException | str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="rerun-live-sink", daemon=True)
        self._thread.start()

    @classmethod
    def for_spec(cls, spec, **kwargs) -> RerunLiveSink:
        """The live sink of a :class:`hoexp.run.RunSpec` (plan, condition and full metadata)."""
        return cls(spec.plan, spec.condition, info=spec.info(), **kwargs)

    def __call__(self, sample: TickSample) -> None:
        """Buffer one tick's sample (called from the tick: O(1), never blocks, never raises)."""
        self._samples.append(sample)

    def event(self, t: float, kind: str, *, level: str = "INFO", **details) -> None:
        """Buffer an event (shown in ``/run/events`` at run time `t`)."""
        self._events.append(dict(details, t=float(t), kind=kind, level=level))

    def _hand_on(self, kind: bytes, payload: bytes) -> bool:
        try:
            _write(self._proc.stdin, kind, payload)  # the pipe write releases the GIL
            return True
        except (OSError, ValueError) as err:
            self.errors += 1
            self.last_error = err
            return False

    def _drain(self) -> None:
        batch = []
        while self._samples:
            batch.append(self._samples.popleft())
        events = []
        while self._events:
            events.append(self._events.popleft())
        if batch and self._hand_on(b"S", np.array(batch, dtype=np.float64).tobytes()):
            self.queued += len(batch)
        if events:
            self._hand_on(b"E", json.dumps(events, default=str).encode())

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            self._drain()
        self._drain()

    def close(self, timeout_s: float = 30.0) -> None:
        """Hand on what is buffered, let the sender flush and exit (idempotent)."""
        if self._thread.is_alive():
            self._stop.set()
            self._thread.join(timeout_s)
        if self._proc.poll() is None:
            try:
                _write(self._proc.stdin, b"Q", b"")  # communicate() closes stdin
            except (OSError, ValueError):
                pass
            try:
                out, _ = self._proc.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                out, _ = self._proc.communicate()
            for line in out.decode(errors="replace").splitlines():
                if line.startswith("done "):
                    sent, errors, *message = line.split(" ", 3)[1:]
                    self.sent, self.errors = int(sent), self.errors + int(errors)
                    if message:
                        self.last_error = message[0]
        self._log.close()  # the sender's stderr (kept for a failed start only)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _path() -> str:
    """PYTHONPATH for the sender: this package's parent first, so it imports the same hoexp."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return os.pathsep.join([here, *filter(None, [os.environ.get("PYTHONPATH")])])


def _serve(inp, out) -> int:
    """The sender process: configuration, then batches of samples and events, then quit."""
    import rerun as rr

    from hoexp.replay import log as rp
    from hoexp.replay.blueprint import run_blueprint
    from hoexp.replay.viewer import attach_sink

    kind, payload = _read(inp)
    if kind != b"C":
        print("error no configuration", file=out, flush=True)
        return 2
    cfg = json.loads(payload)
    try:
        geom = rp.display_geometry(cfg["display"], cfg["full_scale_deg"])
        rec = rp.new_recording(cfg["recording_id"])
        attach_sink(rec, save=cfg["save"], connect=cfg["connect"], blueprint=run_blueprint(live=True))
        md = cfg["metadata"]
        rp.send_identity(rec, md, None)
        rec.log(
            "run/info",
            rr.TextDocument(rp.metadata_markdown(md, status="live"), media_type="text/markdown"),
            static=True,
        )
        plan_doc = f"# plan {md.get('plan_name', '')}\n\n```yaml\n{md.get('plan_yaml', '')}\n```\n"
        rec.log("run/plan", rr.TextDocument(plan_doc, media_type="text/markdown"), static=True)
        rp.send_signal_styles(rec)
        rp.send_display_static(rec, geom)
    except Exception as err:  # noqa: BLE001 - reported to the parent, which raises HoexpError
        print(f"error {type(err).__name__}: {err}", file=out, flush=True)
        return 1
    print("ready", file=out, flush=True)
    sent, errors, last = 0, 0, ""
    n_fields = len(TICK_FIELDS)
    while True:
        kind, payload = _read(inp)
        if kind in (None, b"Q"):
            break
        try:
            if kind == b"S":
                values = np.frombuffer(payload, dtype=np.float64).reshape(-1, n_fields)
                signals = {name: values[:, i] for i, name in enumerate(TICK_FIELDS)}
                signals["k"] = signals["k"].astype(np.int64)
                rp.send_signals(rec, signals)
                rp.send_display(rec, signals, geom)
                sent += len(values)
            elif kind == b"E":
                rp.send_events(rec, json.loads(payload))
        except Exception as err:  # noqa: BLE001 - count and go on; the run itself is elsewhere
            errors += 1
            last = f"{type(err).__name__}: {err}"
    try:
        rec.flush(timeout_sec=20.0)
    except Exception as err:  # noqa: BLE001
        errors += 1
        last = f"{type(err).__name__}: {err}"
    rec.disconnect()
    print(f"done {sent} {errors} {last}".rstrip(), file=out, flush=True)
    return 0


def live_factory(target: str | None):
    """``--rerun`` target -> a per-run factory of live rerun sinks (None: no live view).

    ``spawn`` starts a viewer on 127.0.0.1; an address (``rerun+http://...``) connects to one;
    anything else is a folder to save one ``<run-id>.rrd`` per run into.
    """
    if not target:
        return None

    def make(spec):
        if target == "spawn":
            return RerunLiveSink.for_spec(spec, spawn=True)
        if target.startswith(("rerun", "http")):
            return RerunLiveSink.for_spec(spec, connect=target)
        folder = Path(target)
        folder.mkdir(parents=True, exist_ok=True)
        return RerunLiveSink.for_spec(
            spec, save=folder / f"{spec.plan.name}_{spec.subject}_{spec.condition}_{spec.run_id}.rrd"
        )

    return make


if __name__ == "__main__":  # the sender process started by RerunLiveSink
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C at the console: the parent closes us cleanly
    sys.exit(_serve(sys.stdin.buffer, sys.stdout))
