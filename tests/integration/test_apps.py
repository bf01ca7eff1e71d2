"""Every process in apps/ starts (as a script, the way docker and operators run them)."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from hoexp.errors import ExitStatus

APPS = sorted((ROOT / "apps").glob("*.py"))


@pytest.mark.parametrize("app", APPS, ids=[a.stem for a in APPS])
def test_app_starts(app: Path):
    proc = subprocess.run([sys.executable, str(app), "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: hoexp ")


def test_plan_error_reaches_the_user_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nconditions: {C0: {display: sideways}}\n")
    proc = subprocess.run([sys.executable, "-m", "hoexp", "plan", str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == ExitStatus.REFUSED
    assert "bad.yaml" in proc.stderr and "conditions.C0.display" in proc.stderr and "Traceback" not in proc.stderr
