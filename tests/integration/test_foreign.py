"""Tables from outside hoexp: CSV, MAT and Parquet files at 60 and 120 Hz through `hoexp analyze`.

The data come from an independent closed loop written here with scipy.signal, not from hoexp's
simulated pilot or tick: a McRuer-type operator ``K (1 + T_L s) e^{-tau_e s} H_nm(s)`` on the error
and ``K_x s e^{-tau_x s} H_nm(s)`` on the output (the paper's Table 4 C3 values), a ``Kc / s^2``
controlled element, the paper's Table 2 sums of sines and a filtered-noise remnant, simulated at
600 Hz (ZOH state-space steps, delays as whole samples) and sampled directly at 60, 100 and 120 Hz.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import yaml
from conftest import PLANS
from scipy import signal

from hoexp.analysis import identify
from hoexp.analysis.grid import ArxGrid
from hoexp.errors import ExitStatus
from hoexp.exchange.foreign import (
    ForeignDataError,
    TableSpec,
    group_names,
    load_run,
    parse_forcing,
)
from hoexp.reports.pipeline import analyze_paths

FS_SIM = 600.0
DURATION_S = 90.0
PAPER = yaml.safe_load((PLANS / "roggenkamper2016_yaw.yaml").read_text())
WINDOW_S = PAPER["timing"]["measurement_window_s"]
TARGET = [2 * math.pi * s["n"] / WINDOW_S for s in PAPER["forcing"]["target"]]
DISTURBANCE = [2 * math.pi * s["n"] / WINDOW_S for s in PAPER["forcing"]["disturbance"]]
SMALL = ArxGrid(n_a=range(1, 4), n_be=range(1, 4), n_ke=range(0, 9), n_bx=range(0, 3), n_kx=range(0, 4))


C3_OPERATOR = (0.2899, 0.3662, 0.3168, 11.8858, 0.1406, 0.1767, 0.1223)
"""K, T_L (s), tau_e (s), omega_nm (rad/s), zeta_nm, K_x, tau_x (s): the paper's Table 4 C3 operator."""


def true_h_pe(omega):
    """The error response the loop below flies, ``K (1 + T_L s) e^{-tau_e s} H_nm(s)`` at `omega` (rad/s),
    with tau_e as the whole 600 Hz samples it is simulated with."""
    K, TL, tau_e, wn, zn, _, _ = C3_OPERATOR
    s = 1j * np.asarray(omega)
    return K * (1 + TL * s) * np.exp(-round(tau_e * FS_SIM) / FS_SIM * s) * wn**2 / (s**2 + 2 * zn * wn * s + wn**2)


def _zoh(num, den, dt):
    A, B, C, _, _ = signal.cont2discrete(signal.tf2ss(num, den), dt, method="zoh")
    return A, B[:, 0], C[0]


