"""The README's install as a new user runs it next month: newer releases of locked packages are on
offer (tiny wheels with a higher version in a find-links folder) and exactly the lock's versions
must be installed — with the pip that ``python3 -m venv`` brings and with the current pip pinned in
``requirements/pip.txt``. A lock that leaves pip a resolver decision (extras stripped, installed
with dependency resolution) is broken by the same offer: the last test shows that the offer bites.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements" / "lock.txt"
NEWER = "99.0.0"
# besides every package that a locked package requires with an extra: plain dependencies, one
# direct (hoexp requires tqdm) and one transitive (markdown-it-py requires mdurl)
PLAIN = ("tqdm", "mdurl")

pytestmark = pytest.mark.slow

_PIN = re.compile(r"^([A-Za-z0-9_.-]+)(?:\[([^\]]*)\])?==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def lock_pins(text: str) -> dict[str, tuple[str, set[str], str | None]]:
    """``{name: (version, extras, marker)}`` of every pin line of a lock (a universal lock may pin a
    package twice under exclusive markers; the one whose marker holds here wins)."""
    pins: dict[str, tuple[str, set[str], str | None]] = {}
    for line in text.splitlines():
        m = _PIN.match(line)
        if not m:
            continue
        name, extras, version, marker = m.groups()
        if marker and not Marker(marker).evaluate():
            continue
        extra_set = {e.strip() for e in extras.split(",")} if extras else set()
        pins[canonicalize_name(name)] = (version, extra_set, marker)
    return pins


def readme_install_steps() -> list[str]:
    """The README's test command up to (not including) the test run, split at ``&&``."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (line,) = [ln.strip() for ln in text.splitlines() if ln.startswith("    python3 -m venv") and "pytest" in ln]
    steps = [s.strip() for s in line.split("&&")]
    assert " -m pytest -q" in steps[-1], steps  # the test run itself (with its flags) is not an install step
    return steps[:-1]


def required_with_an_extra(pins) -> set[str]:
    """Locked packages that another locked package (installed here) requires with an extra."""
    found = set()
    for dist in metadata.distributions():
        name = canonicalize_name(dist.metadata["Name"])
        if name not in pins:
            continue
        extras = {""} | pins[name][1]
        for spec in dist.requires or []:
            req = Requirement(spec)
            if not req.extras or canonicalize_name(req.name) not in pins:
                continue
            if req.marker is None or any(req.marker.evaluate({"extra": e}) for e in extras):
                found.add(canonicalize_name(req.name))
    return found


def make_wheel(folder: Path, name: str, version: str) -> Path:
    """A minimal, valid wheel of ``name`` at ``version`` (declaring the extras the real one has)."""
    dist = re.sub(r"[-_.]+", "_", name)
    info = f"{dist}-{version}.dist-info"
    extras = ""
    try:
        real = metadata.metadata(name)
        for extra in real.get_all("Provides-Extra") or []:
            extras += f"Provides-Extra: {extra}\n"
    except metadata.PackageNotFoundError:
        pass
    files = {
        f"{dist}_newer_release.py": "",
        f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n{extras}",
        f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: hoexp-tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
    }
    record = []
    for path, body in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(body.encode()).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(body.encode())}")
    record.append(f"{info}/RECORD,,")
    files[f"{info}/RECORD"] = "\n".join(record) + "\n"
    wheel = folder / f"{dist}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        for path, body in files.items():
            z.writestr(path, body)
    return wheel


@pytest.fixture(scope="module")
def newer_releases(tmp_path_factory):
    pins = lock_pins(LOCK.read_text(encoding="utf-8"))
    with_extra = required_with_an_extra(pins)
    assert "markdown-it-py" in with_extra, with_extra  # textual requires markdown-it-py[linkify]
    folder = tmp_path_factory.mktemp("newer-releases")
    names = sorted(with_extra | set(PLAIN))
    for name in names:
        assert Version(pins[name][0]) < Version(NEWER), name
        make_wheel(folder, name, NEWER)
    return folder, names


