"""The speed goals that used to be timed assertions in the test suite, judged here (issue 25).

The tests measure these durations and hand them to ``tests/support.py``'s ``record_timing``, which
asserts nothing (a loaded 2-core CI machine misses them now and then). This script runs those tests
(every test file that calls ``record_timing``, or the ones named) with ``HOEXP_TIMINGS`` set, and
judges each figure against the limit written next to its measurement: tick lateness through the
platform process (< 10 ms), ``write_tick`` (< 50 us per tick), reading 9000 ticks (< 1 s), the
display's median frame interval (< 25 ms) and worst lag (< 1 s), the live summary after a run closes
(< 15 s), the stop after a full disk (< 5 s), the refusals without a platform or router (< 30 s), a
session with the platform process (< 90 s), a plan of 1e5 sines refused (< 60 s).

Usage (pinned to one core, on a machine as quiet as can be had)::

    taskset -c 1 .venv/bin/python benchmarks/suite_timings.py [--repeat N] [TEST_FILE_OR_ID ...]

Prints one line per figure (min and median over the repeats, in ms, and the limit) and exits 1 when
the median of a figure is over its limit, 2 when a test failed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed_test_files() -> list[str]:
    """The test files that record a speed figure."""
    return sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "tests").rglob("test_*.py")
        if "record_timing(" in p.read_text(encoding="utf-8")
    )


def run(targets: list[str], repeat: int) -> tuple[dict[tuple[str, str], list[float]], dict, int]:
    """Run `targets` `repeat` times; return {(test, name): [seconds]}, {(test, name): limit_s}, worst exit."""
    values: dict[tuple[str, str], list[float]] = defaultdict(list)
    limits: dict[tuple[str, str], float] = {}
    worst = 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "timings.jsonl"
            env = {**os.environ, "HOEXP_TIMINGS": str(out)}
            cmd = [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *targets]
            worst = max(worst, subprocess.run(cmd, cwd=ROOT, env=env).returncode)
            for line in out.read_text(encoding="utf-8").splitlines() if out.exists() else []:
                rec = json.loads(line)
                values[rec["test"], rec["name"]].append(rec["value_s"])
                limits[rec["test"], rec["name"]] = rec["limit_s"]
    return values, limits, worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*", help="test files or ids (default: every file that records a figure)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of the tests (default 3)")
    args = parser.parse_args(argv)
    values, limits, worst = run(args.targets or timed_test_files(), args.repeat)
    over = 0
    print(f"{'figure':<44} {'min ms':>10} {'median ms':>10} {'limit ms':>10}  test")
    for (test, name), vals in sorted(values.items()):
        med, limit = statistics.median(vals), limits[test, name]
        flag = "  OVER" if med > limit else ""
        over += med > limit
        print(f"{name:<44} {min(vals) * 1e3:>10.3f} {med * 1e3:>10.3f} {limit * 1e3:>10.3f}  {test}{flag}")
    if worst not in (0, 5):
        print(f"a test run failed (pytest exit {worst}): the figures above are incomplete")
        return 2
    print(f"{over} of {len(values)} figures over their limit")
    return 1 if over else 0


if __name__ == "__main__":
    raise SystemExit(main())