def closed_loop(seed=1, remnant=1.0, kc=10.0):
    """(t, u, e, x) at 600 Hz over 90 s: 8.08 s run-in (2 s fade-in), then the 81.92 s window."""
    dt = 1 / FS_SIM
    n = int(round(DURATION_S * FS_SIM))
    t = np.arange(n) * dt
    fade = np.clip(t / 2.0, 0, 1)
    f_t = fade * sum(
        s["amplitude_deg"] * np.sin(2 * np.pi * s["n"] / WINDOW_S * t + s["phase_rad"])
        for s in PAPER["forcing"]["target"]
    )
    # the disturbance enters at the controlled element's input, pre-shaped by 1/Hc = s^2 / Kc
    f_d = fade * sum(
        s["amplitude_deg"]
        * (2 * np.pi * s["n"] / WINDOW_S) ** 2
        / kc
        * np.sin(2 * np.pi * s["n"] / WINDOW_S * t + s["phase_rad"])
        for s in PAPER["forcing"]["disturbance"]
    )
    K, TL, tau_e, wn, zn, Kx, tau_x = C3_OPERATOR
    pe = _zoh([K * wn**2 * TL, K * wn**2], [1, 2 * zn * wn, wn**2], dt)
    px = _zoh([Kx * wn**2, 0], [1, 2 * zn * wn, wn**2], dt)
    pc = _zoh([kc], [1, 0, 0], dt)
    de, dx = int(round(tau_e * FS_SIM)), int(round(tau_x * FS_SIM))
    b_n, a_n = signal.bilinear([12.7**3], np.polymul([1, 2 * 0.26 * 12.7, 12.7**2], [1, 12.7]), FS_SIM)
    rem = remnant * signal.lfilter(b_n, a_n, np.random.default_rng(seed).standard_normal(n))
    u, e, x = np.zeros(n), np.zeros(n), np.zeros(n)
    se, sx, sc = np.zeros(2), np.zeros(2), np.zeros(2)
    for k in range(n):
        x[k] = pc[2] @ sc
        e[k] = f_t[k] - x[k]
        u[k] = pe[2] @ se - px[2] @ sx + rem[k]
        se = pe[0] @ se + pe[1] * (e[k - de] if k >= de else 0.0)
        sx = px[0] @ sx + px[1] * (x[k - dx] if k >= dx else 0.0)
        sc = pc[0] @ sc + pc[1] * (u[k] + f_d[k])
    return t, u, e, x


@pytest.fixture(scope="module")
def loop():
    return closed_loop()


def at(loop, fs):
    """The loop sampled directly at `fs` (a divisor of 600 Hz)."""
    step = int(round(FS_SIM / fs))
    return tuple(s[::step] for s in loop)


def write_csv(path, t, u, e, x, *, names=("time", "stick", "error", "yaw"), units=True, decimals=4):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fh.write("# exported by another lab's tool\n" + ",".join(names) + "\n")
        if units:
            fh.write("s,deg,deg,deg\n")
        np.savetxt(fh, np.c_[t, u, e, x], delimiter=",", fmt=[f"%.{decimals}f", "%.9g", "%.9g", "%.9g"])
    return path


def write_mat(path, t, u, e, x, *, struct=False):
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"time": t[:, None], "stick": u[:, None], "error": e[:, None], "yaw": x[:, None]}
    scipy.io.savemat(path, {"run": data} if struct else data)
    return path


def hoexp_cli(*args, cwd):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[2]), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "hoexp", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=900, env=env
    )


class Inline:
    """A client that runs each task at once in this process (no cluster start-up in tests)."""

    cluster = None

    def submit(self, fn, *args, pure=True, **kwargs):  # noqa: ARG002
        fut = cf.Future()
        fut.set_result(fn(*args, **kwargs))
        return fut

    def close(self):
        pass


def layout(out: Path) -> set[str]:
    """The report's files with the group names of Fig. 7 taken out."""
    return {"fig7_bode_*.png" if p.name.startswith("fig7_bode_") else p.name for p in out.iterdir() if p.is_file()}


# ------------------------------------------------------------------------------------------
# identification at 60, 100 and 120 Hz


def test_same_orders_at_60_100_and_120_hz(loop):
    """The same closed loop sampled at 60, 100 and 120 Hz: the last 81.92 s (4915, 8192 and 9830
    samples) identified at 25 Hz select the same models (decimate at 100 Hz, the Kaiser filter
    at 60 and 120 Hz)."""
    results = {}
    for fs in (60.0, 100.0, 120.0):
        _, u, e, x = at(loop, fs)
        n = int(round(WINDOW_S * fs))
        results[fs] = identify(u[-n:], e[-n:], x[-n:], fs)
    for c in (3.0, 5.0, 10.0):
        orders = {fs: r.selected(c).orders for fs, r in results.items()}
        assert len(set(orders.values())) == 1, (c, orders)
    crit = [r.critical_c for r in results.values()]
    assert max(crit) / min(crit) - 1 < 0.01, crit
    vaf = [r.selected(5.0).VAF for r in results.values()]
    assert max(vaf) - min(vaf) < 0.1 and min(vaf) > 95


