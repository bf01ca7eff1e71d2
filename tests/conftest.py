import os
import warnings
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
