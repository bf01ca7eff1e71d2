"""Plan loading and validation: the shipped plans, and one clear message for each bad plan."""

import math

import pytest
import yaml
from conftest import PLANS

from hoexp.errors import PlanError
from hoexp.plan import load_plan, parse_plan
from hoexp.plan.design import carryover_counts, is_latin_square, latin_square_problems, williams_design


def test_paper_plan_holds_tables_1_to_4(paper_plan):
    p = paper_plan
    assert list(p.conditions) == ["C0", "C1", "C2", "C3", "P0"]
    assert p.conditions["C1"].motion.k_mf == 0.5 and p.conditions["C1"].motion.break_frequency_rad_s == 0.5
    assert p.conditions["C3"].motion.omega_mf_rad_s == 0.0 and p.conditions["P0"].display == "pursuit"
    # Table 2: frequencies are n * 2 pi / 81.92 to the table's three decimals.
    for s in p.forcing.disturbance + p.forcing.target:
        assert abs(s.n * 2 * math.pi / 81.92 - s.omega_rad_s) < 1e-3
    assert [s.n for s in p.forcing.disturbance] == [5, 11, 23, 37, 51, 71, 101, 137, 171, 226]
    assert [s.n for s in p.forcing.target] == [6, 13, 27, 41, 53, 73, 103, 139, 194, 229]
    assert p.condition_order("3") == ["C1", "C0", "C2", "C3", "P0"]  # Table 3
    assert p.simulated_pilot.parameters["C2"].tau_x_s == 0.1072  # Table 4
    assert p.timing.n_window == 8192 and p.timing.n_run_in == 800


def test_smoke_plan_pilot_rows_equal_the_paper_plan(paper_plan, smoke_plan):
    for c in smoke_plan.conditions:
        assert smoke_plan.simulated_pilot.parameters[c] == paper_plan.simulated_pilot.parameters[c]
        assert smoke_plan.conditions[c].motion == paper_plan.conditions[c].motion


def _mutated(**changes):
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    for path, value in changes.items():
        node = data
        keys = path.split("/")
        for key in keys[:-1]:
            node = node[int(key)] if isinstance(node, list) else node[key]
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return yaml.safe_dump(data)


@pytest.mark.parametrize(
    "path,value,expect",
    [
        ("conditions/C0/display", "sideways", ["conditions.C0.display", "sideways", "compensatory", "pursuit"]),
        ("conditions/C3/motion/k_mf", -1.0, ["conditions.C3.motion.k_mf", "-1.0", "greater than or equal to 0"]),
        ("forcing/target/0/n", 1, ["share", "n = [1]"]),
        ("forcing/target/1/n", 2.5, ["forcing.target[1].n", "2.5", "integer"]),
        ("forcing/target/1/omega_rad_s", 1.0, ["forcing.target[1].omega_rad_s = 1.0", "n * 2 pi / T_m"]),
        ("design/latin_square", [["C0", "C3"], ["C0", "C3"]], ["latin_square", "position 1 has C0 more than once"]),
        ("design/subjects", ["../etc"], ["design.subjects[0]", "'../etc'", "pattern"]),
        ("timing/fade_in_s", 9.0, ["fade_in_s = 9.0", "must not exceed run_in_s"]),
        ("timing/measurement_window_s", 20.485, ["measurement_window_s = 20.485", "whole number of ticks"]),
        ("training/max_runs", 0, ["max_runs = 0 must be >= min_runs = 1"]),
        ("stick/limt_deg", 15, ["stick.limt_deg", "unknown field"]),
        ("simulated_pilot/remnant/f_n", 1.5, ["simulated_pilot.remnant.f_n", "1.5", "less than 1"]),
    ],
)
def test_bad_plan_names_file_field_value_and_rule(tmp_path, path, value, expect):
    f = tmp_path / "bad_plan.yaml"
    f.write_text(_mutated(**{path: value}))
    with pytest.raises(PlanError) as err:
        load_plan(f)
    msg = str(err.value)
    assert str(f) in msg
    for part in expect:
        assert part in msg, (part, msg)


def test_missing_pilot_parameters_named(tmp_path):
    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    del data["simulated_pilot"]["parameters"]["C3"]
    with pytest.raises(PlanError, match=r"no entry for condition\(s\) \['C3'\]"):
        parse_plan(yaml.safe_dump(data), "x.yaml")


def test_yaml_syntax_error_gives_line(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("name: x\nconditions: {C0: [\n")
    with pytest.raises(PlanError, match=r"broken.yaml: not valid YAML at line \d+"):
        load_plan(f)


def test_missing_and_non_mapping_files(tmp_path):
    with pytest.raises(PlanError, match="plan file not found"):
        load_plan(tmp_path / "nope.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(PlanError, match="must be a YAML mapping"):
        load_plan(tmp_path / "list.yaml")


def test_unknown_subject_lists_allowed(smoke_plan):
    with pytest.raises(PlanError, match="allowed: 1, 2"):
        smoke_plan.condition_order("7")


def test_latin_square_checks():
    assert is_latin_square([["A", "B"], ["B", "A"]], ["A", "B"])
    assert not is_latin_square([["A", "B"], ["A", "B"]], ["A", "B"])
    assert "row 1 repeats A" in latin_square_problems([["A", "A"], ["B", "A"]], ["A", "B"])
    assert any("unknown" in p for p in latin_square_problems([["A", "X"], ["B", "A"]], ["A", "B"]))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_williams_design_is_balanced(n):
    conds = [f"K{i}" for i in range(n)]
    rows = williams_design(conds)
    squares = [rows] if n % 2 == 0 else [rows[:n], rows[n:]]
    for sq in squares:
        assert is_latin_square(sq, conds)
    counts = carryover_counts(rows)
    # Every ordered pair of distinct conditions follows each other equally often.
    expected = 1 if n % 2 == 0 else 2
    assert len(counts) == n * (n - 1)
    assert set(counts.values()) == {expected}


def test_williams_design_used_without_latin_square():
    data = yaml.safe_load((PLANS / "roggenkamper2016_yaw.yaml").read_text())
    del data["design"]["latin_square"]
    data["design"]["subjects"] = [f"s{i}" for i in range(12)]
    plan = parse_plan(yaml.safe_dump(data), "x.yaml")
    rows = williams_design(list(plan.conditions))
    assert plan.condition_order("s0") == rows[0]
    assert plan.condition_order("s11") == rows[11 % len(rows)]


def test_washout_gain_is_k_mf_and_the_old_key_still_loads():
    from hoexp.plan import parse_plan

    text = (PLANS / "smoke.yaml").read_text()
    assert "motion: {k_mf: 1.0" in text
    old = parse_plan(text.replace("motion: {k_mf:", "motion: {gain:"), source="old.yaml")
    new = parse_plan(text, source="new.yaml")
    assert old.conditions["C3"].motion.k_mf == new.conditions["C3"].motion.k_mf == 1.0
    assert old.conditions["C3"].model_dump()["motion"] == {"k_mf": 1.0, "break_frequency_rad_s": 0.0}
