"""The pure parts of benchmarks/run.py: results.md written and read back, and the regression verdict.

No timing here: the benchmarks themselves run only from benchmarks/run.py.
"""

import datetime as dt
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import harness  # noqa: E402
from harness import Result  # noqa: E402

RESULTS = [
    Result("tick", 27.93, "us/tick", 121.4, 4.347, "paper C3"),
    Result("identify", 0.1403, "s/dataset", 37.12, 264.6),
    Result("realtime", 0.36, "ms p99 late", 0.12, 1.0),
]


def _written(tmp_path, *sections):
    path = tmp_path / "results.md"
    for s in sections:
        harness.append_section(path, s)
    return path


def test_results_file_round_trip(tmp_path):
    path = _written(
        tmp_path,
        harness.format_section(RESULTS, "before issue 24", ["machine: X, 2 cores"], dt.date(2026, 12, 18)),
    )
    text = path.read_text()
    assert text.startswith("# Benchmark results")
    assert "## 2026-12-18 — before issue 24" in text
    (sec,) = harness.parse_results(text)
    assert sec.title == "2026-12-18 — before issue 24"
    assert sec.notes == ["machine: X, 2 cores"]
    assert list(sec.rows) == ["tick", "identify", "realtime"]
    assert sec.rows["tick"] == dict(benchmark="tick", value="27.9", unit="us/tick", reference="121", ratio="4.35")
    assert float(sec.rows["identify"]["ratio"]) == pytest.approx(265, rel=1e-12)


def test_newest_section_wins_per_benchmark(tmp_path):
    old = harness.format_section(RESULTS, "release 0.1", [], dt.date(2026, 12, 1))
    new = harness.format_section([Result("tick", 20.0, "us/tick", 120.0, 6.0)], "", [], dt.date(2026, 12, 20))
    sections = harness.parse_results(_written(tmp_path, old, new).read_text())
    assert [s.title for s in sections] == ["2026-12-01 — release 0.1", "2026-12-20"]
    assert harness.newest_ratio(sections, "tick") == (6.0, "2026-12-20")
    assert harness.newest_ratio(sections, "identify") == (265.0, "2026-12-01 — release 0.1")  # only in the old one
    assert harness.newest_ratio(sections, "fit") is None


def test_append_keeps_earlier_sections(tmp_path):
    path = _written(tmp_path, harness.format_section(RESULTS[:1], "a", [], dt.date(2026, 1, 1)))
    harness.append_section(path, harness.format_section(RESULTS[1:2], "b", [], dt.date(2026, 1, 2)))
    assert [s.title for s in harness.parse_results(path.read_text())] == ["2026-01-01 — a", "2026-01-02 — b"]
    assert path.read_text().count("# Benchmark results") == 1


@pytest.mark.parametrize(
    "below, fails",
    [(0.31, True), (0.29, False), (0.30, False), (0.0, False), (-0.5, False), (0.999, True)],
)
def test_regression_threshold(below, fails):
    recorded = 4.35
    assert harness.is_regression(recorded * (1 - below), recorded) is fails


def test_regressions_name_the_benchmark_and_the_drop(tmp_path):
    sections = harness.parse_results(
        _written(tmp_path, harness.format_section(RESULTS, "before", [], dt.date(2026, 12, 18))).read_text()
    )
    now = [
        Result("tick", 40.0, "us/tick", 121.4, 4.35 * 0.69),  # 31 % below: fails
        Result("identify", 0.2, "s/dataset", 37.1, 265 * 0.71),  # 29 % below: passes
        Result("fit", 0.3, "s/run", 0.05, 0.1),  # never recorded: no verdict
    ]
    (line,) = harness.regressions(now, sections)
    assert line.startswith("REGRESSION: tick ratio 3 is 31 % below the recorded 4.35")
    assert harness.regressions(now, []) == []
    table = harness.table(now, sections)
    assert "-31 %" in table and "-29 %" in table and table.splitlines()[0].split()[:5] == list(harness.COLUMNS)


def test_bad_results_file_is_a_clear_error():
    with pytest.raises(ValueError, match="line 4: ratio 'fast' is not a number"):
        harness.parse_results(
            "## 2026-12-18\n\n| benchmark | value | unit | reference | ratio |\n| tick | 1 | us | 2 | fast |\n"
        )
    with pytest.raises(ValueError, match="3 cells, expected 5"):
        harness.parse_results("## x\n| tick | 1 | 2 |\n")


def test_machine_names_cpu_cores_and_python():
    text = harness.machine()
    assert "cores" in text and "Python 3." in text


def _section(tmp_path, cpu, ratio, day):
    notes = [f"machine: {cpu}, 2 cores, Linux 6.1.0, Python 3.11.7"]
    return harness.format_section(
        [Result("identify", 0.2, "s/dataset", 15.0, ratio)], "", notes, dt.date(2026, 12, day)
    )


def test_only_a_record_of_the_same_machine_gives_a_verdict(tmp_path):
    zen3 = "AMD EPYC (family 25, model 1, AVX2)"
    zen1 = "AMD EPYC (family 23, model 1, AVX2)"
    sections = harness.parse_results(
        _written(tmp_path, _section(tmp_path, zen3, 80.0, 20), _section(tmp_path, zen1, 40.0, 21)).read_text()
    )
    assert [s.machine for s in sections] == [f"{zen3}, 2 cores", f"{zen1}, 2 cores"]
    now = [Result("identify", 0.6, "s/dataset", 22.0, 37.0)]  # 7.5 % below zen1's, 54 % below zen3's
    here_zen1 = f"{zen1}, 2 cores, Linux 6.18.0, Python 3.11.9"  # another kernel and Python: same machine
    assert harness.newest_ratio(sections, "identify", here_zen1) == (40.0, "2026-12-21")
    assert harness.regressions(now, sections, machine=here_zen1) == []
    (line,) = harness.regressions(now, sections, machine=f"{zen3}, 2 cores, Linux 6.1.0, Python 3.11.7")
    assert "54 % below the recorded 80 (2026-12-20)" in line
    assert harness.regressions(now, sections, machine="Intel Xeon (family 6, model 85, AVX-512), 2 cores") == []
    assert harness.newest_ratio(sections, "identify", f"{zen1}, 4 cores") is None  # core count differs
    assert harness.newest_ratio(sections, "identify") == (40.0, "2026-12-21")  # no machine given: any machine
    assert "-7 %" in harness.table(now, sections, here_zen1)


def test_machine_key_keeps_cpu_and_cores_only():
    assert harness.machine_key(" AMD EPYC (family 23, model 1, AVX2), 2 cores, Linux 6.18, Python 3.11.7") == (
        "AMD EPYC (family 23, model 1, AVX2), 2 cores"
    )
    assert harness.machine_key("X") == "X"


def test_machine_tells_cpu_generations_apart():
    cpuinfo = Path("/proc/cpuinfo")  # read here independently of harness: the first processor's block
    first = cpuinfo.read_text().split("\n\n")[0].splitlines() if cpuinfo.exists() else []
    fields = {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in first)}
    text = harness.machine()
    if "cpu family" in fields:
        assert f"(family {fields['cpu family']}, model {fields['model']}, " in text
    assert text.startswith(fields.get("model name", ""))
