"""What the motion platform accepts, and how it returns to neutral (pure; no zenoh, no clock).

The platform side trusts nothing that arrives on the setpoint key: :class:`SetpointGuard`
accepts the setpoints of one run at a time (the run's token; a token owns the platform until
it hands it back with tick :data:`SetpointGuard.RELEASE` or has been silent for `release_after_s`), in sequence, finite and inside the travel and rate
limits; :func:`slew` moves the platform towards an accepted setpoint no faster than the rate
and acceleration limits allow (a commanded acceleration is followed as far as it can be); :func:`neutral_ramp` is the raised-cosine return to neutral used on a
fault, by the loop's link and by the platform when its run falls silent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hoexp.interfaces import RELEASE_TICK
from hoexp.plan import Platform
from hoexp.sim.platform import neutral_ramp  # the one ramp: in-process model, link and platform server

__all__ = ["DEFAULT_LIMITS", "Limits", "SetpointGuard", "neutral_ramp", "slew"]


@dataclass(frozen=True)
class Limits:
    """Travel, rate and acceleration limits of the platform's yaw: deg, deg/s, deg/s^2."""

    yaw_deg: float
    rate_deg_s: float
    acc_deg_s2: float

    @classmethod
    def of(cls, config: Platform) -> Limits:
        """The plan's limits; :data:`DEFAULT_LIMITS` for those it does not set."""
        return cls(
            config.yaw_limit_deg or DEFAULT_LIMITS.yaw_deg,
            config.rate_limit_deg_s or DEFAULT_LIMITS.rate_deg_s,
            config.acc_limit_deg_s2 or DEFAULT_LIMITS.acc_deg_s2,
        )


DEFAULT_LIMITS = Limits(yaw_deg=30.0, rate_deg_s=60.0, acc_deg_s2=500.0)
"""Safe defaults when a plan sets no limits: well above what the paper's conditions command
(yaw a few degrees, rate tens of deg/s, acceleration Kc * u at most 150 deg/s^2 for Kc = 10)."""


@dataclass
class SetpointGuard:
    """Decide, per received setpoint, whether the platform may apply it.

    Parameters
    ----------
    limits : Limits
    release_after_s : float
        A run that sent nothing for this long no longer owns the platform.
    """

    limits: Limits
    release_after_s: float = 0.5
    owner: bytes | None = None
    last_k: int = -1
    last_seen_s: float = -math.inf
    rejected: dict[str, int] = field(default_factory=dict)
    """Rejections so far, by reason (for the platform's report)."""

    def owned(self, now_s: float) -> bool:
        """True while a run owns the platform (it sent a setpoint within `release_after_s`)."""
        return self.owner is not None and now_s - self.last_seen_s < self.release_after_s

    RELEASE = RELEASE_TICK
    """The tick of the message with which a run hands the platform back (its token, any values)."""

    def release(self, token: bytes) -> bool:
        """The owner hands the platform back (its run ended); True if `token` was the owner."""
        if token != self.owner:
            return False
        self.owner, self.last_k = None, -1
        return True

    def check(self, token: bytes, k: int, yaw: float, rate: float, acc: float, now_s: float) -> str | None:
        """None to accept the setpoint; otherwise the reason it is rejected (also counted)."""
        reason = None
        if self.owned(now_s) and token != self.owner:
            reason = "setpoint of another run while a run owns the platform"
        elif not all(math.isfinite(v) for v in (yaw, rate, acc)):
            reason = "non-finite setpoint"
        elif abs(yaw) > self.limits.yaw_deg or abs(rate) > self.limits.rate_deg_s:
            reason = (
                f"setpoint outside the platform's travel (|yaw| <= {self.limits.yaw_deg:g} deg, "
                f"|rate| <= {self.limits.rate_deg_s:g} deg/s)"
            )
        elif token == self.owner and self.owned(now_s) and k <= self.last_k:
            reason = "setpoint out of sequence (repeated or older tick)"
        if reason is not None:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            return reason
        if token != self.owner:
            self.owner = token
        self.last_k, self.last_seen_s = k, now_s
        return None


def slew(previous: np.ndarray, target: np.ndarray, dt_s: float, limits: Limits) -> np.ndarray:
    """The state (yaw, rate, acc) one step of `dt_s` from `previous` towards `target`.

    Yaw moves at most ``rate_deg_s * dt_s`` and the rate at most ``acc_deg_s2 * dt_s`` per
    step; every component stays inside its travel limit.
    """
    prev = np.asarray(previous, float).reshape(3)
    tgt = np.asarray(target, float).reshape(3)
    yaw = np.clip(tgt[0], prev[0] - limits.rate_deg_s * dt_s, prev[0] + limits.rate_deg_s * dt_s)
    rate = np.clip(tgt[1], prev[1] - limits.acc_deg_s2 * dt_s, prev[1] + limits.acc_deg_s2 * dt_s)
    out = np.array([yaw, rate, tgt[2]])
    bounds = np.array([limits.yaw_deg, limits.rate_deg_s, limits.acc_deg_s2])
    return np.clip(out, -bounds, bounds)
