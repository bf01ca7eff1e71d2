"""The compiled tick against the numpy tick it replaced, bit for bit.

The reference below is the per-tick code as it was before the kernels of
:mod:`hoexp.sim.kernels` (issue 24): TrackingLoop.step/observe, SimulatedPilot.step and
PlatformModel.step written with numpy and the blocks' own ``step`` methods
(:class:`~hoexp.sim.lti.DiscreteLTI`, :class:`~hoexp.sim.lti.FractionalDelay`), driven by
the same observe / act / step / platform sequence. Every TickSample field (timing fields
aside), the remnant and the stick counters must be equal as bytes (signed zeros included).
"""

import numpy as np
import pytest

from hoexp.sim import forcing
from hoexp.sim.clock import FastClock, StopRequest, run_ticks
from hoexp.sim.compiled import compiled_tick
from hoexp.sim.platform import NeutralRamp, PlatformModel
from hoexp.sim.sources import ModelPilotSource, perceive
from hoexp.sim.tick import Observation, TrackingLoop
from hoexp.sim.vehicle import ControlledElement, Washout

N_TICKS = 3000
STOP_AT = 2500
"""A stop request at this tick: the ramp to neutral is compared too."""


class _RefLoop:
    """TrackingLoop's numpy tick (before issue 24)."""

    def __init__(self, plan, condition, batch):
        t = plan.timing
        self.plan, self.condition, self.batch, self.dt_s = plan, plan.conditions[condition], batch, t.dt_s
        self.window = (t.n_run_in, t.n_run_in + t.n_window)
        ticks = np.arange(t.n_ticks + 1)
        self.f_t = forcing.target(plan).sample(ticks)
        self.f_d = forcing.disturbance(plan).sample(ticks)
        self.f_d_input = forcing.disturbance_input(plan).sample(ticks)
        self.element = ControlledElement(plan.controlled_element.gain_kc, t.dt_s, batch)
        m = self.condition.motion
        self.washout = Washout(m.k_mf, m.omega_mf_rad_s, t.dt_s, batch)
        self.k, self.nonfinite, self.longest = 0, 0, 0
        self.platform_state = np.zeros((batch, 3))
        self.last_stick, self.same = np.full(batch, np.nan), np.zeros(batch, dtype=np.int64)

    def observe(self):
        state = self.element.state
        x, f_t = state[:, 0].copy(), self.f_t[self.k]
        return Observation(
            self.k, self.k * self.dt_s, f_t - x, f_t, x, state[:, 1].copy(), self.platform_state, self.condition
        )

    def report_platform(self, state):
        self.platform_state = np.array(state, float).reshape(self.batch, 3)

    def stick_to_u(self, stick_deg):
        stick = np.asarray(stick_deg, float).reshape(self.batch)
        same = stick == self.last_stick
        self.same = np.where(same, self.same + 1, 0)
        if same.any():
            self.longest = max(self.longest, int(self.same.max()))
        self.last_stick = stick
        if not np.isfinite(stick.sum()):
            bad = ~np.isfinite(stick)
            self.nonfinite += int(bad.sum())
            stick = np.where(bad, 0.0, stick)
        s = self.plan.stick
        if s.dead_zone_deg > 0:
            stick = np.sign(stick) * np.maximum(np.abs(stick) - s.dead_zone_deg, 0.0)
        if np.abs(stick).max() > s.limit_deg:
            stick = np.minimum(np.maximum(stick, -s.limit_deg), s.limit_deg)
        return stick, s.gain * stick

    def step(self, stick_deg):
        k = self.k
        stick, u = self.stick_to_u(stick_deg)
        d_in = self.f_d_input[k]
        v = u + d_in
        state = self.element.state
        x, x_dot = state[:, 0].copy(), state[:, 1].copy()
        self.setpoint = self.washout.step(self.element.gain_kc * v)
        self.element.step(v)
        p, sp, f_t = self.platform_state, self.setpoint, self.f_t[k]
        self.k = k + 1
        head = (k, k * self.dt_s, self.window[0] <= k < self.window[1], f_t, self.f_d[k], d_in, f_t - x, x, x_dot)
        return head + (stick, u, sp[:, 0], sp[:, 1], sp[:, 2], p[:, 0], p[:, 1], p[:, 2])


