"""Which foreign tables to read and how: the files, their groups, the ``hoexp analyze`` options.

:func:`find_tables` lists the tables under a folder, :func:`group_names` gives a file its
subject, condition and run, and :class:`TableSpec` holds the options (columns, rate, window,
forcing, group names, sniffing). :mod:`hoexp.exchange.foreign` reads a file with them
(:func:`~hoexp.exchange.foreign.load_run`) and re-exports these names.

See ``docs/foreign-data.md`` for the options and the grouping rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from hoexp.errors import UsageError
from hoexp.exchange.forcing_window import Forcing
from hoexp.exchange.tables import TABLE_SUFFIXES

__all__ = ["TableSpec", "find_tables", "group_names"]

# ------------------------------------------------------------------------------------------
# folders and groups


def find_tables(folder) -> list[Path]:
    """The tables under `folder` (recursive, sorted), without exports of recordings: a table
    ``X.csv`` beside a recording ``X.mcap`` is that recording's export and is left out."""
    folder = Path(folder)
    out = []
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.suffix.lower() in TABLE_SUFFIXES and not p.with_suffix(".mcap").exists():
            out.append(p)
    return out


def group_names(path, root=None, spec: TableSpec | None = None) -> tuple[str, str, str]:
    """``(subject, condition, run_id)`` of a foreign file.

    ``run_id`` is the file stem. ``--subject`` / ``--condition`` (``spec``) win; otherwise the
    folders between `root` (the folder given on the command line) and the file,
    ``root/[.../]<subject>/<condition>/<run>.csv``:

    * two or more folders below `root`: the last two are subject and condition;
    * one folder: it is the condition, `root`'s own name the subject;
    * none (the file lies in `root`, or was given by itself): subject and condition are the file
      stem, so every file is its own group.

    The runs of one (subject, condition) are averaged for the run-averaged results (Figs. 6, 8).
    """
    path = Path(path)
    stem = path.stem
    parts: tuple[str, ...] = ()
    if root is not None:
        try:
            parts = path.resolve().parent.relative_to(Path(root).resolve()).parts
        except ValueError:
            parts = ()
    if len(parts) >= 2:
        subject, condition = parts[-2], parts[-1]
    elif len(parts) == 1:
        subject, condition = Path(root).resolve().name or stem, parts[0]
    else:
        subject, condition = stem, stem
    if spec is not None:
        subject = spec.subject if spec.subject is not None else subject
        condition = spec.condition if spec.condition is not None else condition
    return subject, condition, stem


# ------------------------------------------------------------------------------------------
# options


@dataclass(frozen=True)
class TableSpec:
    """How to read foreign tables: the ``hoexp analyze`` options.

    Attributes
    ----------
    u, e : str
        Column names of the control output and the error (default ``u``, ``e``).
    x : str or None
        Column of the controlled-element output; None: the column ``x`` if the file has one,
        else the run has no x (identified with the error input only).
    time : str or None
        Time column (seconds); None with ``fs_hz`` None: a column named ``time``, ``t`` or
        ``time_s`` (case-insensitive) if there is one.
    fs_hz : float or None
        Sample rate, Hz (instead of a time column).
    window_s, start_s : float or None
        The measurement window: ``window_s`` seconds from ``start_s`` (in the file's time base:
        the time column, or ``k / fs_hz``). See :func:`~hoexp.exchange.foreign.load_run` for the defaults.
    forcing : Forcing or None
        Forcing frequencies for the FC estimates (Fig. 7's points); None: no FC estimates.
    subject, condition : str or None
        Group names for every file (default: from the folders, :func:`group_names`).
    sniff : bool
        Read files of any name as tables, the format from their content.
    """

    u: str = "u"
    e: str = "e"
    x: str | None = None
    time: str | None = None
    fs_hz: float | None = None
    window_s: float | None = None
    start_s: float | None = None
    forcing: Forcing | None = None
    subject: str | None = None
    condition: str | None = None
    sniff: bool = False

    def __post_init__(self):
        if self.fs_hz is not None and self.time is not None:
            raise UsageError("give either a sample rate (--fs) or a time column (--time), not both")
        if self.fs_hz is not None and not (math.isfinite(self.fs_hz) and self.fs_hz > 0):
            raise UsageError(f"--fs {self.fs_hz!r}: the sample rate must be a positive number of Hz")
        for name in ("window_s", "start_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and (v > 0 if name == "window_s" else True)):
                raise UsageError(
                    f"--{name.replace('_', '-')} {v!r}: give a {'positive ' * (name == 'window_s')}number of seconds"
                )
