"""The Monte Carlo study: a small study end to end, resumption, seeds, r^2, user errors."""

import argparse
import csv
import json
import shutil

import numpy as np
import pytest

from hoexp.analysis import ArxGrid
from hoexp.cli.montecarlo import add_montecarlo_command, cmd_montecarlo
from hoexp.errors import HoexpError
from hoexp.montecarlo import (
    compare_with_experiment,
    experiment_curves,
    load_results,
    make_spec,
    montecarlo,
    pearson_r2,
    r_squared,
    realization_seed,
    result_path,
    run_block,
    run_seeds,
    run_study,
    simulate_block,
    with_kc,
)
from hoexp.montecarlo.compare import best_f_n
from hoexp.montecarlo.study import plan_fingerprint
from hoexp.montecarlo.summary import FIG9_COLUMNS, Curve
from hoexp.reports.report import C_SWEEP
from hoexp.sim.closed_loop import averaged_f_n

SMALL = ArxGrid(n_a=range(1, 4), n_be=range(1, 4), n_ke=range(10), n_bx=range(3), n_kx=range(6))
TIMING = ("identify_s", "simulate_s")


def _spec(plan, **kw):
    args = dict(conditions=["C0", "C3"], f_ns=[0.1, 0.3], realizations=4, seed=5, grid=SMALL, block_size=3)
    args.update(kw)
    return make_spec(plan, **args)


