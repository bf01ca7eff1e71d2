"""The platform's guard, slew and neutral ramp against hand-worked cases."""

import math

import numpy as np

from hoexp.plan import Platform
from hoexp.station.platform_guard import DEFAULT_LIMITS, Limits, SetpointGuard, neutral_ramp, slew

A, B = b"a" * 16, b"b" * 16


def test_one_run_at_a_time_in_sequence_finite_and_in_travel():
    g = SetpointGuard(DEFAULT_LIMITS, release_after_s=0.5)
    assert g.check(A, 0, 1.0, 2.0, 3.0, now_s=0.0) is None  # the first run claims the platform
    assert "another run" in g.check(B, 0, 1.0, 0.0, 0.0, now_s=0.1)
    assert "out of sequence" in g.check(A, 0, 1.0, 0.0, 0.0, now_s=0.11)
    assert g.check(A, 1, 1.0, 0.0, 0.0, now_s=0.12) is None
    for bad in ((math.nan, 0, 0), (0, math.inf, 0), (0, 0, -math.inf)):
        assert g.check(A, 2, *bad, now_s=0.13) == "non-finite setpoint"
    assert "travel" in g.check(A, 2, 31.0, 0.0, 0.0, now_s=0.14)
    assert "travel" in g.check(A, 2, 0.0, 61.0, 0.0, now_s=0.14)
    assert g.check(A, 2, 0.0, 0.0, 1e4, now_s=0.15) is None  # acceleration is slewed, not refused
    assert g.check(B, 0, 0.0, 0.0, 0.0, now_s=0.66) is None  # A silent for 0.51 s: B may take over
    assert sum(g.rejected.values()) == 7


def test_limits_of_a_plan_fill_in_the_defaults():
    lim = Limits.of(Platform(rate_limit_deg_s=20.0))
    assert lim == Limits(DEFAULT_LIMITS.yaw_deg, 20.0, DEFAULT_LIMITS.acc_deg_s2)


def test_slew_moves_no_faster_than_the_limits():
    lim = Limits(yaw_deg=30.0, rate_deg_s=60.0, acc_deg_s2=500.0)
    s = slew([0.0, 0.0, 0.0], [20.0, 100.0, 1e4], 0.01, lim)
    np.testing.assert_allclose(s, [0.6, 5.0, 500.0])
    np.testing.assert_allclose(slew([29.9, 0, 0], [29.95, 0, 0], 0.01, lim), [29.95, 0, 0])  # within: exact
    np.testing.assert_allclose(slew([29.9, 0, 0], [40.0, 0, 0], 0.01, lim)[0], 30.0)  # travel


def test_neutral_ramp_is_a_raised_cosine_to_zero():
    n, dt = 100, 0.01
    yaw = np.array([neutral_ramp(4.0, i, n, dt)[0] for i in range(n + 1)])
    assert yaw[0] == 4.0 and abs(yaw[-1]) < 1e-12 and np.all(np.diff(yaw) <= 1e-12)
    mid = neutral_ramp(4.0, n // 2, n, dt)
    np.testing.assert_allclose(mid[:2], [2.0, -2.0 * math.pi / (n * dt)])  # half way: yaw/2, peak rate
    assert neutral_ramp(4.0, n, n, dt)[2] == 0.0


def test_a_run_hands_the_platform_back():
    g = SetpointGuard(DEFAULT_LIMITS, release_after_s=0.5)
    assert g.check(A, 0, 0.0, 0.0, 0.0, now_s=0.0) is None
    assert not g.release(B) and g.owner == A  # only the owner can release
    assert g.release(A) and g.owner is None
    assert g.check(B, 0, 0.0, 0.0, 0.0, now_s=0.01) is None  # the next run takes over at once
