"""hoexp.sim.lti.tf2ss and c2d against scipy.signal's tf2ss and cont2discrete, bit for bit.

The paper's transfer functions (every shipped plan's pilot: H_pe and H_px parts by first-order hold,
the remnant filter by zero-order hold) and random ones; and the session's modules do not import
scipy.signal.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from hoexp.plan import load_plan, shipped_plans
from hoexp.sim import lti, pilot
from hoexp.sim.sources import ModelPilotSource


def assert_same(ours, theirs):
    assert len(ours) == len(theirs)
    for x, y in zip(ours, theirs):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), (x, y)


def check(num, den, dt_s, method):
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            theirs_ss = scipy.signal.tf2ss(num, den)
        ours_ss = lti.tf2ss(num, den)
        assert_same(ours_ss, theirs_ss)
        theirs = scipy.signal.cont2discrete(tuple(np.atleast_2d(m) for m in theirs_ss), dt_s, method=method)[:4]
        assert_same(lti.c2d(*ours_ss, dt_s, method), theirs)


def test_the_paper_transfer_functions(monkeypatch):
    seen = []

    def recording(num, den):
        seen.append((num, den))
        return lti.tf2ss(num, den)

    def recording_c2d(a, b, c, d, dt_s, method="zoh"):
        seen[-1] += (dt_s, method)
        return lti.c2d(a, b, c, d, dt_s, method)

    monkeypatch.setattr(pilot, "tf2ss", recording)
    monkeypatch.setattr(pilot, "c2d", recording_c2d)
    for path in shipped_plans().values():
        plan = load_plan(path)
        for condition in plan.conditions:
            ModelPilotSource(plan, condition, k_n=1.0)
    assert len(seen) >= 10 and {m for *_, m in seen} == {"zoh", "foh"}
    for num, den, dt_s, method in seen:
        check(num, den, dt_s, method)


@pytest.mark.parametrize("seed", range(40))
def test_random_transfer_functions(seed):
    rng = np.random.default_rng(seed)
    order = int(rng.integers(1, 6))
    den = [1.0 if seed % 3 else float(rng.uniform(0.5, 3))] + list(rng.uniform(0.1, 50, order))
    num = list(rng.standard_normal(int(rng.integers(1, order + 2))) * 10 ** rng.uniform(-2, 3))
    if seed % 5 == 0:
        num[0] = 0.0  # a zero leading coefficient (dropped, as scipy does)
    if seed % 7 == 0:
        den = [0.0, *den]  # a zero leading denominator coefficient
    for method in ("zoh", "foh"):
        check(num, den, float(rng.uniform(0.001, 0.1)), method)


def test_integer_and_edge_inputs():
    check([1, 3, 3], [1, 2, 1], 0.01, "zoh")
    check([2], [4], 0.01, "foh")  # a static gain
    check([0.0, 0.0, 1.0], [1.0, 0.3, 2.0], 0.01, "zoh")
    with pytest.raises(ValueError, match="Improper"):
        lti.tf2ss([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="Unknown"):
        lti.c2d([[0.0]], [[1.0]], [[1.0]], [[0.0]], 0.01, "tustin")


def test_the_session_does_not_import_scipy_signal():
    code = (
        "import sys, hoexp.experiment.session_runner, hoexp.station.sessions; "
        "print(sorted(m for m in sys.modules if m.startswith(('scipy.signal', 'scipy.stats'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