class _RefPilot:
    """SimulatedPilot.step with numpy and the blocks' own step methods (blocks built by the pilot's
    unchanged constructor), and the source's stick = u / gain."""

    def __init__(self, plan, condition, k_n, batch, seed):
        blocks = ModelPilotSource(plan, condition, k_n=k_n, batch=batch, seed=seed)
        self.pilot, self.gain, self.condition = blocks.pilot, plan.stick.gain, plan.conditions[condition]
        seeds = [seed] if batch == 1 else seed
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.noise, self.i = np.empty((0, batch)), 0

    def act(self, obs):
        p, perceived = self.pilot, perceive(obs, self.condition)
        if self.i >= len(self.noise):
            self.noise, self.i = np.stack([rng.standard_normal(4096) for rng in self.rngs], axis=1), 0
        w = self.noise[self.i]
        self.i += 1
        u = p.error_response.step(p.delay_e.step(perceived.e))[:, 0]
        if p.has_output_response:
            u = u - p.output_response.step(p.delay_x.step(perceived.x_p_rate))[:, 0]
        self.last_remnant = p.remnant_filter.step(w)[:, 0]
        return (u + self.last_remnant) / self.gain


class _RefPlatform:
    """PlatformModel.step (pure delay) with FractionalDelay.step, and its stop ramp."""

    def __init__(self, plan, batch):
        self.model = PlatformModel(plan.platform, plan.timing.dt_s, batch)  # for its delay block and config
        self.state = self.last_sent = np.zeros((batch, 3))
        self.ramp = None

    def step(self, setpoint):
        if self.ramp is not None:
            setpoint = self.ramp.next()
        self.last_sent = setpoint
        self.state = self.model._delay.step(setpoint)
        return self.state


def _reference(plan, condition, batch, k_n, seed, sticks=None):
    """The old driver loop; returns per-tick fields (17, ticks, batch), remnants and counters."""
    loop, pilot = _RefLoop(plan, condition, batch), _RefPilot(plan, condition, k_n, batch, seed)
    platform = _RefPlatform(plan, batch)
    rows, remnant, stop_k, end_k = [], [], None, None
    for k in range(N_TICKS):
        if k == STOP_AT + 1:  # the request came during tick STOP_AT: the next tick sees it
            stop_k = k
            platform.ramp = NeutralRamp(platform.last_sent, platform.model.ramp_s, plan.timing.dt_s)
        if platform.ramp is not None and platform.ramp.done:
            end_k = k
            break
        loop.report_platform(platform.state)
        stick = pilot.act(loop.observe())
        if sticks is not None:
            stick = sticks(k, stick)
        sample = loop.step(stick)
        loop.report_platform(platform.step(loop.setpoint))
        sent = platform.last_sent
        if sent is not loop.setpoint:
            sample = sample[:11] + (sent[:, 0], sent[:, 1], sent[:, 2]) + sample[14:]
        rows.append(sample)
        remnant.append(pilot.last_remnant)
    return rows, remnant, (loop.nonfinite, loop.longest, stop_k, end_k)


class _OwnCalls:
    """The pilot as a source of another type: the driver takes the objects' own calls."""

    def __init__(self, source, sticks=None):
        self.source, self.pilot, self.sticks = source, source.pilot, sticks

    def reset(self, seed=None):
        self.source.reset(seed)

    def act(self, obs):
        stick = self.source.act(obs)
        return stick if self.sticks is None else self.sticks(obs.k, stick)


