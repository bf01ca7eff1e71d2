"""The distribution as files: the package list, the shipped plans, the locks, the bounds.

tests/integration/test_install.py installs a wheel outside the tree and measures what
commands import."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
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
    for name in ("rerun-sdk", "eclipse-zenoh", "textual", "dask", "pingouin", "jinja2", "pytest", "setuptools"):
        assert name in full
    for name in ("rerun-sdk", "eclipse-zenoh", "textual", "pygame", "dask", "distributed", "pingouin", "pandas"):
        assert name not in core, f"{name} is an optional part, not core"


def _readme_install_steps() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    lines = [ln.strip() for ln in text.splitlines() if ln.startswith("    python3 -m venv .venv &&")]
    assert len(lines) == 2, lines  # run the main job; run the tests
    steps = [[s.strip() for s in ln.split("&&")][:-1] for ln in lines]
    assert steps[0] == steps[1], "the README's two commands install the same way"
    return steps[0]


def test_readme_install_leaves_pip_no_resolver_decision():
    steps = _readme_install_steps()
    lock_step = next(s for s in steps if "requirements/lock.txt" in s)
    for flag in ("--no-deps", "--require-hashes", "--only-binary :all:"):
        assert flag in lock_step, (flag, lock_step)
    assert all("--no-deps" in s for s in steps if " install " in s), steps
    assert steps[-1] == ".venv/bin/pip check", steps


def test_ci_installs_as_the_readme_says():
    ci = [
        ln for ln in (ROOT / ".ci/run").read_text(encoding="utf-8").splitlines() if ln.startswith((".venv/", "python3"))
    ]
    readme = _readme_install_steps()
    assert [ln.replace(" -q", "") for ln in ci[: len(readme)]] == readme
    assert ci[len(readme)].replace(" -p no:cacheprovider", "") == _readme_test_command()  # one command
    assert "-rs" in _readme_test_command()  # skips are listed, with their reasons


def _readme_test_command() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (line,) = [ln for ln in text.splitlines() if ln.startswith("    python3 -m venv .venv &&") and "pytest" in ln]
    return line.split("&&")[-1].strip()


def test_ci_fails_a_skip_except_the_allowed(tmp_path):
    """.ci/run exports CI=1, under which tests/conftest.py turns a skip (of a test or a module) into a failure,
    except for SKIP_ALLOWED_IN_CI; without CI a skip stays a skip. Checked on a copy of the conftest."""
    import os
    import subprocess
    import sys

    assert "export CI=1" in (ROOT / ".ci/run").read_text(encoding="utf-8").splitlines()
    conftest = (ROOT / "tests/conftest.py").read_text(encoding="utf-8")
    (tmp_path / "conftest.py").write_text(conftest + '\nSKIP_ALLOWED_IN_CI["needs the moon"] = "no moon here"\n')
    (tmp_path / "test_skips.py").write_text(
        "import pytest\n\n"
        "def test_missing_tool():\n    pytest.skip('needs a tool')\n\n"
        "@pytest.mark.skipif(True, reason='needs the moon: allowed')\ndef test_allowed():\n    pass\n\n"
        "@pytest.mark.xfail(reason='known')\ndef test_known():\n    assert False\n"
    )
    (tmp_path / "test_module_skip.py").write_text("import pytest\n\npytest.importorskip('no_such_module_25')\n")

    def run(ci: str | None) -> subprocess.CompletedProcess:
        env = {k: v for k, v in os.environ.items() if k != "CI"} | ({"CI": ci} if ci is not None else {})
        cmd = [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "--continue-on-collection-errors"]
        return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)

    for ci in (None, "", "0", "false"):
        out = run(ci)
        assert out.returncode == 0 and "3 skipped, 1 xfailed" in out.stdout, (ci, out.stdout)
    for ci in ("1", "true"):
        out = run(ci)
        assert out.returncode == 1, out.stdout
        assert "1 failed, 1 skipped, 1 xfailed, 1 error" in out.stdout, out.stdout
        assert "test skipped under CI: needs a tool" in out.stdout and "module skipped under CI" in out.stdout


def test_docker_installs_the_lock_without_resolving():
    runs = [ln for ln in (ROOT / "docker/Dockerfile").read_text(encoding="utf-8").splitlines() if "pip install" in ln]
    assert len(runs) == 2 and all("--no-deps" in ln for ln in runs), runs
    assert "--require-hashes --only-binary :all: -r requirements/lock.txt" in runs[0]
    assert "pip check" in runs[1]


def test_the_lock_keeps_extras():
    """textual requires markdown-it-py[linkify]: the lock says so (uv's --no-strip-extras), so it is a
    faithful resolution for a tool that resolves, and lock.sh keeps writing it that way."""
    text = (ROOT / "requirements/lock.txt").read_text(encoding="utf-8")
    assert re.search(r"^markdown-it-py\[linkify\]==", text, re.M)
    assert "--no-strip-extras" in (ROOT / "requirements/lock.sh").read_text(encoding="utf-8")
    pip = _pins(ROOT / "requirements/pip.txt")
    assert set(pip) == {"pip"} and len(pip["pip"]) == 1


def test_rerun_sdk_is_bounded_to_one_minor_release():
    """rerun's .rrd format and API change with every minor release: exactly ``>=0.M,<0.(M+1)``, the locked one inside."""
    from packaging.requirements import Requirement
    from packaging.version import Version

    spec = next(s for s in PYPROJECT["project"]["optional-dependencies"]["replay"] if s.startswith("rerun-sdk"))
    bounds = {(s.operator, Version(s.version)) for s in Requirement(spec).specifier}
    assert len(bounds) == 2, spec
    (low,) = [v for op, v in bounds if op == ">="]
    (high,) = [v for op, v in bounds if op == "<"]
    assert low.release[:1] == (0,) and len(low.release) == 2, spec  # a 0.M release, no patch level
    assert high.release == (0, low.minor + 1), spec
    (locked,) = _pins(ROOT / "requirements/lock.txt")["rerun-sdk"]
    assert low <= Version(locked) < high and Version(locked).release[:2] == low.release, (spec, locked)


def test_the_lock_is_found_at_the_top_too():
    link = ROOT / "requirements.lock"  # where tools and newcomers look first
    assert link.is_symlink() and link.resolve() == (ROOT / "requirements/lock.txt").resolve()


def test_interface_files_are_package_data():
    """Every contract file under hoexp/interfaces/ (docs/interfaces.md) travels in the wheel."""
    folder = ROOT / "hoexp" / "interfaces"
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["hoexp.interfaces"]
    files = {p.relative_to(folder) for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    data = {p for p in files if p.suffix != ".py"}
    covered = {p for p in data if any(p.match(g) and len(p.parts) == len(Path(g).parts) for g in globs)}
    assert data and covered == data, sorted(map(str, data - covered))
    assert {"motion.h", "proto/hoexp/tick_sample.proto", "json/RecordingClosed.v1.schema.json"} <= set(map(str, data))


def test_the_study_report_template_is_package_data():
    """`hoexp study`'s report.html template (hoexp/study/templates/) travels in the wheel."""
    folder = ROOT / "hoexp" / "study"
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["hoexp.study"]
    data = {p.relative_to(folder) for p in folder.rglob("*") if p.is_file() and p.suffix not in (".py", ".pyc")}
    covered = {p for p in data if any(p.match(g) and len(p.parts) == len(Path(g).parts) for g in globs)}
    assert Path("templates/report.html.j2") in data and covered == data, sorted(map(str, data - covered))
