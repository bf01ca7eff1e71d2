"""The pure parts of ``benchmarks/run.py``: results, the table, ``results.md`` and the verdict.

``results.md`` holds one section per recorded run, newest last::

    ## 2026-12-18 — before issue 24

    - machine: <CPU model>, 2 cores, Linux 6.1.0, Python 3.11.2
    - run: commit 1992c12, pinned to CPU 1 (real time unpinned), full, 95 s

    | benchmark | value | unit | reference | ratio |
    | --- | ---: | --- | ---: | ---: |
    | tick | 27.9 | us/tick | 121 | 4.34 |

A run's ratio is compared with the newest section recorded on the same machine (the CPU and core count
of its ``machine:`` note, :func:`machine_key`) that has the same benchmark; it regresses when it lies
more than :data:`TOLERANCE` below that recorded ratio. A ratio is not machine-independent (the
references are plain numpy/Python loops, ours compiled SIMD kernels: on a CPU with half the vector
width the identification's ratio halves), so a section from another CPU is never a verdict.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "TOLERANCE",
    "Result",
    "Section",
    "machine",
    "machine_key",
    "parse_results",
    "format_section",
    "append_section",
    "newest_ratio",
    "is_regression",
    "regressions",
    "table",
]

TOLERANCE = 0.30
"""A ratio more than this fraction below the recorded one is a regression."""

HEADER = """# Benchmark results

Written by `benchmarks/run.py --record` (see `benchmarks/README.md`), one section per recorded run,
newest last. *value* is our figure, *reference* the same work done by a fixed, plain implementation
(`benchmarks/references.py`) measured in the same run, *ratio* = reference time / our time (higher is
better). `benchmarks/run.py` compares every ratio with the newest section recorded on the same machine
(CPU and cores) that has the benchmark and exits 1 when one falls more than 30 % below it.
"""

COLUMNS = ("benchmark", "value", "unit", "reference", "ratio")


@dataclass(frozen=True)
class Result:
    """One benchmark's figures.

    Attributes
    ----------
    name : str
        Benchmark name (a row of the table).
    value : float
        Our figure, in `unit`.
    unit : str
        Unit of `value` and `reference`, e.g. ``"us/tick"``, ``"s/dataset"``, ``"x real time"``.
    reference : float
        The reference implementation's figure for the same work, in `unit`.
    ratio : float
        Reference time / our time (higher is better).
    note : str
        What was measured (printed, not recorded).
    """

    name: str
    value: float
    unit: str
    reference: float
    ratio: float
    note: str = ""


@dataclass
class Section:
    """One recorded run of ``results.md``: its title (date and label), its notes and rows."""

    title: str
    notes: list[str] = field(default_factory=list)
    rows: dict[str, dict[str, str]] = field(default_factory=dict)
    """benchmark name -> the row's cells by column name."""

    @property
    def machine(self) -> str:
        """:func:`machine_key` of the section's ``machine:`` note ("" without one)."""
        for note in self.notes:
            if note.startswith("machine:"):
                return machine_key(note.split(":", 1)[1])
        return ""


def _cpu() -> str:
    """``<model name> (family F, model M, <widest SIMD>)`` from /proc/cpuinfo, else the platform's name.

    The model name alone does not tell CPUs apart ("AMD EPYC" is what a VM shows for Zen 1 and Zen 3,
    whose vector units differ by 2x); family and model do.
    """
    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, sep, value = line.partition(":")
            if not sep:
                if info:
                    break  # the first processor is enough
                continue
            info.setdefault(key.strip().lower(), value.strip())
    except OSError:
        pass
    name = info.get("model name") or platform.processor() or platform.machine()
    if "cpu family" not in info:
        return name
    flags = set(info.get("flags", "").split())
    simd = next((label for flag, label in _SIMD if flag in flags), "no AVX")
    return f"{name} (family {info['cpu family']}, model {info.get('model', '?')}, {simd})"


