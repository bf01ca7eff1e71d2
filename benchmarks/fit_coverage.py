"""Coverage of ``hoexp fit``'s 95 % bounds on a five-subject session of the paper plan.

Usage::

    .venv/bin/python benchmarks/fit_coverage.py [--conditions C0,C1,C2,C3,P0] [--measurement-runs 1]
        [--spread 0.15] [--workers 2] [--out DIR]

Records a session per subject of the paper plan with ``simulated_pilot.subject_spread``
(``hoexp session``, two at a time; no training runs), fits them with ``hoexp fit`` and prints,
per parameter, how often each subject's own truth lies inside its bounds, the mean relative
bias and the spread of z = (estimate - truth) / sigma. The test
``tests/integration/test_fit_five_subjects.py`` is this on C1-C3 with one run each; the whole
plan (five conditions, 25 runs) took 129 s to record and 72 s to fit on 2 busy cores
(0.885 of 165 truths inside the bounds; docs/fit.md).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--conditions", default="C0,C1,C2,C3,P0", help="conditions of the paper plan (default: all five)")
    p.add_argument("--measurement-runs", type=int, default=1, help="measurement runs per condition (default 1)")
    p.add_argument("--spread", type=float, default=0.15, help="simulated_pilot.subject_spread (default 0.15)")
    p.add_argument("--workers", type=int, default=2, help="fit and record processes (default 2)")
    p.add_argument("--out", default=None, help="working folder (default: a temporary one)")
    args = p.parse_args()

    from hoexp.cli import main as hoexp_main
    from tests.integration.test_fit_five_subjects import (
        SUBJECTS,
        coverage_table,
        five_subject_plan,
        print_table,
        record,
    )

    root = Path(args.out or tempfile.mkdtemp(prefix="fit_coverage_"))
    root.mkdir(parents=True, exist_ok=True)
    conditions = tuple(c.strip() for c in args.conditions.split(",") if c.strip())
    plan = five_subject_plan(root / "paper_spread.yaml", conditions, args.measurement_runs, args.spread)
    t0 = time.perf_counter()
    record(plan, root / "rec", SUBJECTS, parallel=args.workers)
    t1 = time.perf_counter()
    argv = ["fit", str(root / "rec"), "--out", str(root / "fit"), "--workers", str(args.workers), "--no-progress"]
    hoexp_main(argv)
    t2 = time.perf_counter()
    with open(root / "fit" / "fits.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    print(f"\nrecorded in {t1 - t0:.0f} s, fitted in {t2 - t1:.0f} s; {root}")
    for label, subset in (
        ("runs", [r for r in rows if r["run"] != "average"]),
        ("averages", [r for r in rows if r["run"] == "average"]),
    ):
        if subset:
            print(f"\n{len(subset)} {label}, conditions {', '.join(conditions)}, spread {args.spread}")
            print_table(coverage_table(subset))


if __name__ == "__main__":
    main()