# ------------------------------------------------------------------------------------------
# the command line


@pytest.fixture(scope="module")
def mcap_report(tmp_path_factory):
    """The report of a recorded smoke session, for the layout of a report."""
    from hoexp.experiment.headless import headless_session

    tmp = tmp_path_factory.mktemp("mcap")
    headless_session("smoke", "1", str(tmp / "rec"), log=lambda s: None)
    analyze_paths([tmp / "rec"], tmp / "report", grid=SMALL, progress=False, log=None, client=Inline())
    return tmp / "report"


def test_cli_analyses_a_csv_at_60_hz_and_a_mat_file_at_120_hz(tmp_path, loop, mcap_report):
    data = tmp_path / "data"
    write_csv(data / "S1" / "C3" / "run60.csv", *at(loop, 60.0))
    write_mat(data / "S1" / "C3" / "run120.mat", *at(loop, 120.0))
    forcing = tmp_path / "forcing.yaml"
    forcing.write_text(yaml.safe_dump({"target": TARGET, "disturbance": DISTURBANCE}))
    out = tmp_path / "report"
    res = hoexp_cli(
        "analyze", "data", "--u", "stick", "--e", "error", "--x", "yaw", "--time", "time",
        "--forcing-freqs", forcing, "--out", out, "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    # the same report as for recordings: tables, one JSON per run and per group, the figures
    assert layout(out) == layout(mcap_report)
    assert {p.name for p in (out / "runs").iterdir()} == {"S1_C3_run60.json", "S1_C3_run120.json"}
    assert [p.name for p in (out / "conditions").iterdir()] == ["S1_C3.json"]
    for name in ("fig6a_output_response.png", "fig6b_vaf.png", "fig8b_critical_c.png", "fig7_bode_S1_C3.png"):
        assert (out / name).stat().st_size > 10_000, name
    lines = (out / "runs.csv").read_text().splitlines()
    assert (
        lines[0].startswith("subject,condition,run_id,rms_e_deg,quality,file,critical_c,c1_orders") and len(lines) == 3
    )
    r60, r120 = (json.loads((out / "runs" / f"S1_C3_{k}.json").read_text()) for k in ("run60", "run120"))
    # the 60 Hz file and the same data at 120 Hz select the same orders at c = 5 (and at every c given)
    assert [s["c"] for s in r60["selected"]] == [1, 3, 5, 10, 20, 30, 50]
    for a, b in zip(r60["selected"], r120["selected"]):
        assert [a[k] for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx")] == [
            b[k] for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx")
        ]
    assert r60["selected"][2]["has_output_response"]
    src = r60["source"]
    assert src["fs_in_hz"] == 60.0 and src["resampling"] == {
        "method": "kaiser",
        "up": 5,
        "down": 12,
        "taps": 437,
        "rate_error": 0.0,
    }
    assert src["units"] == {"u": "deg", "e": "deg", "x": "deg", "time": "s"}
    assert r120["source"]["fs_in_hz"] == 120.0 and r120["source"]["format"] == "mat"
    # the window: the longest stretch at the end periodic in the forcing (81.92 s to a sample)
    assert abs(src["window"]["length_s"] - WINDOW_S) < 1 / 60 and abs(src["window"]["start_s"] - 8.08) < 0.02
    group = json.loads((out / "conditions" / "S1_C3.json").read_text())
    assert group["n_runs"] == 2 and group["averaged_at_hz"] == 25.0  # two rates: averaged at 25 Hz
    assert len(group["fc"]["omega"]) == 20 and len(r60["fc"]["omega"]) == 20
    # FC and the ARX model at c = 5 against the operator that flew, below 8 rad/s where the bins are dense
    # (14 bins). Measured, relative error |H/H_true - 1| (median / max, both files): ARX 1.8 % / 2.1 %; FC
    # 7.4 % / 12.1 %, the remnant's scatter at the bins (the same loop without remnant, at 100 Hz: 0.3 % / 1.0 %, as
    # docs/identification.md says for a tiny remnant). Bounds: the measured values plus ~1 point.
    from hoexp.reports.figures import _model

    for r in (r60, r120):
        w = np.asarray(r["fc"]["omega"])
        low = w < 8.0
        assert low.sum() == 14
        h_fc = np.array([complex(*z) for z in r["fc"]["H_pe"]])
        h_arx, _ = _model(r["selected"][2], 25.0).frequency_response(w)
        err_arx = np.abs(h_arx[low] / true_h_pe(w[low]) - 1)
        err_fc = np.abs(h_fc[low] / true_h_pe(w[low]) - 1)
        assert np.median(err_arx) < 0.025 and err_arx.max() < 0.03, err_arx
        assert np.median(err_fc) < 0.085 and err_fc.max() < 0.13, err_fc


def test_tables_beside_recordings(tmp_path, loop, mcap_report):
    """In a folder with recordings: an export X.csv beside X.mcap is left out, an unreadable table is
    skipped (not an error), a readable one is a run; a file named twice is one run."""
    import shutil

    rec = tmp_path / "rec"
    shutil.copytree(mcap_report.parent / "rec", rec)
    mcap = sorted(rec.rglob("measurement-01.mcap"))[0]
    (mcap.with_suffix(".csv")).write_text("t,u,e,x\n0,0,0,0\n")  # an export of that recording (too short to analyse)
    (rec / "notes.csv").write_text("date,who\n2026-12-01,me\n")
    table = write_csv(rec / "lab_b" / "S9" / "C3" / "run60.csv", *at(loop, 60.0), names=("time", "u", "e", "x"))
    result = analyze_paths([rec, table], tmp_path / "out", grid=SMALL, progress=False, log=None, client=Inline())
    assert not result["errors"], result["errors"]
    files = [r["file"] for r in result["runs"]]
    assert len(files) == 4 + 1 and files.count(str(table)) == 1
    assert not any(f.endswith("measurement-01.csv") for f in files)
    (why,) = [w for f, w in result["skipped"] if Path(f).name == "notes.csv"]
    assert "not analysed as a table beside recordings" in why and "no column 'u'" in why
    assert {(g["subject"], g["condition"]) for g in result["groups"]} >= {("S9", "C3"), ("1", "C0"), ("1", "C3")}


def test_missing_column_names_the_file_the_column_and_the_columns(tmp_path, loop):
    write_csv(tmp_path / "run60.csv", *at(loop, 60.0))
    res = hoexp_cli("analyze", "run60.csv", "--u", "stick", "--e", "error", "--x", "psi", "--out", "rep", cwd=tmp_path)
    assert res.returncode != 0
    assert "Traceback" not in res.stderr
    msg = res.stderr
    assert "run60.csv" in msg and "'psi'" in msg and "columns: time, stick, error, yaw" in msg, msg
    assert "no completed measurement runs" not in msg
    write_mat(tmp_path / "run120.mat", *at(loop, 120.0))
    res = hoexp_cli("analyze", "run120.mat", "--u", "joystick", "--e", "error", "--out", "rep", cwd=tmp_path)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert "run120.mat" in res.stderr and "'joystick'" in res.stderr and "stick" in res.stderr, res.stderr


def test_unknown_format_and_bad_cells_are_named(tmp_path, loop):
    (tmp_path / "run.xlsx").write_bytes(b"PK\x03\x04 not a table")
    res = hoexp_cli("analyze", "run.xlsx", "--out", "rep", cwd=tmp_path)
    assert res.returncode == ExitStatus.REFUSED and "Traceback" not in res.stderr
    assert "run.xlsx" in res.stderr and ".csv" in res.stderr and ".mat" in res.stderr and ".parquet" in res.stderr
    t, u, e, x = (s[:600] for s in at(loop, 60.0))
    path = write_csv(tmp_path / "bad.csv", t, u, e, x, names=("time", "u", "e", "x"), units=False)
    lines = path.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split(",")[2], "n/a")
    path.write_text("\n".join(lines) + "\n")
    res = hoexp_cli("analyze", "bad.csv", "--out", "rep", cwd=tmp_path)
    assert res.returncode == ExitStatus.REFUSED and "Traceback" not in res.stderr
    assert "bad.csv: line 11, column 'e': 'n/a' is not a number" in res.stderr, res.stderr