def _read(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _strip(res):
    return {k: v for k, v in res.items() if k not in TIMING}


@pytest.fixture(scope="module")
def reference(smoke_plan, tmp_path_factory):
    """An uninterrupted in-process study (block size 4) to compare the others with."""
    out = tmp_path_factory.mktemp("mc_reference")
    rep = montecarlo(_spec(smoke_plan, block_size=4), out, n_workers=0, progress=False)
    return out, rep


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Two subjects' smoke sessions flown by the simulated pilot: the "experiment"."""
    from hoexp.experiment.headless import headless_session

    root = tmp_path_factory.mktemp("mc_recordings")
    for s in ("1", "2"):
        headless_session("smoke", s, str(root), log=lambda m: None)
    return root


def test_small_study_end_to_end_on_local_dask(smoke_plan, tmp_path, reference, recordings):
    from hoexp.reports.pipeline import dask_client

    client = dask_client(n_workers=2)  # loopback-only local cluster
    try:
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
        rep = montecarlo(
            _spec(smoke_plan), tmp_path / "mc", client=client, progress=False, experiment_paths=[recordings]
        )
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    out = tmp_path / "mc"
    assert rep.run.computed == 16 and rep.run.existing == 0 and not rep.run.errors
    rows = _read(out / "fig9.csv")
    assert list(rows[0]) == FIG9_COLUMNS
    assert len(rows) == 2 * 2 * C_SWEEP.size
    at = {(r["condition"], r["f_n"], r["c"]): r for r in rows}
    for c in ("1", "3", "5", "10"):
        assert ("C0", "0.1", c) in at and ("C3", "0.3", c) in at
    # C3 has an output response, C0 none: at c = 5 the C3 curve lies above the C0 curve.
    assert float(at[("C3", "0.1", "5")]["output_response_fraction"]) == 1.0
    assert float(at[("C0", "0.1", "5")]["output_response_fraction"]) < 0.5
    real = _read(out / "realizations.csv")
    assert len(real) == 16 and {r["kc"] for r in real} == {"10"}
    assert {"critical_c", "c1_orders", "c10_output_response", "seed", "k_n"} <= set(real[0])
    assert len(list((out / "results").rglob("r*_s5.json"))) == 16
    for name in ("fig9.png", "r2.csv", "experiment.csv"):
        assert (out / name).stat().st_size > 0
    r2 = _read(out / "r2.csv")
    assert {(r["condition"], r["f_n"]) for r in r2} == {("C0", "0.1"), ("C0", "0.3"), ("C3", "0.1"), ("C3", "0.3")}
    # One best F_n per condition whose experiment curve is not constant (else r^2 is undefined).
    for cond in ("C0", "C3"):
        mine = [r for r in r2 if r["condition"] == cond]
        defined = [r for r in mine if r["r2"] != "nan"]
        assert sum(int(r["best"]) for r in mine) == (1 if defined else 0)
    assert any(r["r2"] != "nan" for r in r2)
    assert "r^2" in rep.text()
    # Dask with blocks of 3 gives exactly the in-process study with blocks of 4.
    for name in ("fig9.csv", "realizations.csv"):
        assert (out / name).read_bytes() == (reference[0] / name).read_bytes()


def test_resume_after_interruption(smoke_plan, tmp_path, reference):
    spec = _spec(smoke_plan)
    seen = []

    def interrupt_after_5(res):
        seen.append(res["realization"])
        if len(seen) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(spec, tmp_path, n_workers=0, progress=False, on_result=interrupt_after_5)
    files = sorted((tmp_path / "results").rglob("*.json"))
    assert len(files) == 5
    assert not list(tmp_path.rglob("*.tmp"))
    assert all(json.loads(f.read_text())["condition"] for f in files)  # complete files only

    computed = []
    run = run_study(
        spec,
        tmp_path,
        n_workers=0,
        progress=False,
        on_result=lambda r: computed.append((r["condition"], r["f_n"], r["realization"])),
    )
    assert run.existing == 5 and run.computed == 11 and len(set(computed)) == 11
    # A deleted result is recomputed alone; a finished study computes nothing.
    victim = result_path(tmp_path, "C3", 0.3, 2, 5)
    victim.unlink()
    again = []
    run = run_study(
        spec,
        tmp_path,
        n_workers=0,
        progress=False,
        on_result=lambda r: again.append((r["condition"], r["f_n"], r["realization"])),
    )
    assert again == [("C3", 0.3, 2)] and run.existing == 15
    assert run_study(spec, tmp_path, n_workers=0, progress=False).computed == 0
    rep = montecarlo(spec, tmp_path, n_workers=0, progress=False)
    for name in ("fig9.csv", "realizations.csv"):
        assert (tmp_path / name).read_bytes() == (reference[0] / name).read_bytes()
    assert [_strip(r) for r in rep.results] == [_strip(r) for r in reference[1].results]


def test_fixed_seed_gives_identical_results(smoke_plan, tmp_path, reference):
    montecarlo(_spec(smoke_plan, block_size=4), tmp_path / "again", n_workers=0, progress=False)
    for name in ("fig9.csv", "realizations.csv"):
        assert (tmp_path / "again" / name).read_bytes() == (reference[0] / name).read_bytes()
    other = montecarlo(_spec(smoke_plan, seed=6), tmp_path / "seed6", n_workers=0, progress=False)
    crit = [r["critical_c"] for r in other.results]
    assert crit != [r["critical_c"] for r in reference[1].results]


def test_realization_alone_equals_realization_in_a_batch(smoke_plan):
    spec = _spec(smoke_plan)
    args = (spec.plan, SMALL, "C3", 0.3, spec.k_n[("C3", 0.3)], 5)
    fp = plan_fingerprint(spec.plan)
    batch = run_block(*args, [0, 1, 2, 3], fp)
    alone = run_block(*args, [2], fp)
    assert _strip(alone[0]) == _strip(batch[2])
    assert _strip(batch[1]) != _strip(batch[2])
    # The signals themselves, bit for bit.
    seeds = [realization_seed(5, "C3", 0.3, r) for r in range(4)]
    many = simulate_block(spec.plan, "C3", spec.k_n[("C3", 0.3)], seeds)
    one = simulate_block(spec.plan, "C3", spec.k_n[("C3", 0.3)], seeds[2:3])
    np.testing.assert_array_equal(many.u[2], one.u[0])
    np.testing.assert_array_equal(many.x[2], one.x[0])
    assert 0.2 < float(one.f_n_measured[0]) < 0.4


def test_r_squared_against_hand_computed_reference():
    y = np.array([1.0, 1.0, 0.5, 0.0])
    s = np.array([1.0, 0.5, 0.5, 0.0])
    # mean(y) = 0.625; SS_tot = 2 * 0.375^2 + 0.125^2 + 0.625^2 = 0.6875; SS_res = 0.5^2 = 0.25
    assert r_squared(s, y) == pytest.approx(1 - 0.25 / 0.6875)
    assert r_squared(y, y) == 1.0
    assert np.isnan(r_squared(s, np.ones(4)))
    assert pearson_r2(2 * y + 1, y) == pytest.approx(1.0)
    c = np.arange(4.0)
    sim = {
        ("C0", 0.1): Curve(c, s, c, 10),
        ("C0", 0.2): Curve(c, y, c, 10),
        ("C3", 0.1): Curve(c, y, c, 10),
        ("C3", 0.2): Curve(c, s, c, 10),
        ("P0", 0.1): Curve(c, y, c, 10),
    }
    exp = {"C0": dict(curve=Curve(c, y, c, 5)), "C3": dict(curve=Curve(c, y, c, 5))}
    rows = compare_with_experiment(sim, exp)
    assert {(r["condition"], r["f_n"]) for r in rows} == {("C0", 0.1), ("C0", 0.2), ("C3", 0.1), ("C3", 0.2)}
    best = {r["condition"]: r["f_n"] for r in rows if r["best"]}
    assert best == {"C0": 0.2, "C3": 0.1}
    assert best_f_n(rows)["mean"] in (0.1, 0.2)  # equal means: either


def test_experiment_curve_is_the_fraction_over_subjects(recordings):
    exp = experiment_curves([recordings], SMALL)
    assert set(exp) == {"C0", "C3"}
    for e in exp.values():
        assert e["curve"].n == 2 and e["n_runs"] == [2, 2] and e["kc"] == [10.0]
        assert set(np.unique(e["curve"].fraction)) <= {0.0, 0.5, 1.0}
    assert exp["C3"]["curve"].fraction[C_SWEEP == 5.0][0] == 1.0


def test_user_errors_are_clear(smoke_plan, tmp_path):
    with pytest.raises(HoexpError, match="allowed: C0, C3"):
        make_spec(smoke_plan, conditions=["C0", "C9"])
    with pytest.raises(HoexpError, match=r"F_n = 1.2 must be a number in \[0, 1\)"):
        make_spec(smoke_plan, f_ns=[0.1, 1.2])
    with pytest.raises(HoexpError, match="cannot be reached"):
        make_spec(smoke_plan, f_ns=[0.99])
    with pytest.raises(HoexpError, match="Kc must be a finite number > 0"):
        with_kc(smoke_plan, -4)
    run_study(_spec(smoke_plan, realizations=1, conditions=["C0"], f_ns=[0.1]), tmp_path, n_workers=0, progress=False)
    other = _spec(with_kc(smoke_plan, 4.0), realizations=1, conditions=["C0"], f_ns=[0.1])
    with pytest.raises(HoexpError, match="another Kc"):
        run_study(other, tmp_path, n_workers=0, progress=False)
    with pytest.raises(HoexpError, match="another ARX grid"):
        run_study(
            make_spec(smoke_plan, realizations=1, conditions=["C0"], f_ns=[0.1], seed=5),
            tmp_path,
            n_workers=0,
            progress=False,
        )


def _cli(argv):
    ap = argparse.ArgumentParser()
    add_montecarlo_command(ap.add_subparsers(dest="command"))
    return cmd_montecarlo(ap.parse_args(argv))


def test_cli_runs_a_study_with_kc_override(tmp_path, capsys):
    out = tmp_path / "kc4"
    grid = "n_a=1-3,n_be=1-3,n_ke=0-9,n_bx=0-2,n_kx=0-5"
    argv = [
        "montecarlo",
        "smoke",
        "--conditions",
        "C3",
        "--fn",
        "0.2",
        "--realizations",
        "2",
        "--kc",
        "4",
        "--grid",
        grid,
        "--workers",
        "0",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert _cli(argv) == 0
    text = capsys.readouterr().out
    assert "Kc = 4" in text and "2 computed" in text
    assert json.loads((out / "study.json").read_text())["kc"] == 4.0
    assert {r["kc"] for r in _read(out / "realizations.csv")} == {"4"}
    assert _cli(argv) == 0 and "2 realizations were stored already, 0 computed" in capsys.readouterr().out
    with pytest.raises(HoexpError, match="allowed: C0, C3"):
        _cli(["montecarlo", "smoke", "--conditions", "C1", "--workers", "0"])
    with pytest.raises(HoexpError, match="--fn"):
        _cli(["montecarlo", "smoke", "--fn", "0.1,abc", "--workers", "0"])


def test_load_results_refuses_a_foreign_kc(smoke_plan, tmp_path):
    spec = _spec(smoke_plan, realizations=1, conditions=["C0"], f_ns=[0.1])
    run_study(spec, tmp_path, n_workers=0, progress=False)
    p = result_path(tmp_path, "C0", 0.1, 0, 5)
    data = json.loads(p.read_text())
    data["kc"] = 4.0
    p.write_text(json.dumps(data))
    with pytest.raises(HoexpError, match="Kc = 4"):
        load_results(spec, tmp_path)


# --- averaged runs (--average-runs) -------------------------------------------------------------


def test_single_runs_are_unchanged_and_old_folders_still_read(smoke_plan, tmp_path, reference):
    out, rep = reference
    meta = json.loads((out / "study.json").read_text())
    assert meta["average_runs"] == 1
    for r in rep.results:  # N = 1: the averaged data are the run itself
        assert r["average_runs"] == 1 and r["f_avg_measured"] == r["f_n_measured"]
        assert "f_n_measured_runs" not in r
    # A folder written before --average-runs (no average_runs, no f_avg_measured) is a single-run
    # study: accepted, nothing recomputed, the same tables.
    old = tmp_path / "old"
    shutil.copytree(out, old)
    del meta["average_runs"]
    (old / "study.json").write_text(json.dumps(meta))
    for p in (old / "results").rglob("*.json"):
        data = json.loads(p.read_text())
        del data["average_runs"], data["f_avg_measured"]
        p.write_text(json.dumps(data))
    spec = _spec(smoke_plan, block_size=4)
    assert run_study(spec, old, n_workers=0, progress=False).computed == 0
    montecarlo(spec, old, n_workers=0, progress=False)
    for name in ("fig9.csv", "realizations.csv", "recommended_c.json"):
        assert (old / name).read_bytes() == (out / name).read_bytes()


def test_an_averaged_realization_is_the_mean_of_its_runs(smoke_plan):
    spec = _spec(smoke_plan)
    k_n = spec.k_n[("C3", 0.3)]
    seeds = run_seeds(5, "C3", 0.3, 1, 3)
    # run 0 is the single-run realization: studies of different N share random numbers
    assert seeds[0].entropy == realization_seed(5, "C3", 0.3, 1).entropy
    assert len({tuple(s.entropy) for s in seeds}) == 3
    alone = [simulate_block(spec.plan, "C3", k_n, [s]) for s in seeds]
    batch = simulate_block(spec.plan, "C3", k_n, seeds).averaged(3)
    for name in ("u", "e", "x", "n"):
        runs = [getattr(a, name)[0] for a in alone]
        # averaged exactly as hoexp.reports.report.analyze_average averages recorded runs
        np.testing.assert_array_equal(getattr(batch, name)[0], np.mean(runs, axis=0))


def test_average_runs_study(smoke_plan, tmp_path, monkeypatch):
    import hoexp.montecarlo.study as study_mod

    calls = {"identify": 0, "simulated": 0}
    real_identify, real_simulate = study_mod.identify, study_mod.simulate_block

    def counting_identify(*a, **kw):
        calls["identify"] += 1
        return real_identify(*a, **kw)

    def counting_simulate(plan, condition, k_n, seeds):
        seeds = list(seeds)
        calls["simulated"] += len(seeds)
        return real_simulate(plan, condition, k_n, seeds)

    monkeypatch.setattr(study_mod, "identify", counting_identify)
    monkeypatch.setattr(study_mod, "simulate_block", counting_simulate)
    spec = _spec(smoke_plan, average_runs=2)
    rep = montecarlo(spec, tmp_path, n_workers=0, progress=False)
    # the cost of N grows in the simulation only: one identification per realization
    assert calls == {"identify": 16, "simulated": 32}
    assert json.loads((tmp_path / "study.json").read_text())["average_runs"] == 2
    real = _read(tmp_path / "realizations.csv")
    assert {r["average_runs"] for r in real} == {"2"}
    for cond in ("C0", "C3"):
        for f in (0.1, 0.3):
            mine = [r for r in rep.results if r["condition"] == cond and r["f_n"] == f]
            assert all(r["average_runs"] == 2 and len(r["f_n_measured_runs"]) == 2 for r in mine)
            # F_avg = F R / (N R - (N - 1) F Q): the closed form of docs/montecarlo.md
            expected = averaged_f_n(spec.plan, cond, f, 2)
            assert 0.5 * f < expected < 0.7 * f
            assert np.mean([r["f_avg_measured"] for r in mine]) == pytest.approx(expected, rel=0.15)
            assert np.mean([r["f_n_measured"] for r in mine]) == pytest.approx(f, rel=0.2)
    assert "F_avg measured / expected" in rep.text()
    assert json.loads((tmp_path / "recommended_c.json").read_text())["average_runs"] == 2
    # a folder of another N is refused, like one of another Kc
    with pytest.raises(HoexpError, match=r"another number of averaged runs \(--average-runs\)"):
        run_study(_spec(smoke_plan), tmp_path, n_workers=0, progress=False)
    with pytest.raises(HoexpError, match="--average-runs 0"):
        _spec(smoke_plan, average_runs=0)


def test_cli_average_runs_default_folder(tmp_path, monkeypatch, capsys):
    from hoexp.cli.montecarlo import default_out

    assert default_out("smoke", 10.0) == default_out("smoke", 10.0, 1)
    assert str(default_out("smoke", 4.0, 5)).endswith("smoke-kc4-avg5")
    monkeypatch.chdir(tmp_path)
    argv = ["montecarlo", "smoke", "--conditions", "C3", "--fn", "0.2", "--realizations", "1", "--average-runs", "2"]
    argv += ["--grid", "n_a=1-2,n_be=1-2,n_ke=0-3,n_bx=0-1,n_kx=0-3", "--workers", "0", "--no-progress"]
    assert _cli(argv) == 0
    text = capsys.readouterr().out
    assert "each the average of 2 runs" in text and "recommended c" in text
    assert (tmp_path / "reports/montecarlo/smoke-kc10-avg2/recommended_c.json").exists()
    with pytest.raises(HoexpError, match="--hpx-conditions: the simulated pilot of C0"):
        _cli(["montecarlo", "smoke", "--conditions", "C0,C3", "--hpx-conditions", "C0", "--workers", "0"])


# --- the recommended c ------------------------------------------------------------------------


def test_recommended_c_written_and_drawn(reference):
    out, rep = reference
    rec = json.loads((out / "recommended_c.json").read_text())
    assert rec["kc"] == 10.0 and rec["average_runs"] == 1 and rec["plan_fingerprint"]
    assert rec["negative_conditions"] == ["C0"] and rec["positive_conditions"] == ["C3"]
    assert [e["f_n"] for e in rec["intervals"]] == [0.1, 0.3]
    assert rec == rep.recommended
    for e in rec["intervals"]:
        assert e["n_realizations"] == {"C0": 4, "C3": 4}
        assert set(e) >= {"lower", "upper", "lower_ci", "upper_ci", "empty", "c", "conservative"}
        # both levels of the reference study have an interval (1.7-18.2 and 0.3-0.4): c lies inside
        assert e["empty"] is False and e["lower"] <= e["c"] <= e["upper"], e
        # from 4 realizations the Clopper-Pearson upper bound of 0/4 is 60 %: never confidently <= 5 %
        assert e["lower_ci"][1] is None
    assert "recommended c" in rep.text()
    assert (out / "fig9.png").stat().st_size > 0
    # the curves carry their bands
    cur = rep.curves[("C3", 0.1)]
    assert np.all(cur.ci_low <= cur.fraction) and np.all(cur.fraction <= cur.ci_high)


@pytest.fixture(scope="module")
def compared(smoke_plan, reference, recordings, tmp_path_factory):
    """The reference study compared with the recorded smoke sessions (r2.csv: a best F_n)."""
    out = tmp_path_factory.mktemp("mc_compared") / "study"
    shutil.copytree(reference[0], out)
    rep = montecarlo(_spec(smoke_plan, block_size=4), out, n_workers=0, progress=False, experiment_paths=[recordings])
    assert rep.run.computed == 0
    return out, rep


def _analyze(argv):
    from hoexp.cli.analysis import add_parsers

    ap = argparse.ArgumentParser()
    add_parsers(ap.add_subparsers(dest="command"))
    args = ap.parse_args(argv)
    return args.func(args)


GRID_TEXT = "n_a=1-3,n_be=1-3,n_ke=0-9,n_bx=0-2,n_kx=0-5"  # = SMALL


def test_analyze_uses_the_recommended_c_of_a_study(compared, recordings, tmp_path, capsys):
    study, rep = compared
    best = best_f_n(rep.r2)["mean"]
    entry = next(e for e in rep.recommended["intervals"] if e["f_n"] == best)
    assert entry["c"] is not None
    out = tmp_path / "analysis"
    argv = ["analyze", str(recordings), "--out", str(out), "--grid", GRID_TEXT, "--c-from", str(study)]
    assert _analyze(argv + ["--no-progress"]) == 0
    text = capsys.readouterr().out
    assert f"selected at c = {entry['c']:g}: recommended by the Monte Carlo study {study.resolve()}" in text
    assert f"F_n = {best:g} from the best F_n on average" in text
    assert f"selection at c = {entry['c']:g}" in text and "subject 1 C3" in text
    info = json.loads((out / "c_from.json").read_text())
    assert info["c"] == entry["c"] and info["f_n"] == best and info["study"] == str(study.resolve())
    assert info["kc"] == 10.0 and info["average_runs"] == 1 and info["text"].startswith("selected at c")
    rows = _read(out / "conditions.csv")
    tag = f"c{entry['c']:g}"
    assert len(rows) == 4 and all(r[f"{tag}_output_response"] in ("0", "1") for r in rows)
    assert {"c1_orders", "c20_orders"} <= set(rows[0])  # the plan's c values stay
    runs = sorted({int(r["n_runs"]) for r in rows})
    averaged = [n for n in info["notes"] if n.startswith("the study identified averages of 1 run(s)")]
    assert bool(averaged) == (runs != [1]) and all(f"note: {n}" in text for n in info["notes"])
    # --fn picks another level; --c replaces the plan's c values
    # (the reference study's other level, F_n = 0.3, has a recommended c of its own: 0.35)
    other = next(e for e in rep.recommended["intervals"] if e["f_n"] != best)
    assert other["c"] is not None and other["c"] != entry["c"], rep.recommended["intervals"]
    argv2 = argv + ["--fn", f"{other['f_n']:g}", "--c", "3", "--no-progress"]
    assert _analyze(argv2) == 0
    text2 = capsys.readouterr().out
    assert f"selected at c = {other['c']:g}: recommended by the Monte Carlo study" in text2, text2
    assert f"F_n = {other['f_n']:g}" in text2
    assert json.loads((out / "c_from.json").read_text())["f_n"] == other["f_n"]
    cols = set(_read(out / "conditions.csv")[0])
    assert {"c3_orders", f"c{other['c']:g}_orders"} <= cols and "c1_orders" not in cols


def test_analyze_c_from_refuses_bad_studies(compared, reference, recordings, tmp_path):
    study, _ = compared
    base = ["analyze", str(recordings), "--out", str(tmp_path / "a"), "--no-progress", "--c-from"]

    def error(folder, *more):
        with pytest.raises(HoexpError) as exc:
            _analyze(base + [str(folder), *more])
        assert "\n" not in str(exc.value)
        return str(exc.value)

    assert "no such study folder" in error(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    assert "not a Monte Carlo study folder (no study.json)" in error(tmp_path / "empty")
    no_rec = tmp_path / "no_rec"
    shutil.copytree(reference[0], no_rec)
    (no_rec / "recommended_c.json").unlink()
    assert "no recommended_c.json yet" in error(no_rec)
    # no experiment comparison (r2.csv): --fn is required, the message lists the levels
    assert "give --fn (available: 0.1, 0.3)" in error(reference[0])
    assert "has no F_n = 0.2 (available: 0.1, 0.3)" in error(study, "--fn", "0.2")
    # another Kc, another plan
    for key, value, what in (
        ("kc", 4.0, "the study simulates Kc = 4, but"),
        ("plan_fingerprint", "0" * 64, "another plan"),
    ):
        bad = tmp_path / f"bad_{key}"
        shutil.copytree(study, bad)
        for name in ("study.json", "recommended_c.json"):
            data = json.loads((bad / name).read_text())
            data[key] = value
            (bad / name).write_text(json.dumps(data))
        assert what in error(bad)
    with pytest.raises(HoexpError, match="give --c-from STUDY_DIR too"):
        _analyze(["analyze", str(recordings), "--fn", "0.1"])
