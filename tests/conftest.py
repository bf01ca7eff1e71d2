import os
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

ROOT = Path(__file__).resolve().parent.parent
PLANS = ROOT / "experiment_plans"

# Under CI (the env var CI set, as .ci/run does) a skipped test fails: .ci/run installs every tool the
# suite needs, so a skip there hides a feature that went untested. Only these may skip under CI:
# test id or skip-reason prefix -> why a CI machine of this project's kind truly lacks what it needs.
SKIP_ALLOWED_IN_CI: dict[str, str] = {}


def _in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _skip_reason(report) -> str:
    longrepr = report.longrepr
    text = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return text.removeprefix("Skipped: ")


def _skip_allowed(nodeid: str, reason: str) -> bool:
    return any(nodeid.startswith(key) or reason.startswith(key) for key in SKIP_ALLOWED_IN_CI)


def _fail_the_skip(report, what: str) -> None:
    reason = _skip_reason(report)
    if _skip_allowed(report.nodeid, reason):
        return
    report.outcome = "failed"
    report.longrepr = (
        f"{what} skipped under CI: {reason}\n"
        "CI installs what the tests need (.ci/run), so a skip there is a failure; a machine of CI's kind that "
        "truly lacks it goes into SKIP_ALLOWED_IN_CI in tests/conftest.py, with the reason."
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    report = (yield).get_result()
    if report.skipped and not hasattr(report, "wasxfail") and _in_ci():
        _fail_the_skip(report, "test")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    report = (yield).get_result()
    if report.skipped and _in_ci():  # a module-level skip (pytest.importorskip, pytest.skip(allow_module_level))
        _fail_the_skip(report, "module")


@pytest.fixture(scope="session")
def paper_plan():
    from hoexp.plan import load_plan

    return load_plan(PLANS / "roggenkamper2016_yaw.yaml")


@pytest.fixture(scope="session")
def smoke_plan():
    from hoexp.plan import load_plan

    return load_plan(PLANS / "smoke.yaml")


def free_port() -> int:
    """A free TCP port on loopback (for a test's own zenoh endpoint or Dask scheduler)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def short_plan(tmp_path):
    """The smoke plan with 2.56 s windows and 1 s run-in: real-time tests in seconds."""
    import yaml

    data = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    data["name"] = "rt_short"
    data["timing"] = {"tick_rate_hz": 100, "measurement_window_s": 2.56, "run_in_s": 1.0, "fade_in_s": 0.5}
    # The smoke forcing on a 2.56 s base period is 8x faster: yaw rate up to ~70 deg/s and acceleration
    # ~2700 deg/s^2 in C3, beyond the platform's safe defaults (60 deg/s, 500 deg/s^2), so this test
    # plan gives its stand-in platform room (real plans stay far below: smoke C3 14 deg/s, 55 deg/s^2).
    data["platform"] = {"delay_s": 0.030, "rate_limit_deg_s": 200.0, "acc_limit_deg_s2": 5000.0}
    data["training"] = {
        "min_runs": 1,
        "max_runs": 1,
        "consistency_runs": 1,
        "max_relative_spread": 0.5,
        "measurement_runs": 1,
    }
    path = tmp_path / "rt_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture()
def station(short_plan):
    """A real ``hoexp platform`` process on a fresh loopback endpoint and the loop's link to it."""
    import subprocess
    import sys

    from hoexp.station.platform_link import PlatformLink
    from hoexp.station.transport import open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hoexp", "platform", str(short_plan), "--endpoint", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert "platform ready" in proc.stdout.readline()
    session = open_session(endpoint)
    link = PlatformLink(session, "lab", 0.01)
    yield proc, link, endpoint
    proc.kill()
    proc.wait()
    link.close()
    session.close()
