import os
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

ROOT = Path(__file__).resolve().parent.parent
PLANS = ROOT / "experiment_plans"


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
