"""Plans are bounded: sizes, durations, rates and counts have an allowed range that the error
names, and YAML cannot blow up (aliases, nesting, length) — each probe of issue 12 as a test."""

import io
import json
import resource
import time
from contextlib import redirect_stderr

import pytest
import yaml
from conftest import PLANS
from support import record_timing

from hoexp.errors import ExitStatus, PlanError
from hoexp.plan import parse_plan

SMOKE = yaml.safe_load((PLANS / "smoke.yaml").read_text())


def _with(path: str, value):
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    node = data
    *parents, leaf = path.split("/")
    for p in parents:
        node = node[p]
    node[leaf] = value
    return json.dumps(data)  # JSON is YAML, and fast to write for the big probes


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        ("timing/measurement_window_s", 1e7, ["timing.measurement_window_s", "less than or equal to 600"]),
        ("timing/run_in_s", 1e7, ["timing.run_in_s", "less than or equal to 120"]),
        ("timing/tick_rate_hz", 1e6, ["timing.tick_rate_hz", "less than or equal to 1000"]),
        ("timing/tick_rate_hz", 1.0, ["timing.tick_rate_hz", "greater than or equal to 10"]),
        ("training/max_runs", 10**6, ["training.max_runs", "less than or equal to 50"]),
        ("analysis/c_values", [1.0] * 101, ["analysis.c_values", "at most 100"]),
    ],
)
def test_out_of_range_values_name_field_and_range(path, value, expected):
    with pytest.raises(PlanError) as info:
        parse_plan(_with(path, value), source="p.yaml")
    for text in ["p.yaml", *expected]:
        assert text in str(info.value)


def test_too_many_sines_is_refused_quickly():
    sine = SMOKE["forcing"]["target"][0]
    with pytest.raises(PlanError, match=r"forcing.target.*at most 50"):
        parse_plan(_with("forcing/target", [dict(sine, n=i + 1) for i in range(100)]), source="p.yaml")
    t0 = time.perf_counter()  # 1e5 sines (was: 14.6 TiB asked for later): refused by the plan's size
    with pytest.raises(PlanError, match="too long for a plan"):
        parse_plan(_with("forcing/target", [dict(sine, n=i + 1) for i in range(100_000)]), source="p.yaml")
    record_timing("plan_of_1e5_sines_refused_s", time.perf_counter() - t0, 60.0)


def test_a_huge_grid_is_refused():
    grid = {k: [0, 30] for k in ("n_a", "n_be", "n_ke", "n_bx", "n_kx")}
    with pytest.raises(PlanError, match="order combinations; at most 1,000,000"):
        parse_plan(_with("analysis/grid", grid), source="p.yaml")


def _bomb(levels: int) -> str:
    names = [f"l{i}" for i in range(levels + 1)]
    text = f"{names[0]}: &{names[0]} [1, 2, 3, 4, 5, 6, 7, 8, 9]\n"
    for prev, cur in zip(names, names[1:]):
        text += f"{cur}: &{cur} [{', '.join([f'*{prev}'] * 9)}]\n"
    return text


@pytest.mark.parametrize("levels", [8, 9])
def test_alias_bomb_is_refused_in_bounded_memory(levels):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(PlanError, match="alias bomb"):
        parse_plan(_bomb(levels), source="bomb.yaml")
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mib < 100  # was 1.4 GB (8 levels) and 7.5 GB (9) before the schema saw it


def test_deep_nesting_is_a_plan_error_not_a_recursion_error():
    with pytest.raises(PlanError, match="nested deeper than 32 levels"):
        parse_plan("name: x\nconditions: " + "[" * 1000 + "]" * 1000, source="deep.yaml")


def test_a_huge_file_is_refused_before_parsing():
    with pytest.raises(PlanError, match="too long for a plan"):
        parse_plan("a: 1\n" * 300_000, source="big.yaml")


def test_the_shipped_plans_stay_inside_the_bounds():
    for name in ("smoke", "roggenkamper2016_yaw"):
        parse_plan((PLANS / f"{name}.yaml").read_text(), source=name)


def test_unreachable_f_n_is_one_line(tmp_path):
    from hoexp.cli import main

    err = io.StringIO()
    with redirect_stderr(err):
        status = main(
            ["session", "smoke", "--subject", "1", "--f-n", "0.6", "--no-announce", "--recordings", str(tmp_path)]
        )
    assert status == ExitStatus.REFUSED
    message = err.getvalue().strip()
    assert message.startswith("hoexp: error: --f-n 0.6: F_n = 0.6 cannot be reached") and "\n" not in message
