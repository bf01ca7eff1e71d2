"""Run every benchmark briefly and print one table, each figure with a ratio against a reference.

    .venv/bin/python benchmarks/run.py [--quick] [--only NAME ...] [--record [--label TEXT]] [--json OUT]

Benchmarks (``benchmarks/suite.py``): session speed, us per tick without and with recording,
identification per dataset, fit per run, Monte Carlo per realization, real-time p99 lateness. Each
is measured with a fixed, plain reference of the same work in the same run (``references.py``);
ratio = reference time / our time, so a slower or busier machine moves both. The run compares each
ratio with the newest one recorded on this machine (same CPU and cores) in ``benchmarks/results.md``
and prints ``REGRESSION: ...`` and exits 1 when one is more than 30 % below it; on a machine with no
recorded run it says so and gives no verdict (ratios differ between CPUs: record one first). ``--record`` appends this run
to results.md (after the comparison). The process pins itself to one CPU (``--cpu``, default 1)
for all but the real-time benchmark, which runs unpinned as in the lab.

Exit status: 0 fine, 1 a regression, 2 a benchmark failed (and no regression) or bad usage (one line each; skipped
benchmarks, e.g. for a missing extra, are reported and do not fail the run).
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from dataclasses import asdict  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.append(str(HERE.parent))  # an installed or PYTHONPATH hoexp comes first

import harness  # noqa: E402

RESULTS = HERE / "results.md"


def parse_args(argv, benchmarks):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, shorter references (noisier)")
    ap.add_argument("--only", nargs="+", metavar="NAME", choices=list(benchmarks), help="run only these benchmarks")
    ap.add_argument("--record", action="store_true", help="append this run to results.md")
    ap.add_argument("--label", default="", metavar="TEXT", help="label of the recorded section (e.g. a release)")
    ap.add_argument("--json", metavar="OUT", help="also write the results as JSON to OUT")
    ap.add_argument(
        "--results", default=str(RESULTS), metavar="FILE", help="results file (default benchmarks/results.md)"
    )
    ap.add_argument("--cpu", default="1", metavar="N", help="CPU to pin to, or 'none' (default 1)")
    ap.add_argument("--wall", action="store_true", help="time with the wall clock instead of CPU time")
    ap.add_argument("--traceback", action="store_true", help="print the traceback of a failed benchmark")
    return ap.parse_args(argv)


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(["git", "-C", str(HERE), "status", "--porcelain"], capture_output=True, text=True)
        return out.stdout.strip() + ("+changes" if dirty.stdout.strip() else "") if out.returncode == 0 else "?"
    except (OSError, subprocess.SubprocessError):
        return "?"


def _pin(cpu: str):
    """Pin this process to `cpu`; return (the previous CPU set or None, a note)."""
    if cpu == "none" or not hasattr(os, "sched_setaffinity"):
        return None, "not pinned"
    try:
        previous = os.sched_getaffinity(0)
        if int(cpu) not in previous:
            return None, f"not pinned (CPU {cpu} not available)"
        os.sched_setaffinity(0, {int(cpu)})
        return previous, f"pinned to CPU {cpu} (real time unpinned)"
    except (ValueError, OSError) as err:
        raise SystemExit(f"run.py: error: --cpu {cpu}: {err}") from None


def main(argv=None) -> int:
    try:
        import suite
    except ModuleNotFoundError as err:  # a core dependency missing: the venv is not the project's
        print(f"run.py: error: {err} (install as README.md says)", file=sys.stderr)
        return 2
    args = parse_args(argv, suite.BENCHMARKS)
    try:
        sections = (
            harness.parse_results(Path(args.results).read_text(encoding="utf-8")) if Path(args.results).exists() else []
        )
    except (ValueError, OSError) as err:
        print(f"run.py: error: {args.results}: {err}", file=sys.stderr)
        return 2

    names = args.only or list(suite.BENCHMARKS)
    previous, pin_note = _pin(args.cpu)
    ctx = suite.Context(quick=args.quick, timer=time.perf_counter if args.wall else time.process_time)
    results, failed, skipped = [], [], []
    t_start = time.perf_counter()
    mode = f"{'quick' if args.quick else 'full'}, {'wall' if args.wall else 'CPU'} time"
    print(f"machine: {harness.machine()}; {pin_note}; {mode}", flush=True)
    for name in names:
        if name not in suite.PINNED and previous is not None:
            os.sched_setaffinity(0, previous)
            previous = None
        t0 = time.perf_counter()
        try:
            r = suite.BENCHMARKS[name](ctx)
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        except ModuleNotFoundError as err:
            skipped.append(name)
            print(f"  {name}: skipped ({suite.needs_extra(err)})", flush=True)
            continue
        except Exception as err:  # one line per failed benchmark; the others still run
            failed.append(name)
            print(f"ERROR: {name}: {type(err).__name__}: {err}", file=sys.stderr, flush=True)
            if args.traceback:
                traceback.print_exc()
            continue
        results.append(r)
        print(
            f"  {name}: {r.value:.4g} {r.unit}, reference {r.reference:.4g}, ratio {r.ratio:.3g} "
            f"({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    wall = time.perf_counter() - t_start
    print()
    here = harness.machine()
    print(harness.table(results, sections, here) if results else "no results")
    bad = harness.regressions(results, sections, machine=here)
    print()
    recorded_here = any(s.machine == harness.machine_key(here) for s in sections)
    if results and not recorded_here:
        others = sorted({s.machine or "unknown" for s in sections})
        print(
            f"no run recorded on this machine ({harness.machine_key(here)}) in {args.results}: no verdict; "
            f"record one with --record (recorded machines: {'; '.join(others) or 'none'})"
        )
    for line in bad:
        print(line)
    if bad:
        print(f"run.py: {len(bad)} regression(s) against {args.results}", file=sys.stderr)
    elif results and recorded_here:
        print(
            f"no regression{' among the figures measured' if failed else ''}: every ratio within {harness.TOLERANCE:.0%} of the newest one recorded on this machine ({wall:.0f} s)"
        )
    if failed:  # last, so that a failure is not read as "no regression"
        print(f"run.py: FAILED: {', '.join(failed)} (no figure; --traceback shows why)", file=sys.stderr)
    notes = [
        f"machine: {harness.machine()}",
        f"run: commit {_commit()}, {pin_note}, {mode}, {wall:.0f} s"
        + (f"; skipped {', '.join(skipped)}" if skipped else "")
        + (f"; failed {', '.join(failed)}" if failed else ""),
    ]
    if args.json:
        doc = dict(notes=notes, results=[asdict(r) for r in results], regressions=bad, skipped=skipped, failed=failed)
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    if args.record and results:
        harness.append_section(Path(args.results), harness.format_section(results, args.label, notes))
        print(f"recorded in {args.results}")
    return 1 if bad else 2 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