def _compiled(plan, condition, batch, k_n, seed, sticks=None, scalar=False, whole=True):
    """The driver with the compiled whole tick (`whole`, asserted to be taken) or the objects' own calls."""
    loop = TrackingLoop(plan, condition, batch=batch, scalar=scalar)
    source = ModelPilotSource(plan, condition, k_n=k_n, batch=batch, seed=seed)
    platform = PlatformModel(plan.platform, plan.timing.dt_s, batch)
    assert compiled_tick(loop, source, platform) is not None
    if sticks is not None or not whole:
        source = _OwnCalls(source, sticks)
        assert compiled_tick(loop, source, platform) is None
    rows, remnant, stop = [], [], StopRequest()

    def sink(s):
        rows.append(s)
        remnant.append(source.pilot.last_remnant)
        if s.k == STOP_AT:
            stop.request("test")

    run_ticks(loop, source, platform, FastClock(), sink, n_ticks=N_TICKS, stop=stop)
    return rows, remnant, (loop.nonfinite_stick_ticks, loop.longest_frozen_stick_ticks, stop.k, stop.ramp_end_k)


def _bytes(values, batch):
    return np.array([np.broadcast_to(np.asarray(v, float), (batch,)) for v in values]).tobytes()


def _compare(plan, condition, batch, sticks=None, scalar=False, whole=True):
    k_n = np.linspace(0.8, 1.3, batch) if batch > 1 else 1.1
    seed = list(range(11, 11 + batch)) if batch > 1 else 11
    ref_rows, ref_n, ref_counts = _reference(plan, condition, batch, k_n, seed, sticks)
    rows, n, counts = _compiled(plan, condition, batch, k_n, seed, sticks, scalar, whole)
    assert len(rows) == len(ref_rows) > STOP_AT
    assert counts == ref_counts
    assert counts[2] == STOP_AT + 1 and counts[3] is not None  # the ramp ran to neutral
    fields = rows[0]._fields[:17]
    for i, name in enumerate(fields):
        got = _bytes([r[i] for r in rows], batch)
        want = _bytes([r[i] for r in ref_rows], batch)
        assert got == want, f"{condition} batch {batch}: {name} differs"
    assert _bytes(n, batch) == _bytes(ref_n, batch)
    for r in rows:  # a sample's arrays have the batch's shape; a scalar loop's are floats
        if scalar:
            assert all(type(v) is float for v in r[6:17]), r
        else:
            assert all(np.shape(r[i]) == (batch,) for i in range(6, 17))


@pytest.mark.parametrize("whole", [True, False], ids=["whole-tick", "own-calls"])
@pytest.mark.parametrize("batch", [1, 4])
@pytest.mark.parametrize("condition", ["C3", "C0", "P0"])
def test_compiled_tick_equals_numpy_tick(paper_plan, condition, batch, whole):
    """C3: motion (the pilot perceives the platform); C0: none; P0: pursuit (the displayed rate);
    through the compiled whole tick and through the objects' own calls."""
    _compare(paper_plan, condition, batch, whole=whole)


@pytest.mark.parametrize("whole", [True, False], ids=["whole-tick", "own-calls"])
@pytest.mark.parametrize("condition", ["C3", "P0"])
def test_scalar_samples_equal_numpy_tick(paper_plan, condition, whole):
    """A scalar loop (what execute_run records) gives the same values as floats, the stop's
    ramp (the setpoint really sent) included."""
    _compare(paper_plan, condition, 1, scalar=True, whole=whole)


def test_scalar_loop_needs_a_batch_of_one(paper_plan):
    with pytest.raises(ValueError, match="batch of 1, not 2"):
        TrackingLoop(paper_plan, "C3", batch=2, scalar=True)


@pytest.mark.parametrize("batch", [1, 4])
def test_compiled_stick_path_equals_numpy(paper_plan, batch):
    """Dead zone, limit, non-finite and frozen stick values take the same path as in numpy."""
    plan = paper_plan.model_copy(update={"stick": paper_plan.stick.model_copy(update={"dead_zone_deg": 0.05})})

    def sticks(k, stick):
        stick = np.array(stick, float)
        if 100 <= k < 160:  # frozen: the same value repeated
            stick[:] = 0.25
        if k in (300, 301, 777):
            stick[0] = np.nan if k != 777 else np.inf
        if 900 <= k < 920:
            stick = stick * 1e3  # beyond the limit
        if 1200 <= k < 1210:
            stick[:] = -0.01  # inside the dead zone (a negative zero after it)
        return stick

    _compare(plan, "C3", batch, sticks)