# ------------------------------------------------------------------------------------------
# formats, options and validation (in-process)


def test_parquet_without_x_identifies_the_error_response_only(tmp_path, loop):
    import pyarrow as pa
    import pyarrow.parquet as pq

    _, u, e, _ = at(loop, 120.0)
    table = pa.table({"u": u, "e": e})
    table = table.replace_schema_metadata(None).cast(
        pa.schema([pa.field("u", pa.float64(), metadata={"unit": "deg"}), pa.field("e", pa.float64())])
    )
    pq.write_table(table, tmp_path / "run.parquet")
    out = tmp_path / "report"
    result = analyze_paths(
        [tmp_path / "run.parquet"], out, progress=False, log=None, client=Inline(), tables=TableSpec(fs_hz=120.0)
    )
    assert not result["errors"] and len(result["runs"]) == 1 and len(result["groups"]) == 1
    run = result["runs"][0]
    assert run["source"]["inputs"] == ["e"] and run["source"]["units"]["u"] == "deg"
    assert run["n_models"] == 7 * 8 * 13  # the grid with n_bx = 0 only
    assert run["critical_c"] == 0 and not any(s["has_output_response"] for s in run["selected"])
    assert "fc" not in run
    assert layout(out) >= {"fig6a_output_response.png", "fig8b_critical_c.png", "runs.csv", "conditions.csv"}
    assert (
        out / "fig7_bode_run_run.png"
    ).stat().st_size > 10_000  # the file is its own group: subject = condition = stem


