"""The distribution: package list, shipped plans, locks, fast start, and a wheel installed outside
the source tree with only the core dependencies (the ``core`` lock) running ``hoexp demo``."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_package_list_names_every_package():
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "hoexp").rglob("__init__.py")}
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    assert listed - {"hoexp.experiment_plans"} == on_disk
    assert PYPROJECT["tool"]["setuptools"]["package-dir"]["hoexp.experiment_plans"] == "experiment_plans"


def test_shipped_plans_are_found_by_name():
    from hoexp.plan import load_plan, resolve_plan_path, shipped_plans

    names = set(shipped_plans())
    assert {"smoke", "roggenkamper2016_yaw"} <= names
    assert names == {p.stem for p in (ROOT / "experiment_plans").glob("*.yaml")}
    for name in names:
        assert load_plan(resolve_plan_path(name)).name == name


def test_unknown_plan_names_the_shipped_ones(tmp_path):
    from hoexp.errors import PlanError
    from hoexp.plan import resolve_plan_path

    with pytest.raises(PlanError, match="smoke") as info:
        resolve_plan_path("no_such_plan")
    assert "roggenkamper2016_yaw" in str(info.value)
    with pytest.raises(PlanError, match="not a plan file"):
        resolve_plan_path(tmp_path)


def _pins(path: Path) -> dict[str, set[str]]:
    pins: dict[str, set[str]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line and line[0].isalpha():
            name, _, rest = line.partition("==")
            pins.setdefault(name.lower(), set()).add(rest.split()[0].rstrip(";"))
    return pins


def test_locks_pin_every_package_with_hashes_and_agree():
    full, core = _pins(ROOT / "requirements/lock.txt"), _pins(ROOT / "requirements/core.txt")
    for path in ("requirements/lock.txt", "requirements/core.txt"):
        text = (ROOT / path).read_text(encoding="utf-8")
        reqs = [ln for ln in text.splitlines() if ln and ln[0].isalpha()]
        assert all("==" in ln and ln.rstrip().endswith("\\") for ln in reqs), path  # pinned, hashes follow
    assert set(core) <= set(full)
    assert all(core[n] == full[n] for n in core), "core.txt must use the pins of lock.txt"
    for name in ("rerun-sdk", "eclipse-zenoh", "textual", "dask", "pytest", "setuptools"):
        assert name in full
    for name in ("rerun-sdk", "eclipse-zenoh", "textual", "pygame", "dask", "distributed"):
        assert name not in core, f"{name} is an optional part, not core"


def test_rerun_sdk_is_bounded_to_one_minor_release():
    spec = next(s for s in PYPROJECT["project"]["optional-dependencies"]["replay"] if s.startswith("rerun-sdk"))
    assert ">=" in spec and "<" in spec


def _imported_by(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return set(out.split())


def test_help_imports_no_library_parts():
    mods = _imported_by("from hoexp.cli import build_parser; build_parser().format_help()")
    heavy = {m for m in mods if m.split(".")[0] in ("numpy", "scipy", "numba", "matplotlib", "pydantic", "zenoh",
                                                     "pygame", "rerun", "dask", "textual", "mcap")}
    assert not heavy


def test_loop_process_imports_neither_plots_nor_identification_nor_montecarlo():
    # what `hoexp run` imports before its first tick
    mods = _imported_by("import hoexp.cli.station, hoexp.headless, hoexp.session, hoexp.station, hoexp.transport, "
                        "hoexp.inputs, hoexp.platform_link")
    assert not {m for m in mods if m.split(".")[0] in ("matplotlib", "dask", "distributed", "rerun", "textual")}
    assert not {m for m in mods if m.startswith(("hoexp.analysis", "hoexp.montecarlo"))}


def _run(cmd, cwd, env, timeout=900):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    return out.returncode, out.stdout + out.stderr


@pytest.mark.slow
def test_wheel_with_core_lock_runs_demo_outside_the_source_tree(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", MPLBACKEND="Agg")
    dist = tmp_path / "dist"
    rc, log = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(dist), str(ROOT)], tmp_path, env)
    assert rc == 0, log
    (wheel,) = dist.glob("hoexp-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q"]
    rc, log = _run(pip + ["-r", str(ROOT / "requirements/core.txt")], tmp_path, env)
    assert rc == 0, log
    rc, log = _run(pip + ["--no-deps", str(wheel)], tmp_path, env)
    assert rc == 0, log
    hoexp = str(venv / "bin" / "hoexp")
    work = tmp_path / "elsewhere"
    work.mkdir()

    rc, log = _run([hoexp, "plan"], work, env)
    assert rc == 0 and "smoke" in log and "roggenkamper2016_yaw" in log, log
    assert str(ROOT) not in log  # the plans come from the installed package
    own = work / "my_plan.yaml"
    own.write_text((ROOT / "experiment_plans/smoke.yaml").read_text().replace("name: smoke", "name: my_plan"))
    rc, log = _run([hoexp, "plan", "my_plan.yaml"], work, env)
    assert rc == 0 and "valid plan 'my_plan'" in log, log

    rc, log = _run([hoexp, "demo"], work, env)
    assert rc == 0, log
    assert "identification of the run-averaged data" in log and "report:" in log, log
    assert (work / "reports/smoke/conditions.csv").is_file()
    rc, log = _run([str(venv / "bin" / "python"), "-c",
                    "import glob; from hoexp.recording import read_run; "
                    "print(read_run(sorted(glob.glob('recordings/smoke/**/*.mcap', recursive=True))[0])"
                    ".metadata['software_version'])"], work, env)
    assert rc == 0, log
    from hoexp import __version__

    assert log.strip() == __version__

    # the optional parts say which extra to install, in one line, without a traceback
    for cmd, extra in ((["console", "smoke", "--auto"], "station"), (["platform", "smoke"], "station"),
                       (["replay", "recordings", "--save", "x.rrd"], "replay"),
                       (["analyze", "recordings", "--scheduler", "tcp://127.0.0.1:1"], "cluster")):
        rc, log = _run([hoexp, *cmd], work, env, timeout=120)
        assert rc == 2, (cmd, log)
        assert f"pip install 'hoexp[{extra}]'" in log and "Traceback" not in log, (cmd, log)
        assert len(log.strip().splitlines()) == 1, (cmd, log)
