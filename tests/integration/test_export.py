"""``hoexp export`` end to end: a real smoke session exported by the real command to CSV, MAT and
Parquet, read back with the stdlib csv module, scipy.io.loadmat, pyarrow and pandas and compared
exactly against ``read_run``; refusal to overwrite; an unreadable file."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hoexp.errors import ExitStatus
from hoexp.exchange.export import INDEX_COLUMNS
from hoexp.recording import read_run
from hoexp.sim.signals import SIGNALS, TICK_FIELDS

pytestmark = pytest.mark.timeout(300)


def hoexp(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hoexp", *map(str, args)], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from hoexp.experiment.headless import headless_session

    root = tmp_path_factory.mktemp("recordings")
    headless_session("smoke", "1", str(root), log=lambda s: None)
    return root / "smoke" / "1"


@pytest.fixture(scope="module")
def exported(session, tmp_path_factory):
    """The session folder exported once per format by the real CLI: {fmt: out folder}."""
    out = {}
    for fmt in ("csv", "mat", "parquet"):
        folder = tmp_path_factory.mktemp("export") / fmt
        proc = hoexp("export", session, "--format", fmt, "--out", folder)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "6 run(s) exported" in proc.stdout, proc.stdout
        out[fmt] = folder
    return out


def read_index_csv(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def runs_of(folder: Path):
    """(index row, the run read from its source) for every row of index.csv."""
    return [(row, read_run(row["source"])) for row in read_index_csv(folder / "index.csv")]


def test_session_exports_one_file_per_run_mirroring_the_folders(session, exported):
    sources = sorted(p.relative_to(session).with_suffix("") for p in session.rglob("*.mcap"))
    assert len(sources) == 6
    for fmt, folder in exported.items():
        rows = read_index_csv(folder / "index.csv")
        assert [r["file"] for r in rows] == [f"{s.as_posix()}.{fmt}" for s in sources]
        assert [Path(r["source"]) for r in rows] == [(session / s).with_suffix(".mcap") for s in sources]
        tables = sorted(p.relative_to(folder).as_posix() for p in folder.rglob(f"*.{fmt}"))
        assert tables == sorted([r["file"] for r in rows] + ([f"index.{fmt}"] if fmt != "csv" else ["index.csv"]))
        assert not list(folder.rglob(".*partial"))


def plain(value):
    """A value loaded by scipy.io.loadmat(simplify_cells=True) as plain Python (empty -> "")."""
    if isinstance(value, np.ndarray):
        return "" if value.size == 0 else [plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


def as_mat(value):
    """What a value becomes in MATLAB: null and an empty list are empty matrices ("" after plain)."""
    if value is None or value == []:
        return ""
    if isinstance(value, dict):
        return {k: as_mat(v) for k, v in value.items()}
    if isinstance(value, list):
        return [as_mat(v) for v in value]
    return value


def test_csv_reads_back_exactly(exported):
    for row, run in runs_of(exported["csv"]):
        path = exported["csv"] / row["file"]
        with open(path, encoding="utf-8", newline="") as fh:
            header, *body = list(csv.reader(fh))
        assert header == list(TICK_FIELDS)
        assert len(body) == run.n_ticks
        cols = list(zip(*body))
        for name, text in zip(header, cols):
            want = run.signals[name]
            if name == "k":
                got = np.array([int(v) for v in text], dtype=np.int64)
            elif name == "in_window":
                assert set(text) <= {"0", "1"}
                got = np.array([v == "1" for v in text])
            else:
                got = np.array([float(v) for v in text])
                assert np.array_equal(got.view(np.int64), want.view(np.int64)), name  # bit for bit
            np.testing.assert_array_equal(got, want)
        meta = json.loads(path.with_name(path.stem + ".meta.json").read_text(encoding="utf-8"))
        assert meta["metadata"] == run.metadata
        assert meta["events"] == run.events
        assert meta["columns"] == list(TICK_FIELDS)
        assert meta["units"] == {n: s.unit for n, s in SIGNALS.items()}
        assert meta["dtypes"]["k"] == "int64" and meta["dtypes"]["in_window"] == "bool"
        assert meta["tick_rate_hz"] == run.tick_rate_hz == 100.0
        assert meta["start_time_ns"] == run.start_time_ns
        assert (meta["complete"], meta["recovered"], meta["n_ticks"]) == (run.complete, run.recovered, run.n_ticks)


def test_mat_reads_back_exactly_with_scipy(exported):
    from scipy.io import loadmat

    for row, run in runs_of(exported["mat"]):
        mat = loadmat(exported["mat"] / row["file"], simplify_cells=True)
        assert list(mat["signals"]) == list(TICK_FIELDS)
        for name, want in run.signals.items():
            got = mat["signals"][name]
            assert got.shape == want.shape, name
            if name == "in_window":  # written as MATLAB logical; scipy reads logical as uint8
                assert got.dtype == np.uint8
                got = got.astype(bool)
            else:
                assert got.dtype == want.dtype, name
            np.testing.assert_array_equal(got, want)
            if want.dtype.kind == "f":
                assert np.array_equal(got.view(np.int64), want.view(np.int64)), name
        assert mat["units"] == {n: s.unit for n, s in SIGNALS.items()}
        assert mat["labels"]["e"] == SIGNALS["e"].label
        assert mat["fs_hz"] == run.tick_rate_hz
        md = plain(mat["metadata"])
        assert md == run.metadata
        assert md["plan_yaml"] == run.metadata["plan_yaml"] and "\n" in md["plan_yaml"]
        raw = loadmat(exported["mat"] / row["file"])["metadata"][0, 0]
        assert raw["seed"].dtype == np.int64  # a 64-bit seed is kept exact
        assert raw["run_index"].dtype == np.float64  # small integers are doubles
        assert plain(mat["events"]) == as_mat(run.events)  # run_end's quality has nulls and empty lists
        rec = mat["recording"]
        assert (bool(rec["complete"]), bool(rec["recovered"]), rec["n_ticks"]) == (True, False, run.n_ticks)
        assert rec["start_time_ns"] == run.start_time_ns and list(rec["columns"]) == list(TICK_FIELDS)


def test_parquet_reads_back_exactly_with_pyarrow(exported):
    import pyarrow as pa
    import pyarrow.parquet as pq

    for row, run in runs_of(exported["parquet"]):
        table = pq.read_table(exported["parquet"] / row["file"])
        assert table.column_names == list(TICK_FIELDS)
        assert table.schema.field("k").type == pa.int64()
        assert table.schema.field("in_window").type == pa.bool_()
        assert table.schema.field("x").type == pa.float64()
        for name, want in run.signals.items():
            got = table.column(name).to_numpy()
            assert got.dtype == want.dtype, name
            np.testing.assert_array_equal(got, want)
            if want.dtype.kind == "f":
                assert np.array_equal(got.view(np.int64), want.view(np.int64)), name
            field_meta = table.schema.field(name).metadata
            assert field_meta[b"unit"].decode() == SIGNALS[name].unit
        meta = json.loads(table.schema.metadata[b"hoexp"])
        assert meta["metadata"] == run.metadata and meta["events"] == run.events
        assert meta["units"]["x_dot"] == "deg/s"


def test_pandas_reads_csv_and_parquet_exactly(exported):
    """pandas (in the lock with the 'stats' part) reads every run's CSV and Parquet table and both index tables
    back bit for bit: the columns in order, the dtypes, every value."""
    import pandas as pd

    pairs = runs_of(exported["csv"])
    assert len(pairs) == 6
    for row, run in pairs:
        frames = {
            "csv": pd.read_csv(exported["csv"] / row["file"]),
            "parquet": pd.read_parquet(exported["parquet"] / row["file"].replace(".csv", ".parquet")),
        }
        for fmt, df in frames.items():
            assert list(df.columns) == list(TICK_FIELDS), fmt
            assert len(df) == run.n_ticks, fmt
            for name, want in run.signals.items():
                got = df[name].to_numpy()
                if fmt == "csv" and name == "in_window":
                    assert set(np.unique(got)) <= {0, 1}, fmt
                    got = got.astype(bool)  # CSV holds 0/1
                assert got.dtype == want.dtype, (fmt, name, got.dtype)
                np.testing.assert_array_equal(got, want, err_msg=f"{fmt} {row['file']} {name}")
                if want.dtype.kind == "f":
                    assert np.array_equal(got.view(np.int64), want.view(np.int64)), (fmt, name)  # bit for bit
    index_csv = pd.read_csv(exported["csv"] / "index.csv", keep_default_na=False, dtype=str)
    index_parquet = pd.read_parquet(exported["parquet"] / "index.parquet")
    assert list(index_csv.columns) == list(index_parquet.columns) == list(INDEX_COLUMNS)
    assert index_csv.to_dict("records") == [row for row, _ in pairs]
    assert list(index_parquet["file"]) == [row["file"].replace(".csv", ".parquet") for row, _ in pairs]
    assert list(index_parquet["n_ticks"]) == [run.n_ticks for _, run in pairs]
    assert list(index_parquet["rms_e_deg"]) == [run.end_event["rms_e_deg"] for _, run in pairs]
    assert list(index_parquet["run_id"]) == [run.metadata["run_id"] for _, run in pairs]


def test_index_tables_agree_with_the_runs(exported):
    import pyarrow.parquet as pq
    from scipy.io import loadmat

    for fmt, folder in exported.items():
        pairs = runs_of(folder)
        assert len(pairs) == 6
        for row, run in pairs:
            assert list(row) == list(INDEX_COLUMNS)
            md, end = run.metadata, run.end_event
            assert (row["plan_name"], row["subject"], row["condition"], row["run_id"]) == (
                md["plan_name"],
                md["subject"],
                md["condition"],
                md["run_id"],
            )
            assert row["plan_sha256"] == md["plan_sha256"] and row["run_kind"] == md["run_kind"]
            assert int(row["run_index"]) == md["run_index"] and row["attempt"] == "1"
            assert row["status"] == end["status"] == "completed" and row["reason"] == ""
            assert float(row["rms_e_deg"]) == end["rms_e_deg"]
            assert int(row["n_ticks"]) == run.n_ticks and float(row["tick_rate_hz"]) == 100.0
            assert row["start_time_iso"] == md["start_time_iso"]
            assert (row["complete"], row["recovered"]) == ("1", "0")
            assert row["software_version"] == md["software_version"]
        csv_rows = [r for r, _ in pairs]
        if fmt == "parquet":
            typed = pq.read_table(folder / "index.parquet").to_pylist()
        elif fmt == "mat":
            index = loadmat(folder / "index.mat", simplify_cells=True)["index"]
            typed = [{k: plain(index[k][i]) for k in INDEX_COLUMNS} for i in range(6)]
        else:
            continue
        assert [list(r) for r in typed] == [list(INDEX_COLUMNS)] * 6
        for text, value in zip(csv_rows, typed):
            assert value["file"] == text["file"] and value["source"] == text["source"]
            assert value["n_ticks"] == int(text["n_ticks"]) and value["rms_e_deg"] == float(text["rms_e_deg"])
            assert bool(value["complete"]) is True and bool(value["recovered"]) is False
            assert value["subject"] == "1" and value["reason"] == ""


def test_refuses_to_overwrite_and_names_the_file(session, exported):
    folder = exported["mat"]
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    proc = hoexp("export", session, "--format", "mat", "--out", folder)
    assert proc.returncode == ExitStatus.REFUSED, proc.stdout + proc.stderr
    assert "never overwrites" in proc.stderr and str(folder) in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    # one existing file anywhere in the plan is enough: nothing is written, the file is kept
    other = folder.parent / "again"
    target = other / "C3" / "training-01.csv"
    target.parent.mkdir(parents=True)
    target.write_text("mine\n")
    proc = hoexp("export", session, "--format", "csv", "--out", other)
    assert proc.returncode == ExitStatus.REFUSED and f"{target} exists" in proc.stderr, proc.stderr
    assert target.read_text() == "mine\n" and sorted(p.name for p in other.rglob("*")) == ["C3", "training-01.csv"]


def test_unreadable_files_are_named_and_the_others_exported(session, tmp_path):
    copy = tmp_path / "s1"
    shutil.copytree(session, copy)
    (copy / "C0" / "garbage.mcap").write_bytes(b"not an mcap file at all" * 10)
    (copy / "C0" / "empty.mcap").write_bytes(b"")
    whole = (copy / "C3" / "measurement-02.mcap").read_bytes()
    (copy / "C3" / "killed.mcap").write_bytes(whole[: len(whole) // 2])  # a writer killed mid-run
    out = tmp_path / "out"
    proc = hoexp("export", copy, "--format", "csv", "--out", out)
    assert proc.returncode == ExitStatus.PARTIAL, proc.stdout + proc.stderr
    log = proc.stdout + proc.stderr
    assert "Traceback" not in log
    assert "2 of 9 recording(s) could not be read" in proc.stderr
    assert str(copy / "C0" / "garbage.mcap") in proc.stderr and str(copy / "C0" / "empty.mcap") in proc.stderr
    assert "not exported: " + str(copy / "C0" / "garbage.mcap") + " is not an MCAP file" in proc.stderr
    assert "C0/garbage.csv: not exported (the recording cannot be read)" in proc.stdout
    rows = read_index_csv(out / "index.csv")
    assert len(rows) == 7 and not (out / "C0" / "garbage.csv").exists()
    killed = next(r for r in rows if r["file"] == "C3/killed.csv")
    assert (killed["complete"], killed["recovered"], killed["status"]) == ("0", "1", "")
    run = read_run(copy / "C3" / "killed.mcap")
    assert 0 < run.n_ticks < 2248 and int(killed["n_ticks"]) == run.n_ticks
    assert "recovered, not complete" in proc.stdout


def test_single_file_and_missing_path(session, tmp_path):
    proc = hoexp("export", session / "C0" / "measurement-01.mcap", "--format", "parquet", "--out", tmp_path / "one")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == [
        "index.csv",
        "index.parquet",
        "measurement-01.parquet",
    ]
    proc = hoexp("export", tmp_path / "nope", "--format", "csv", "--out", tmp_path / "x")
    assert proc.returncode == ExitStatus.REFUSED and "does not exist" in proc.stderr and "Traceback" not in proc.stderr
    (tmp_path / "empty_dir").mkdir()
    proc = hoexp("export", tmp_path / "empty_dir", "--format", "csv", "--out", tmp_path / "x")
    assert proc.returncode == ExitStatus.REFUSED and "no recordings" in proc.stderr, proc.stderr
    assert not (tmp_path / "x").exists()


def test_parquet_without_pyarrow_names_the_extra(session, tmp_path):
    code = (
        "import sys; sys.modules['pyarrow'] = None\n"  # as if pyarrow were not installed
        "from hoexp.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    args = [str(session), "--out", str(tmp_path / "x")]
    proc = subprocess.run(
        [sys.executable, "-c", code, "export", *args, "--format", "parquet"], capture_output=True, text=True
    )
    assert proc.returncode == ExitStatus.REFUSED, proc.stderr
    assert proc.stderr.strip() == (
        "hoexp: error: `hoexp export --format parquet` needs the optional part 'data' (pyarrow is not "
        "installed): pip install 'hoexp[data]'"
    )
    assert not (tmp_path / "x").exists()
    proc = subprocess.run(
        [sys.executable, "-c", code, "export", *args, "--format", "mat"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr  # CSV and MAT need only the core


def test_help_describes_every_option():
    proc = hoexp("export", "--help")
    assert proc.returncode == 0
    for text in ("RUN_OR_FOLDER", "--format", "{csv,mat,parquet}", "--out DIR", "never overwritten", "'data' extra"):
        assert text in proc.stdout, text
    assert "export" in hoexp("--help").stdout


def test_analyze_does_not_take_an_export_for_foreign_tables(session, exported, tmp_path):
    """An export holds the whole run (run-in included) and every run of the session: `hoexp analyze`
    on it names each file as an export of its recording instead of identifying it (review of 13)."""
    from hoexp.exchange.recognise import export_source

    for fmt, folder in exported.items():
        tables = sorted(p for p in folder.rglob("*") if p.suffix in (".csv", ".mat", ".parquet"))
        assert tables and all(export_source(p) for p in tables), (fmt, [p for p in tables if not export_source(p)])
        proc = hoexp("analyze", folder, "--out", tmp_path / f"report-{fmt}")
        text = proc.stdout + proc.stderr
        assert proc.returncode != 0 and "Traceback" not in text, text
        assert "no completed measurement runs" in text and "`hoexp export` of" in text, text
        for table in tables:  # each named with what it is an export of
            if table.stem == "index":
                what = "the recordings it lists"
            elif fmt == "mat":  # the path is inside the file, in a cell of `recording`
                what = f"the recording named in {table.name}'s `recording.source`"
            else:
                what = str((session / table.relative_to(folder)).with_suffix(".mcap"))
            assert f"  {table}: a `hoexp export` of {what}: analyse the recording (.mcap) itself" in text, (table, text)
