"""``hoexp fit`` on tables of another setup: an independent closed loop, saved at 120 Hz (issue 22).

The loop here shares no code with hoexp's simulation: the paper's operator model (Eqs. 12-15)
and the controlled element Kc/s^2 are discretised with ``scipy.signal.cont2discrete`` at
1.2 kHz (first-order hold for the operator's blocks and the washout, zero-order hold for the
controlled element, whose input is held), the delays are whole 1.2 kHz samples, the remnant is
white noise through Eq. 15's filter, and the forcing functions are Table 2's sums of sines read
from the paper plan's YAML (the disturbance as its effect on x). The loop is compensatory,
e = f_t - x, and the operator perceives x_p = x ("direct") or the washout
K_mf s / (s + omega_mf) of x. K_n is set by superposition so that var(n) / var(u) = F_n over the
window. Every 10th sample of e, u and x is written as a CSV table at 120 Hz, the operator's
parameters are the truth, and the CLI fits the tables with ``--fs 120 --x-response ...``.

The check: the truth inside the reported 95 % bounds. Output error in a closed loop is biased
by the remnant reaching e and x (docs/fit.md: about 88-90 % of the truths inside the bounds in
hoexp's own loop, K_px and tau_x least often), so the pooled coverage is asserted against a
band, and every single miss must stay within 3 sigma.
"""

import csv
import math

import numpy as np
import pytest
import yaml
from scipy import signal

from hoexp.cli import main
from tests.conftest import PLANS

FS_SIM, FS = 1200.0, 120.0
RUN_IN_S, WINDOW_S, FADE_S = 8.0, 81.92, 2.0
KC = 10.0
F_N = 0.15
REMNANT = dict(omega_n=12.7, zeta_n=0.26)  # the paper's remnant filter (Eq. 15)
# two operators of Table 4 (C3 and C1), delays rounded to whole 1.2 kHz samples
DIRECT = dict(k_pe=0.2899, t_lead_s=0.3662, tau_e_s=0.3175, k_px=0.1767, tau_x_s=0.1225, omega_nm_rad_s=11.8858,
              zeta_nm=0.1406)  # fmt: skip
WASHOUT = dict(k_pe=0.2776, t_lead_s=0.5876, tau_e_s=0.2775, k_px=0.2086, tau_x_s=0.09, omega_nm_rad_s=11.2129,
               zeta_nm=0.1668)  # fmt: skip
K_MF, OMEGA_MF = 0.5, 0.5  # C1's washout
SUBJECTS = ("S1", "S2", "S3")  # one remnant realisation each


def _ss(num, den, method):
    a, b, c, d, _ = signal.cont2discrete(signal.tf2ss(num, den), 1.0 / FS_SIM, method=method)
    return a, b, c[0], float(d[0, 0])


def _multisine(items, t):
    fade = np.clip(t / FADE_S, 0.0, 1.0)
    total = sum(i["amplitude_deg"] * np.sin(2 * np.pi * i["n"] / WINDOW_S * t + i["phase_rad"]) for i in items)
    return fade * total


def closed_loop(p, washout, f_t, f_d, n):
    """The independent loop from rest: e, u, x, each (T, B), for B runs at once.

    f_t, f_d (T, B): target and disturbance (its effect on x), deg; n (T, B): remnant at u, deg.
    washout: (K_mf, omega_mf) of x_p = K_mf s / (s + omega_mf) x, or None for x_p = x."""
    wn, z = p["omega_nm_rad_s"], p["zeta_nm"]
    den_nm = [1.0, 2 * z * wn, wn * wn]
    he = _ss([p["k_pe"] * p["t_lead_s"] * wn * wn, p["k_pe"] * wn * wn], den_nm, "foh")
    hx = _ss([p["k_px"] * wn * wn, 0.0], den_nm, "foh")
    wo = _ss([washout[0], 0.0], [1.0, washout[1]], "foh") if washout else None
    ce = _ss([KC], [1.0, 0.0, 0.0], "zoh")
    k_e, k_x = int(round(p["tau_e_s"] * FS_SIM)), int(round(p["tau_x_s"] * FS_SIM))
    n_steps, batch = f_t.shape
    e, u, x, xp = (np.zeros((n_steps, batch)) for _ in range(4))
    s_e, s_x, s_c, s_w = np.zeros((2, batch)), np.zeros((2, batch)), np.zeros((2, batch)), np.zeros((1, batch))
    for k in range(n_steps):
        x[k] = ce[2] @ s_c + f_d[k]
        e[k] = f_t[k] - x[k]
        if wo is None:
            xp[k] = x[k]
        else:
            xp[k] = wo[2] @ s_w + wo[3] * x[k]
            s_w = wo[0] @ s_w + wo[1] * x[k]
        e_d = e[k - k_e] if k >= k_e else 0.0
        x_d = xp[k - k_x] if k >= k_x else 0.0
        u[k] = he[2] @ s_e + he[3] * e_d - (hx[2] @ s_x + hx[3] * x_d) + n[k]
        s_e = he[0] @ s_e + he[1] * e_d
        s_x = hx[0] @ s_x + hx[1] * x_d
        s_c = ce[0] @ s_c + ce[1] * u[k]
    return e, u, x


