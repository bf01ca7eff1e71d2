"""Run recordings: one MCAP file per run, readable by any MCAP tool (rerun, Foxglove).

* :class:`RunWriter` writes a run crash-safely (flushes a chunk every ``flush_interval_s`` of
  run time).
* :func:`read_run` / :func:`iter_runs` read runs into numpy arrays, including files of killed
  writers (``Run.recovered``).
* :func:`read_status` reads only what a run's status needs (complete? interrupted? its
  ``run_end``), as :func:`read_run` would give it, without decoding a tick.
* :func:`recover` rebuilds a valid, indexed file from a killed writer's file.

See ``docs/recording.md`` for the file layout, channels, schemas and units.
"""

from hoexp.recording.reader import Run, expand_paths, iter_runs, read_run
from hoexp.recording.recover import RecoveryReport, recover
from hoexp.recording.status import RunStatus, read_status
from hoexp.recording.writer import RunWriter

__all__ = [
    "RecoveryReport",
    "Run",
    "RunStatus",
    "RunWriter",
    "expand_paths",
    "iter_runs",
    "read_run",
    "read_status",
    "recover",
]
