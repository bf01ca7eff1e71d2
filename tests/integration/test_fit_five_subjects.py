"""``hoexp fit`` on a five-subject session of the paper plan with a subject spread (issue 22).

Five simulated subjects (``subject_spread: 0.15``: each flies its own drawn parameters, recorded
in its files) record the paper plan's motion conditions C1-C3 (all seven parameters), one
measurement run each and no training, through the real CLI (``hoexp session``, two at a time);
``hoexp fit`` fits the 15 runs and every subject's truth is checked against its own bounds.
The full plan (five conditions) is ``benchmarks/fit_coverage.py``.

What is asserted, and why these bands:

* Pooled coverage of the truth (105 checks) in [0.75, 0.99]. The nominal rate is 0.95; output
  error in a closed loop is biased by the remnant reaching e and x, which costs coverage
  (docs/fit.md: 0.88 over 165 checks of the whole paper plan, 0.90 over 30 C3 realisations;
  K_px and tau_x 0.70-0.75 in the motion conditions). Over 105 checks at p = 0.87 the binomial
  standard deviation is 0.033, so 0.75 is more than three standard deviations below what the
  method gives; a coverage above 0.99 would mean bounds far wider than the estimates' spread.
* Per parameter, the spread of z = (estimate - truth) / sigma over the 15 fits (its standard
  deviation about its own mean, so the bias is left out) within [0.5, 1.7]: the bounds match the
  scatter (measured sigma / SD 0.88-1.27, docs/fit.md), and the standard deviation of 15 values
  scatters by about +-36 % (95 %).
* Per parameter, the mean relative bias within 15 % (measured: at most 11 %, K_px in C1).

Measured here (20 Dec 2026): pooled 0.857 of 105; SD of z 0.84-1.49; bias at most 7.5 % (K_px).
About 1 min 45 s on two busy cores (the five conditions of the full plan take 3 min 26 s).
"""

import csv
import subprocess
import sys

import numpy as np
import pytest
import yaml

from hoexp.analysis.opfit import PARAMETER_KEYS
from hoexp.cli import main
from tests.conftest import PLANS

CONDITIONS = ("C1", "C2", "C3")
SUBJECTS = ("1", "2", "3", "4", "5")

pytestmark = pytest.mark.slow


def five_subject_plan(path, conditions=CONDITIONS, measurement_runs=1, spread=0.15):
    """The paper plan with a subject spread, only `conditions`, no training."""
    data = yaml.safe_load((PLANS / "roggenkamper2016_yaw.yaml").read_text())
    data["name"] = "paper_spread"
    data["conditions"] = {c: data["conditions"][c] for c in conditions}
    data["simulated_pilot"]["parameters"] = {c: data["simulated_pilot"]["parameters"][c] for c in conditions}
    data["simulated_pilot"]["subject_spread"] = spread
    data["design"].pop("latin_square")  # a Williams design over the remaining conditions
    data["training"] = dict(
        min_runs=0, max_runs=0, consistency_runs=1, max_relative_spread=0.5, measurement_runs=measurement_runs
    )
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def record(plan, recordings, subjects=SUBJECTS, parallel=2):
    """``hoexp session PLAN --subject S`` for every subject, `parallel` processes at a time."""
    cmd = [sys.executable, "-m", "hoexp", "session", str(plan), "--recordings", str(recordings), "--no-announce"]
    pending = list(subjects)
    running = []
    while pending or running:
        while pending and len(running) < parallel:
            s = pending.pop(0)
            running.append(
                (s, subprocess.Popen([*cmd, "--subject", s], stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
            )
        s, proc = running.pop(0)
        out, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"subject {s}: {out.decode()[-2000:]}"


def coverage_table(rows):
    """Per parameter: n, truth inside the bounds, mean relative bias, SD of z about its mean."""
    table = {}
    for k in PARAMETER_KEYS:
        have = [r for r in rows if r.get(k) and r.get(f"true_{k}")]
        if len(have) < 2:
            continue
        est, lo, hi, sd, true = (
            np.array([float(r[f]) for r in have]) for f in (k, f"{k}_lo", f"{k}_hi", f"{k}_sd", f"true_{k}")
        )
        z = (est - true) / sd
        table[k] = dict(
            n=len(have),
            inside=float(np.mean((lo <= true) & (true <= hi))),
            bias=float(np.mean(est / true - 1)),
            z_mean=float(z.mean()),
            z_sd=float(z.std(ddof=1)),
            n_inside=int(np.sum((lo <= true) & (true <= hi))),
        )
    return table


def print_table(table):
    print(f"  {'parameter':15s} {'n':>3s} {'inside':>7s} {'bias':>7s} {'mean z':>7s} {'SD z':>6s}")
    for k, t in table.items():
        print(f"  {k:15s} {t['n']:3d} {t['inside']:7.2f} {100 * t['bias']:+6.1f}% {t['z_mean']:+7.2f} {t['z_sd']:6.2f}")
    n = sum(t["n"] for t in table.values())
    pooled = sum(t["n_inside"] for t in table.values()) / n
    print(f"  pooled: truth inside the 95 % bounds in {pooled:.3f} of {n}")
    return pooled


def test_five_subjects_recovered_within_their_bounds(tmp_path):
    plan = five_subject_plan(tmp_path / "paper_spread.yaml")
    record(plan, tmp_path / "rec")
    out = tmp_path / "fit"
    assert main(["fit", str(tmp_path / "rec"), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    with open(out / "fits.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted((r["subject"], r["condition"]) for r in rows) == [(s, c) for s in SUBJECTS for c in CONDITIONS]
    # the subjects differ: five different truths per parameter and condition
    for c in CONDITIONS:
        assert len({r["true_k_pe"] for r in rows if r["condition"] == c}) == 5
    print(f"\n{len(rows)} fits, five subjects x {', '.join(CONDITIONS)}, subject spread 0.15")
    table = coverage_table(rows)
    pooled = print_table(table)
    assert 0.75 <= pooled <= 0.99
    for k, t in table.items():
        assert t["n"] == len(rows), k
        assert 0.5 <= t["z_sd"] <= 1.7, (k, t)
        assert abs(t["bias"]) < 0.15, (k, t)