_SIMD = (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"))


def machine() -> str:
    """``<CPU>, <n> cores, <OS release>, Python <version>`` of this machine (CPU as :func:`_cpu`)."""
    return (
        f"{_cpu()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def machine_key(text: str) -> str:
    """The part of a :func:`machine` text that decides the speed of the same code: CPU and cores."""
    text = text.strip()
    head, sep, _ = text.partition(" cores")
    return head + sep if sep else text


def _num(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def parse_results(text: str) -> list[Section]:
    """The sections of a ``results.md`` text, oldest first.

    Raises
    ------
    ValueError
        If a table row has a ratio that is not a number or the wrong number of cells.
    """
    sections: list[Section] = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.startswith("## "):
            sections.append(Section(line[3:].strip()))
        elif not sections:
            continue
        elif line.startswith("|"):
            cells = _cells(line)
            if cells[0] == COLUMNS[0] or set(cells[0]) <= set("-: "):
                continue
            if len(cells) != len(COLUMNS):
                raise ValueError(f"results.md line {n}: {len(cells)} cells, expected {len(COLUMNS)}")
            row = dict(zip(COLUMNS, cells))
            try:
                float(row["ratio"])
            except ValueError:
                raise ValueError(f"results.md line {n}: ratio {row['ratio']!r} is not a number") from None
            sections[-1].rows[row["benchmark"]] = row
        elif line.startswith("- "):
            sections[-1].notes.append(line[2:].strip())
    return sections


def format_section(results: list[Result], label: str, notes: list[str], date: _dt.date | None = None) -> str:
    """A ``results.md`` section for `results`, titled ``<date> — <label>``."""
    date = date or _dt.date.today()
    title = f"{date.isoformat()} — {label}" if label else date.isoformat()
    lines = [f"## {title}", ""] + [f"- {n}" for n in notes] + [""]
    lines += ["| " + " | ".join(COLUMNS) + " |", "| --- | ---: | --- | ---: | ---: |"]
    lines += [f"| {r.name} | {_num(r.value)} | {r.unit} | {_num(r.reference)} | {_num(r.ratio)} |" for r in results]
    return "\n".join(lines) + "\n"


def append_section(path: Path, section: str) -> None:
    """Append `section` to the results file at `path` (created with its header if missing)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8") if path.exists() else HEADER
    path.write_text(text.rstrip("\n") + "\n\n" + section, encoding="utf-8")


def newest_ratio(sections: list[Section], name: str, machine: str | None = None) -> tuple[float, str] | None:
    """``(ratio, section title)`` of the newest section that recorded `name`, or None.

    With `machine` (a :func:`machine` or :func:`machine_key` text), only sections recorded on that
    machine count.
    """
    key = None if machine is None else machine_key(machine)
    for sec in reversed(sections):
        if name in sec.rows and (key is None or sec.machine == key):
            return float(sec.rows[name]["ratio"]), sec.title
    return None


def is_regression(ratio: float, recorded: float, tolerance: float = TOLERANCE) -> bool:
    """True if `ratio` lies more than `tolerance` (a fraction) below `recorded`."""
    return ratio < recorded * (1.0 - tolerance) * (1.0 - 1e-9)


def regressions(
    results: list[Result], sections: list[Section], tolerance: float = TOLERANCE, machine: str | None = None
) -> list[str]:
    """One ``REGRESSION: ...`` line per result whose ratio fell more than `tolerance` below the record.

    `machine` as in :func:`newest_ratio` (run.py passes this machine's).
    """
    out = []
    for r in results:
        rec = newest_ratio(sections, r.name, machine)
        if rec is not None and is_regression(r.ratio, rec[0], tolerance):
            below = (1.0 - r.ratio / rec[0]) * 100.0
            out.append(
                f"REGRESSION: {r.name} ratio {_num(r.ratio)} is {below:.0f} % below the recorded {_num(rec[0])} "
                f"({rec[1]})"
            )
    return out


def table(results: list[Result], sections: list[Section], machine: str | None = None) -> str:
    """The printed table: our value, the reference, the ratio and its change against the record.

    `machine` as in :func:`newest_ratio`.
    """
    head = ("benchmark", "value", "unit", "reference", "ratio", "recorded", "change", "what")
    rows = []
    for r in results:
        rec = newest_ratio(sections, r.name, machine)
        change = f"{(r.ratio / rec[0] - 1) * 100:+.0f} %" if rec and rec[0] else ""
        rows.append(
            (
                r.name,
                _num(r.value),
                r.unit,
                _num(r.reference),
                _num(r.ratio),
                _num(rec[0]) if rec else "-",
                change,
                r.note,
            )
        )
    widths = [max(len(str(x[i])) for x in [head, *rows]) for i in range(len(head) - 1)]
    right = {1, 3, 4, 5, 6}

    def fmt(x):
        cells = [str(c).rjust(w) if i in right else str(c).ljust(w) for i, (c, w) in enumerate(zip(x, widths))]
        return "  ".join(cells + [str(x[-1])]).rstrip()

    return "\n".join([fmt(head), fmt(["-" * w for w in widths] + [""])] + [fmt(x) for x in rows])