def test_parquet_needs_the_data_extra(tmp_path, monkeypatch):
    (tmp_path / "run.parquet").write_bytes(b"PAR1")
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(
        ForeignDataError, match=r"run.parquet: reading Parquet needs pyarrow.*pip install 'hoexp\[data\]'"
    ):
        load_run(tmp_path / "run.parquet", TableSpec(fs_hz=60.0))


def test_flat_forcing_list_is_split_into_target_and_disturbance_from_the_data(tmp_path, loop):
    path = write_csv(tmp_path / "run.csv", *at(loop, 120.0))
    freqs = ",".join(f"{w:.4f}" for w in sorted(TARGET + DISTURBANCE))  # rounded as a paper table would
    run = load_run(path, TableSpec(u="stick", e="error", x="yaw", forcing=parse_forcing(freqs)))
    assert run.n_target == tuple(s["n"] for s in PAPER["forcing"]["target"])
    assert run.n_disturbance == tuple(s["n"] for s in PAPER["forcing"]["disturbance"])
    assert run.n == 9830 and run.bin_deviation < 0.02  # 81.9167 s: 81.92 s is no whole number of 120 Hz samples
    # a plan file gives the forcing too
    plan_run = load_run(
        path, TableSpec(u="stick", e="error", x="yaw", forcing=parse_forcing(str(PLANS / "roggenkamper2016_yaw.yaml")))
    )
    assert plan_run.n_target == run.n_target and plan_run.n == run.n
    # frequencies that fit no window
    with pytest.raises(ForeignDataError, match="integer number of periods"):
        load_run(path, TableSpec(u="stick", e="error", x="yaw", forcing=parse_forcing("0.5,1.234567,2.71828,3.3")))
    with pytest.raises(ForeignDataError, match="need x"):
        load_run(path, TableSpec(u="stick", e="error", x=None, forcing=parse_forcing(freqs)))