def remnant(seeds, n_steps):
    """Unit white noise through Eq. 15's filter omega_n^3 / ((s^2 + 2 zeta_n omega_n s + omega_n^2)(s + omega_n))."""
    w_n, z_n = REMNANT["omega_n"], REMNANT["zeta_n"]
    den = np.polymul([1.0, 2 * z_n * w_n, w_n * w_n], [1.0, w_n])
    b, a, _ = signal.cont2discrete(([w_n**3], den), 1.0 / FS_SIM, method="zoh")
    rngs = [np.random.default_rng(s) if s is not None else None for s in seeds]
    white = np.stack([r.standard_normal(n_steps) if r else np.zeros(n_steps) for r in rngs], axis=1)
    return signal.lfilter(b[0], a, white, axis=0)


def tables(p, washout, seeds):
    """(e, u, x, K_n) at 120 Hz per seed (whole records), var(n)/var(u) = F_n over the window
    (seed None: no remnant, K_n = 0).

    The loop is linear: one run with the forcing functions alone and one per seed with its
    remnant alone (unit K_n) are simulated as one batch and summed with the K_n that gives F_n."""
    plan = yaml.safe_load((PLANS / "roggenkamper2016_yaw.yaml").read_text())
    n_steps = int(round((RUN_IN_S + WINDOW_S) * FS_SIM))
    first = int(round(RUN_IN_S * FS_SIM))
    t = np.arange(n_steps) / FS_SIM
    zeros = np.zeros((n_steps, len(seeds)))
    f_t = np.c_[_multisine(plan["forcing"]["target"], t), zeros]
    f_d = np.c_[_multisine(plan["forcing"]["disturbance"], t), zeros]
    n = np.c_[np.zeros(n_steps), remnant(seeds, n_steps)]
    e, u, x = closed_loop(p, washout, f_t, f_d, n)
    step = int(FS_SIM / FS)
    out = []
    for i in range(1, len(seeds) + 1):
        u_f, u_1, n_1 = u[first:, 0], u[first:, i], n[first:, i]
        # F_n = k^2 var(n1) / var(u_f + k u1): a quadratic in the remnant gain k
        qa = np.var(n_1) - F_N * np.var(u_1)
        qb = -2 * F_N * np.cov(u_f, u_1, bias=True)[0, 1]
        qc = -F_N * np.var(u_f)
        k = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa) if seeds[i - 1] is not None else 0.0
        run = [(s[:, 0] + k * s[:, i])[::step] for s in (e, u, x)]
        if k:
            assert np.var(k * n_1) / np.var(u_f + k * u_1) == pytest.approx(F_N, rel=1e-9)
        out.append((*run, k))
    return out


def _write(path, e, u, x):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fh.write("stick_deg,error_deg,yaw_deg\n")
        for row in zip(u, e, x):
            fh.write(",".join(f"{v:.6f}" for v in row) + "\n")


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _coverage(rows, truth):
    """Per parameter: z = (estimate - truth) / sigma of every row; the truth inside the bounds."""
    z = {k: [(float(r[k]) - v) / float(r[f"{k}_sd"]) for r in rows] for k, v in truth.items()}
    inside = {k: [float(r[f"{k}_lo"]) <= v <= float(r[f"{k}_hi"]) for r in rows] for k, v in truth.items()}
    for k in truth:
        est = np.mean([float(r[k]) for r in rows])
        print(f"  {k:15s} truth {truth[k]:8.4f} mean {est:8.4f} z {np.round(z[k], 2)} inside {inside[k]}")
    return z, inside


