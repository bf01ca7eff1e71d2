"""Who acts in the world: stick sources behind one interface.

A stick source turns an :class:`~hoexp.tick.Observation` into a stick deflection (deg).
The simulated pilot is one source; the pygame joystick and the keyboard/mouse fallback of
the real-time station are others (``hoexp.station``), so every driver treats them alike.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hoexp.plan import Condition, Plan
from hoexp.sim.pilot import Perception
from hoexp.sim.pilot import for_condition as pilot_for_condition
from hoexp.sim.tick import Observation


class StickSource(Protocol):
    """Anything that produces a stick deflection each tick."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: Observation) -> np.ndarray:
        """Stick deflection of tick k, deg, shape (batch,)."""
        ...


def perceive(obs: Observation, condition: Condition) -> Perception:
    """What the simulated pilot perceives of the output: the platform's reported motion in
    motion conditions, the displayed output in pursuit, nothing otherwise."""
    if condition.has_motion:
        rate = obs.motion[:, 1]
    elif condition.display == "pursuit":
        rate = obs.x_dot
    else:
        rate = np.zeros_like(obs.e)
    return Perception(e=obs.e, x_p_rate=rate)


class ModelPilotSource:
    """The simulated pilot as a stick source (stick = u / stick gain).

    Parameters
    ----------
    plan : Plan
        Needs a ``simulated_pilot`` section.
    condition : str
        Condition name (selects the Table 4 parameters).
    k_n : float or array_like
        Remnant intensity per realization (see :func:`hoexp.sim.closed_loop.remnant_gain`).
    batch : int
        Realizations.
    seed : int or numpy.random.SeedSequence
        Remnant seed.
    subject : str, optional
        The subject flown: with ``simulated_pilot.subject_spread`` its own parameters.
    """

    def __init__(self, plan: Plan, condition: str, *, k_n, batch: int = 1, seed=0, subject=None):
        if plan.simulated_pilot is None:
            from hoexp.errors import PlanError

            raise PlanError(f"plan {plan.name!r} has no simulated_pilot section; the model pilot needs one")
        self.condition = plan.conditions[condition]
        self.gain = plan.stick.gain
        self.pilot = pilot_for_condition(plan, condition, k_n=k_n, batch=batch, seed=seed, subject=subject)
        c = self.condition
        self.rate_from = "motion" if c.has_motion else ("x_dot" if c.display == "pursuit" else None)
        self._no_rate = np.zeros(batch)
        self.scale = float(self.gain)
        """What the pilot's u is divided by: the stick gain (the stick = u / gain)."""

    def reset(self, seed=None) -> None:
        self.pilot.reset(seed)

    def act(self, obs: Observation) -> np.ndarray:
        """The stick, deg: the pilot's u for what it perceives (:func:`perceive`) over the stick gain."""
        which = self.rate_from
        rate = obs.motion[:, 1] if which == "motion" else (obs.x_dot if which == "x_dot" else self._no_rate)
        return self.pilot.control(obs.e, rate, self.scale)
