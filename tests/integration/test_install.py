"""The install as a user gets it: what commands import (fast start), and a wheel installed
outside the source tree with only the core dependencies (``requirements/core.txt``) running
``hoexp demo``; the optional parts name their extra."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hoexp.errors import ExitStatus

ROOT = Path(__file__).resolve().parents[2]


def _imported_by(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys; print(' '.join(sorted(sys.modules)))"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    ).stdout
    return set(out.split())


def test_help_imports_no_library_parts():
    mods = _imported_by("from hoexp.cli import build_parser; build_parser().format_help()")
    heavy = {
        m
        for m in mods
        if m.split(".")[0]
        in ("numpy", "scipy", "numba", "matplotlib", "pydantic", "zenoh", "pygame", "rerun", "dask", "textual", "mcap")
    }
    assert not heavy


def test_loop_process_imports_neither_plots_nor_identification_nor_montecarlo():
    # what `hoexp run` imports before its first tick
    mods = _imported_by(
        "import hoexp.cli.station, hoexp.experiment.session, hoexp.station.loop, "
        "hoexp.station.transport, hoexp.sim.sources, hoexp.station.platform_link"
    )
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
    rc, log = _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist), str(ROOT)],
        tmp_path,
        env,
    )
    assert rc == 0, log
    (wheel,) = dist.glob("hoexp-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps"]
    # the README's core install: the lock's files only (no resolver decision), the wheel, pip check
    core = ["--require-hashes", "--only-binary", ":all:", "-r", str(ROOT / "requirements/core.txt")]
    rc, log = _run(pip + core, tmp_path, env)
    assert rc == 0, log
    rc, log = _run(pip + [str(wheel)], tmp_path, env)
    assert rc == 0, log
    rc, log = _run([str(venv / "bin" / "python"), "-m", "pip", "check"], tmp_path, env)
    assert rc == 0 and "No broken requirements found" in log, log  # core.txt is complete for the wheel
    hoexp = str(venv / "bin" / "hoexp")
    work = tmp_path / "elsewhere"
    work.mkdir()

    rc, log = _run([hoexp, "plan"], work, env)
    assert rc == 0 and "smoke" in log and "roggenkamper2016_yaw" in log, log
    assert str(ROOT) not in log  # the plans come from the installed package
    rc, log = _run([str(venv / "bin" / "python"), "-m", "hoexp.interfaces", "--check"], work, env)
    assert rc == 0 and "up to date" in log, log  # the contract files (docs/interfaces.md) are installed
    own = work / "my_plan.yaml"
    own.write_text((ROOT / "experiment_plans/smoke.yaml").read_text().replace("name: smoke", "name: my_plan"))
    rc, log = _run([hoexp, "plan", "my_plan.yaml"], work, env)
    assert rc == 0 and "valid plan 'my_plan'" in log, log

    rc, log = _run([hoexp, "demo"], work, env)
    assert rc == 0, log
    assert "identification of the run-averaged data" in log and "report:" in log, log
    assert (work / "reports/smoke/conditions.csv").is_file()
    rc, log = _run(
        [
            str(venv / "bin" / "python"),
            "-c",
            "import glob; from hoexp.recording import read_run; "
            "print(read_run(sorted(glob.glob('recordings/smoke/**/*.mcap', recursive=True))[0])"
            ".metadata['software_version'])",
        ],
        work,
        env,
    )
    assert rc == 0, log
    from hoexp import __version__

    assert log.strip() == __version__

    # the optional parts say which extra to install, in one line, without a traceback
    for cmd, extra in (
        (["console", "smoke", "--auto"], "station"),
        (["platform", "smoke"], "station"),
        (["replay", "recordings", "--save", "x.rrd"], "replay"),
        (["analyze", "recordings", "--scheduler", "tcp://127.0.0.1:1"], "cluster"),
        (["export", "recordings", "--format", "parquet", "--out", "x"], "data"),
    ):
        rc, log = _run([hoexp, *cmd], work, env, timeout=120)
        assert rc == ExitStatus.REFUSED, (cmd, log)
        assert f"pip install 'hoexp[{extra}]'" in log and "Traceback" not in log, (cmd, log)
        assert len(log.strip().splitlines()) == 1, (cmd, log)