def _tree(tmp_path: Path) -> Path:
    """What a clone holds that the install reads, in a folder of its own."""
    work = tmp_path / "clone"
    work.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, work / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in ("hoexp", "experiment_plans", "requirements"):
        shutil.copytree(ROOT / name, work / name, ignore=ignore)
    return work


def _env(newer: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PIP_REQUIRE_VIRTUALENV")}
    env["PIP_FIND_LINKS"] = " ".join(filter(None, [os.environ.get("PIP_FIND_LINKS", ""), str(newer)]))
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def _sh(cmd: str, cwd: Path, env) -> tuple[int, str]:
    out = subprocess.run(cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=1200)
    return out.returncode, out.stdout + out.stderr


def _installed(venv_python: Path, cwd: Path, env) -> dict[str, str]:
    rc, out = _sh(f"{venv_python} -m pip list --format=json --disable-pip-version-check", cwd, env)
    assert rc == 0, out
    listing = json.loads(out.strip().splitlines()[-1])
    return {canonicalize_name(d["name"]): d["version"] for d in listing}


@pytest.mark.parametrize("which_pip", ["venv", "pinned"])
def test_readme_install_takes_exactly_the_lock_with_newer_releases_on_offer(tmp_path, newer_releases, which_pip):
    newer, offered = newer_releases
    work, env = _tree(tmp_path), _env(newer)
    steps = readme_install_steps()
    assert steps[0] == "python3 -m venv .venv", steps
    rc, out = _sh(steps[0], work, env)
    assert rc == 0, out
    python = work / ".venv" / "bin" / "python"
    rc, out = _sh(f"{python} -c 'import sys; print(sys.version_info[:2])'", work, env)
    assert out.strip() == str(tuple(sys.version_info[:2])), out  # the lock's markers are evaluated here
    pip_pins = lock_pins((ROOT / "requirements" / "pip.txt").read_text(encoding="utf-8"))
    if which_pip == "pinned":
        rc, out = _sh(".venv/bin/pip install --no-deps --require-hashes -r requirements/pip.txt", work, env)
        assert rc == 0, out
    rc, out = _sh(".venv/bin/pip --version", work, env)
    pip_version = out.split()[1]
    if which_pip == "pinned":
        assert pip_version == pip_pins["pip"][0], out
    for step in steps[1:]:
        rc, out = _sh(step, work, env)
        assert rc == 0, (step, pip_version, out)
    assert "No broken requirements found" in out, out  # the last step is pip check
    installed = _installed(python, work, env)
    assert installed.pop("hoexp")
    assert installed.pop("pip") == pip_version
    expected = {name: pin[0] for name, pin in lock_pins(LOCK.read_text(encoding="utf-8")).items()}
    assert installed == expected, {
        n: (installed.get(n), expected.get(n))
        for n in set(installed) | set(expected)
        if installed.get(n) != expected.get(n)
    }
    assert not {n for n in offered if installed[n] == NEWER}


def test_the_newer_releases_break_a_lock_that_leaves_pip_a_decision(tmp_path, newer_releases):
    """The lock as it was (extras stripped) installed as it was (pip resolving): the offer of a
    newer markdown-it-py makes it fail, exactly as the first user's install failed."""
    newer, _ = newer_releases
    work, env = _tree(tmp_path), _env(newer)
    old = re.sub(r"^([A-Za-z0-9_.-]+)\[[^\]]*\]==", r"\1==", LOCK.read_text(encoding="utf-8"), flags=re.M)
    (work / "old-lock.txt").write_text(old, encoding="utf-8")
    rc, out = _sh("python3 -m venv .venv && .venv/bin/pip install -r old-lock.txt", work, env)
    assert rc != 0, out
    assert "must have their versions pinned with ==" in out and "markdown" in out and NEWER in out, out