def test_time_column_rules(tmp_path, loop):
    t, u, e, x = at(loop, 60.0)
    names = ("time", "u", "e", "x")
    # stamps rounded to ms (16.7 ms steps as 0.016/0.017): exactly 60 Hz, no jitter beyond the rounding
    run = load_run(write_csv(tmp_path / "ms.csv", t, u, e, x, names=names, decimals=3))
    assert run.fs_hz == 60.0 and run.jitter < 1e-6 and run.columns["time"] == "time" and run.has_x
    # 2 % jitter is refused, and the message says how much
    rng = np.random.default_rng(0)
    jittered = t + rng.uniform(-0.02, 0.02, t.size) / 60
    with pytest.raises(
        ForeignDataError,
        match=r"jit\.csv: the time column 'time' is not uniformly sampled: sample \d+ lies 2(\.\d)? % of a step",
    ):
        load_run(write_csv(tmp_path / "jit.csv", jittered, u, e, x, names=names, decimals=9))
    # 0.5 % is accepted and reported
    small = t + rng.uniform(-0.005, 0.005, t.size) / 60
    run = load_run(write_csv(tmp_path / "small.csv", small, u, e, x, names=names, decimals=9))
    assert 0.004 < run.jitter < 0.006 and run.fs_hz == 60.0  # the deviation from the best grid of the fitted rate
    back = t.copy()
    back[100] = back[99]
    with pytest.raises(ForeignDataError, match="does not increase at sample 100"):
        load_run(write_csv(tmp_path / "back.csv", back, u, e, x, names=names, decimals=9))
    # no time column and no --fs
    path = tmp_path / "notime.csv"
    path.write_text("u,e,x\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(u, e, x)) + "\n")
    with pytest.raises(
        ForeignDataError, match=r"notime.csv: no sample rate: give --fs HZ or --time COLUMN.*columns: u, e, x"
    ):
        load_run(path)
    assert load_run(path, TableSpec(fs_hz=60.0)).fs_hz == 60.0


def test_window_length_rate_and_value_checks(tmp_path, loop):
    t, u, e, x = at(loop, 60.0)
    names = ("time", "u", "e", "x")
    short = write_csv(tmp_path / "short.csv", t[:120], u[:120], e[:120], x[:120], names=names)
    with pytest.raises(
        ForeignDataError, match=r"short.csv: the window has 2 s .*needs at least 3.2 s \(80 samples at 25 Hz\)"
    ):
        load_run(short)
    bad = u.copy()
    bad[777] = np.nan
    path = tmp_path / "nan.mat"
    scipy.io.savemat(path, {"t": t, "u": bad, "e": e, "x": x})
    with pytest.raises(
        ForeignDataError,
        match=r"nan.mat: column 'u' \(u\) has 1 missing or non-finite value\(s\), the first at sample 777",
    ):
        load_run(path)
    with pytest.raises(ForeignDataError, match="below the identification rate 25 Hz"):
        load_run(write_csv(tmp_path / "slow.csv", t[::3], u[::3], e[::3], x[::3], names=names))
    # a float rate: 59.94 Hz (the same samples, labelled so) is resampled by 1250/2997
    run = load_run(write_csv(tmp_path / "ntsc.csv", t, u, e, x, names=names), TableSpec(fs_hz=59.94))
    assert run.fs_hz == 59.94 and run.describe()["resampling"]["up"] == 1250
    # an explicit window: the last 40 s, or from --start-s
    run = load_run(tmp_path / "ntsc.csv", TableSpec(fs_hz=60.0, window_s=40.0))
    assert run.n == 2400 and run.t0_s == pytest.approx(50.0)
    run = load_run(tmp_path / "ntsc.csv", TableSpec(fs_hz=60.0, window_s=40.0, start_s=10.0))
    assert run.t0_s == pytest.approx(10.0) and run.n == 2400
    with pytest.raises(ForeignDataError, match="does not fit"):
        load_run(tmp_path / "ntsc.csv", TableSpec(fs_hz=60.0, window_s=100.0))


def test_mat_variables_structs_and_missing_names(tmp_path, loop):
    t, u, e, x = at(loop, 120.0)
    path = write_mat(tmp_path / "s.mat", t, u, e, x, struct=True)
    run = load_run(path, TableSpec(u="stick", e="run.error", x="yaw", time="time"))
    assert run.fs_hz == 120.0 and run.columns == {"u": "stick", "e": "run.error", "x": "yaw", "time": "time"}
    with pytest.raises(
        ForeignDataError,
        match=r"s.mat: no column 'Stick' in this MAT file \(did you mean 'run.stick'\?.*columns: run.time, run.stick",
    ):
        load_run(path, TableSpec(u="Stick", e="error", time="time"))
    scipy.io.savemat(tmp_path / "m.mat", {"data": np.c_[t, u, e, x], "fs": 120.0})
    with pytest.raises(
        ForeignDataError, match=r"m.mat: variable 'data' is a 10800 x 4 matrix; give each signal as a vector"
    ):
        load_run(tmp_path / "m.mat", TableSpec(u="data", e="data", fs_hz=120.0))


def test_group_names_follow_the_folders(tmp_path):
    root = tmp_path / "lab"
    assert group_names(root / "S1" / "C3" / "run1.csv", root) == ("S1", "C3", "run1")
    assert group_names(root / "x" / "S1" / "C3" / "run1.csv", root) == ("S1", "C3", "run1")
    assert group_names(root / "C3" / "run1.csv", root) == ("lab", "C3", "run1")
    assert group_names(root / "run1.csv", root) == ("run1", "run1", "run1")
    assert group_names(root / "run1.csv", None) == ("run1", "run1", "run1")
    assert group_names(root / "C3" / "run1.csv", root, TableSpec(subject="P7")) == ("P7", "C3", "run1")
    assert group_names(root / "run1.csv", None, TableSpec(subject="P7", condition="C0")) == ("P7", "C0", "run1")


def test_a_table_larger_than_the_limit_is_refused_before_reading(tmp_path):
    from hoexp.exchange.tables import MAX_TABLE_BYTES, read_columns

    big = tmp_path / "run.csv"
    with open(big, "wb") as fh:  # sparse: the size is what counts, nothing is read
        fh.write(b"u,e,x\n")
        fh.truncate(MAX_TABLE_BYTES + 1)
    with pytest.raises(ForeignDataError, match=r"run.csv: 512 MiB, more than the 512 MiB a table may have"):
        read_columns(big, ["u", "e"])


def test_runs_out_of_phase_with_the_forcing_are_not_averaged(tmp_path, loop):
    """Two files whose windows (at the end of the data) start at different points of the forcing:
    averaging them sample by sample would cancel part of the forcing response (review of issue 13)."""
    t, u, e, x = at(loop, 60.0)
    keep = len(t) - 120  # the second file ends 2 s earlier, so its window starts 2 s earlier
    write_csv(tmp_path / "data" / "S1" / "C3" / "a.csv", t, u, e, x)
    write_csv(tmp_path / "data" / "S1" / "C3" / "b.csv", t[:keep], u[:keep], e[:keep], x[:keep])
    args = ["analyze", "data", "--u", "stick", "--e", "error", "--x", "yaw", "--time", "time", "--window-s", "60"]
    res = hoexp_cli(*args, "--out", tmp_path / "report", "--no-progress", cwd=tmp_path)
    text = res.stdout + res.stderr
    assert res.returncode != 0 and "Traceback" not in text, text
    assert "cannot be averaged sample by sample: their targets e + x differ by" in text, text
    assert "a.csv" in text and "b.csv" in text and "--start-s" in text
