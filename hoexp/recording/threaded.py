"""Writing off the tick: a :class:`RunWriter` fed through a queue by a writer thread.

The real-time loop hands each sample to :meth:`ThreadedWriter.write_tick`, which only
appends to a queue; a thread encodes and writes in order (ticks and events alike), so MCAP
encoding, compression and flushing never run on the 100 Hz tick.
"""

from __future__ import annotations

import queue
import threading

from hoexp.recording.writer import RunWriter

_CLOSE = object()


class ThreadedWriter:
    """Same ``write_tick`` / ``write_event`` / ``close`` as RunWriter, done on a thread."""

    def __init__(self, writer: RunWriter):
        self.writer = writer
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while True:
            item = self._q.get()
            if item is _CLOSE:
                return
            method, args, kwargs = item
            try:
                getattr(self.writer, method)(*args, **kwargs)
            except BaseException as exc:  # keep draining; the error is raised at close
                self.error = self.error or exc

    def write_tick(self, sample) -> None:
        """Queue a tick; raise on the caller's thread once the writer has failed (disk full)."""
        if self.writer.failure is not None:
            raise self.writer.failure
        self._q.put(("write_tick", (sample,), {}))

    def write_frame(self, frame) -> None:
        """Queue a display frame report (from any thread: the queue is thread-safe)."""
        self._q.put(("write_frame", (frame,), {}))

    def write_event(self, t_s: float, kind: str, **kwargs) -> None:
        self._q.put(("write_event", (t_s, kind), kwargs))

    @property
    def failure(self):
        return self.writer.failure

    @property
    def salvage(self) -> str:
        return self.writer.salvage

    def close(self) -> None:
        """Write everything queued, then close the file (sealing it after a disk failure).

        Re-raises an error of the writer thread other than the disk failure (which the tick
        thread has already seen, as :meth:`write_tick` raised it)."""
        self._q.put(_CLOSE)
        self._thread.join()
        self.writer.close()
        if self.error is not None and self.error is not self.writer.failure:
            raise self.error
