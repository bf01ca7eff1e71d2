"""The compiled whole tick leaves the loop, the pilot and the platform as their own calls do.

``test_tick_kernels.py`` checks every tick's values of both paths against the numpy tick; here:
the objects' state after a stretch of compiled ticks (the next observation, the setpoint, the
platform's state and what it was sent, the remnant, the counters) equals the state after the
same ticks through the objects' own calls, so a run can go on either way; and the compiled tick
is offered only where every part of the tick is in-process compiled code.
"""

import numpy as np
import pytest

from hoexp.sim.clock import FastClock, run_ticks
from hoexp.sim.compiled import compiled_tick
from hoexp.sim.platform import PlatformModel
from hoexp.sim.sources import ModelPilotSource
from hoexp.sim.tick import TrackingLoop


class _Plain:
    """The same pilot behind another type (the driver then takes the objects' own calls)."""

    def __init__(self, source):
        self.source, self.pilot = source, source.pilot

    def reset(self, seed=None):
        self.source.reset(seed)

    def act(self, obs):
        return self.source.act(obs)


def _objects(plan, condition, batch):
    loop = TrackingLoop(plan, condition, batch=batch)
    source = ModelPilotSource(plan, condition, k_n=np.linspace(0.9, 1.2, batch), batch=batch, seed=list(range(batch)))
    return loop, source, PlatformModel(plan.platform, plan.timing.dt_s, batch)


def _state(loop, source, platform):
    obs = loop.observe()
    arrays = (obs.e, obs.x, obs.x_dot, obs.motion, loop.setpoint, platform.latest_state(), platform.last_sent)
    return [np.asarray(a).tobytes() for a in arrays] + [
        source.pilot.last_remnant.tobytes(),
        loop.k,
        loop.nonfinite_stick_ticks,
        loop.longest_frozen_stick_ticks,
    ]


@pytest.mark.parametrize("condition", ["C3", "P0"])
def test_state_after_compiled_ticks_equals_own_calls(paper_plan, condition):
    """5000 ticks, then 300 more through the objects' own calls: the same state and values either way."""
    runs = []
    for plain in (False, True):
        loop, source, platform = _objects(paper_plan, condition, 3)
        assert (compiled_tick(loop, source, platform) is None) is False
        first = _Plain(source) if plain else source
        run_ticks(loop, first, platform, FastClock(), lambda s: None, n_ticks=5000)
        after = _state(loop, source, platform)
        tail = []
        for _ in range(300):  # the objects' own calls from where the run stopped
            sample = loop.step(source.act(loop.observe()))
            loop.report_platform(platform.step(loop.setpoint))
            tail.append(np.array(sample[6:17]).tobytes())
        runs.append((after, tail))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]


def test_the_compiled_tick_is_offered_only_for_in_process_compiled_parts(paper_plan):
    loop, source, platform = _objects(paper_plan, "C3", 1)
    assert compiled_tick(loop, source, platform) is not None
    assert compiled_tick(loop, _Plain(source), platform) is None  # another source type
    patched = ModelPilotSource(paper_plan, "C3", k_n=1.0)
    patched.act = lambda obs: np.zeros(1)  # an instance's own act
    assert compiled_tick(loop, patched, platform) is None
    platform.step(np.ones((1, 3)))
    platform.stop()  # a return to neutral under way: the platform's own steps
    assert compiled_tick(loop, source, platform) is None
    actuator = paper_plan.platform.model_copy(update={"rate_limit_deg_s": 50.0})
    assert compiled_tick(loop, source, PlatformModel(actuator, paper_plan.timing.dt_s)) is None  # limits
    other = ModelPilotSource(paper_plan, "C3", k_n=np.ones(2), batch=2, seed=[1, 2])
    assert compiled_tick(loop, other, platform) is None  # another batch


def test_a_compiled_tick_past_the_last_one_is_refused(paper_plan):
    loop, source, platform = _objects(paper_plan, "C0", 1)
    tick = compiled_tick(loop, source, platform)
    with pytest.raises(IndexError, match=f"tick {loop.n_ticks + 1} is past the run's last tick"):
        tick(loop.n_ticks + 1)
