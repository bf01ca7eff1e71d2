"""``hoexp fit`` end to end: sessions of simulated subjects that differ, and a table of another setup."""

import csv

import numpy as np
import pytest
import yaml

from hoexp.cli import main
from tests.conftest import PLANS


@pytest.fixture(scope="module")
def spread_sessions(tmp_path_factory):
    from hoexp.experiment.headless import headless_session

    root = tmp_path_factory.mktemp("spread")
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    data["name"] = "smoke_spread"
    data["simulated_pilot"]["subject_spread"] = 0.15
    plan = root / "smoke_spread.yaml"
    plan.write_text(yaml.safe_dump(data, sort_keys=False))
    for subject in data["design"]["subjects"]:
        headless_session(str(plan), subject, str(root / "rec"), log=lambda m: None)
    return root


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def fitted(spread_sessions):
    """``hoexp fit`` of the sessions with ``--plan-out``: (report folder, fitted plan)."""
    out = spread_sessions / "fit"
    plan_out = spread_sessions / "fitted.yaml"
    argv = [str(spread_sessions / "rec"), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(["fit", *argv, "--plan-out", str(plan_out)]) == 0
    return out, plan_out


def test_fit_recordings_of_subjects_that_differ(fitted):
    out, plan_out = fitted
    rows = _rows(out / "fits.csv")
    assert len(rows) == 2 * 2 * 2 + 2 * 2  # 2 subjects x 2 conditions x 2 runs, and their averages
    assert {r["run"] for r in rows} == {"measurement-01", "measurement-02", "average"}
    for r in rows:
        assert float(r["k_pe_lo"]) < float(r["k_pe"]) < float(r["k_pe_hi"])
        assert float(r["vaf"]) > 50 and float(r["seconds"]) > 0
        assert (r["k_px"] == "") == (r["condition"] == "C0")
    # the subjects differ, and each recording carries its own truth
    truth = {(r["subject"], r["condition"]): float(r["true_k_pe"]) for r in rows}
    assert truth[("1", "C3")] != truth[("2", "C3")]
    inside = [
        float(r[f"{k}_lo"]) <= float(r[f"true_{k}"]) <= float(r[f"{k}_hi"])
        for r in rows
        for k in ("k_pe", "t_lead_s", "tau_e_s", "omega_nm_rad_s", "zeta_nm")
    ]
    assert np.mean(inside) > 0.7
    t4 = _rows(out / "table4.csv")
    assert [r["condition"] for r in t4] == ["C0", "C3"] and all(r["n_subjects"] == "2" for r in t4)
    assert (out / "fig10_parameters.png").stat().st_size > 10_000
    # the fitted plan is a valid plan whose simulated pilot flies the means
    from hoexp.plan import load_plan
    from hoexp.sim.pilot import for_condition

    plan = load_plan(plan_out)
    assert plan.simulated_pilot.parameters["C3"].k_pe == pytest.approx(float(t4[1]["k_pe"]), abs=1e-4)
    assert plan.simulated_pilot.subject_spread == 0
    for_condition(plan, "C3")


def test_fitted_plan_feeds_montecarlo(spread_sessions, fitted, capsys):
    """``hoexp montecarlo FITTED --experiment RECORDINGS`` simulates the fitted operator."""
    import json

    from hoexp.montecarlo.study import plan_fingerprint
    from hoexp.plan import load_plan

    out, plan_out = fitted
    t4 = {r["condition"]: r for r in _rows(out / "table4.csv")}
    study = spread_sessions / "mc"
    grid = "n_a=1-3,n_be=1-3,n_ke=0-9,n_bx=0-2,n_kx=0-5"
    argv = ["montecarlo", str(plan_out), "--conditions", "C0,C3", "--fn", "0.1", "--realizations", "2"]
    argv += ["--grid", grid, "--workers", "0", "--out", str(study), "--no-progress"]
    assert main([*argv, "--experiment", str(spread_sessions / "rec")]) == 0
    text = capsys.readouterr().out
    assert "Monte Carlo study of smoke_spread" in text and "4 computed" in text
    meta = json.loads((study / "study.json").read_text())
    fitted_plan = load_plan(plan_out)
    assert meta["plan_fingerprint"] == plan_fingerprint(fitted_plan)
    # the study flew the fitted means (table4.csv, rounded to 4 decimals in the plan), not the smoke plan's
    smoke = load_plan(PLANS / "smoke.yaml").simulated_pilot.parameters
    for cond in ("C0", "C3"):
        flown = meta["pilot_parameters"][cond]
        for key, value in flown.items():
            if t4[cond].get(key):
                assert value == pytest.approx(float(t4[cond][key]), abs=6e-5), (cond, key)
        assert flown["k_pe"] != smoke[cond].k_pe
    assert meta["pilot_parameters"]["C3"]["k_px"] > 0 and meta["pilot_parameters"]["C0"]["k_px"] == 0
    # every realization result belongs to that plan, and the comparison with the recordings ran
    results = sorted((study / "results").rglob("*.json"))
    assert len(results) == 4
    assert {json.loads(p.read_text())["plan_fingerprint"] for p in results} == {meta["plan_fingerprint"]}
    assert {r["condition"] for r in _rows(study / "realizations.csv")} == {"C0", "C3"}
    assert {r["condition"] for r in _rows(study / "r2.csv")} == {"C0", "C3"}


def test_fit_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    assert main(["fit", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 4
    assert "missing" in capsys.readouterr().err
    assert main(["fit", str(tmp_path), "--x-response", "washout:0.5", "--out", str(tmp_path / "o")]) == 2


def test_fit_a_table_of_another_setup(tmp_path):
    """A table written by an independent simulation (scipy.signal at 1.2 kHz, saved at 120 Hz)."""
    from scipy import signal

    fs_sim, fs = 1200.0, 120.0
    truth = dict(k_pe=0.28, t_lead_s=0.55, tau_e_s=0.28, k_px=0.21, tau_x_s=0.09, omega_nm_rad_s=11.2, zeta_nm=0.17)
    t = np.arange(int(60 * fs_sim)) / fs_sim
    rng = np.random.default_rng(4)
    w = 2 * np.pi * np.array([2, 5, 11, 19, 29, 43, 61, 83, 109]) / 40.96
    fade = np.clip(t / 3.0, 0, 1)
    e = fade * sum(np.sin(wi * t + p) / (1 + wi) for wi, p in zip(w, rng.uniform(0, 6, w.size)))
    x = fade * sum(1.5 * np.sin(1.07 * wi * t + p) / (1 + wi) for wi, p in zip(w, rng.uniform(0, 6, w.size)))
    wn, z = truth["omega_nm_rad_s"], truth["zeta_nm"]
    den = [1, 2 * z * wn, wn * wn]

    def delayed(s, tau):
        k = int(round(tau * fs_sim))
        return np.r_[np.zeros(k), s[: len(s) - k]]

    u_e = signal.lsim(
        (np.array([truth["t_lead_s"], 1.0]) * truth["k_pe"] * wn * wn, den), delayed(e, truth["tau_e_s"]), t
    )[1]
    u_x = signal.lsim(([truth["k_px"] * wn * wn, 0.0], den), delayed(x, truth["tau_x_s"]), t)[1]
    u = u_e - u_x + 0.02 * rng.standard_normal(len(t))
    step = int(fs_sim / fs)
    table = tmp_path / "lab" / "A" / "C1"
    table.mkdir(parents=True)
    with open(table / "r1.csv", "w") as fh:
        fh.write("time,u,e,x\n")
        for i in range(0, len(t), step):
            fh.write(f"{t[i]:.6f},{u[i]:.6f},{e[i]:.6f},{x[i]:.6f}\n")
    out = tmp_path / "fit"
    argv = ["fit", str(tmp_path / "lab"), "--out", str(out), "--workers", "1", "--no-progress", "--window-s", "40.96"]
    assert main([*argv, "--x-response", "direct"]) == 0
    (row,) = _rows(out / "fits.csv")
    assert (row["subject"], row["condition"], row["run"]) == ("A", "C1", "r1")
    for key, value in truth.items():
        assert float(row[key]) == pytest.approx(value, rel=0.03), key