COLUMNS = ["--u", "stick_deg", "--e", "error_deg", "--x", "yaw_deg", "--fs", "120", "--workers", "1", "--no-progress"]


@pytest.fixture(scope="module")
def foreign_fits(tmp_path_factory):
    """The tables fitted by the CLI: the direct ones (and one without remnant) as windows in
    <subject>/C3/ folders with the plan's forcing frequencies, as a lab saves them; the washout
    ones as whole records from rest, each file given on the command line with --condition."""
    root = tmp_path_factory.mktemp("foreign_loop")
    n_run_in = int(round(RUN_IN_S * FS))
    for s, (e, u, x, _) in zip(("S0", *SUBJECTS), tables(DIRECT, None, [None, 11, 12, 13])):
        lab = "lab_noiseless" if s == "S0" else "lab_direct"
        _write(root / lab / s / "C3" / "r1.csv", e[n_run_in:], u[n_run_in:], x[n_run_in:])
    files = []
    for s, (e, u, x, _) in zip(SUBJECTS, tables(WASHOUT, (K_MF, OMEGA_MF), [21, 22, 23])):
        files.append(root / "lab_washout" / f"{s}.csv")
        _write(files[-1], e, u, x)
    forcing = ["--forcing-freqs", str(PLANS / "roggenkamper2016_yaw.yaml")]
    for lab in ("lab_direct", "lab_noiseless"):
        argv = ["fit", str(root / lab), "--out", str(root / f"fit_{lab}"), *COLUMNS, *forcing]
        assert main([*argv, "--x-response", "direct"]) == 0
    argv = ["fit", *map(str, files), "--out", str(root / "fit_lab_washout"), *COLUMNS, "--condition", "C1"]
    assert main([*argv, "--x-response", f"washout:{K_MF},{OMEGA_MF}"]) == 0
    return {lab: _rows(root / f"fit_{lab}" / "fits.csv") for lab in ("lab_direct", "lab_noiseless", "lab_washout")}


def test_noiseless_independent_loop_is_recovered(foreign_fits):
    """Without remnant the fit recovers the loop's operator to the discretisation's accuracy
    (first-order hold at 1.2 kHz, samples at 120 Hz, the periodic window's pre-roll): the two
    implementations of the model agree."""
    (row,) = foreign_fits["lab_noiseless"]
    rel = {k: float(row[k]) / v - 1 for k, v in DIRECT.items()}
    print("\nno remnant: relative errors " + ", ".join(f"{k} {100 * r:+.3f} %" for k, r in rel.items()))
    for key, value in DIRECT.items():
        assert float(row[key]) == pytest.approx(value, rel=1e-3), key
    assert float(row["vaf"]) > 99.9


@pytest.mark.parametrize("which", ["direct", "washout"])
def test_independent_closed_loop_table_is_fitted_within_its_bounds(foreign_fits, which):
    rows = foreign_fits[f"lab_{which}"]
    truth = DIRECT if which == "direct" else WASHOUT
    runs = [r for r in rows if r["run"] != "average"]
    assert sorted((r["subject"], r["condition"]) for r in runs) == [(s, "C1" if which == "washout" else "C3")
                                                                    for s in SUBJECTS]  # fmt: skip
    print(f"\n{which}: {len(runs)} tables at 120 Hz, F_n = {F_N}")
    z, inside = _coverage(runs, truth)
    pooled = float(np.mean([v for k in truth for v in inside[k]]))
    print(f"  truth inside the 95 % bounds: {pooled:.2f} of {len(truth) * len(runs)}")
    for r in runs:
        assert float(r["vaf"]) > 70
    # every miss within 3 sigma: the remnant's closed-loop bias is at most about 1.5 sigma (docs/fit.md)
    assert max(abs(v) for k in truth for v in z[k]) < 3.0, z
    assert pooled >= 0.75  # nominal 0.95, hoexp's own loop 0.88-0.90 over many fits; 21 checks here
