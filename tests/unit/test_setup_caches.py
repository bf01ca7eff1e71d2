"""What a session computes once instead of per run or per condition gives the same numbers, bit for bit.

TrackingLoop's forcing tables (kept per plan timing, forcing and Kc) against the forcing functions
sampled afresh; remnant_gain with the shared element and remnant-filter responses against the same
computation with every response computed anew.
"""

from __future__ import annotations

import numpy as np

from hoexp.sim import closed_loop, forcing, tick
from hoexp.sim.closed_loop import remnant_gain
from hoexp.sim.tick import TrackingLoop


def test_forcing_tables_are_the_sampled_forcing_functions(paper_plan):
    ticks = np.arange(paper_plan.timing.n_ticks + 1)
    expected = [f(paper_plan).sample(ticks) for f in (forcing.target, forcing.disturbance, forcing.disturbance_input)]
    tick._TABLES.clear()
    first, second = TrackingLoop(paper_plan, "C3"), TrackingLoop(paper_plan, "P0")
    for loop in (first, second):
        for ours, theirs in zip((loop._f_t, loop._f_d, loop._f_d_input), expected):
            assert np.array_equal(ours.view(np.uint64), theirs.view(np.uint64)) and not ours.flags.writeable
        assert loop._forcing[1234] == tuple(float(v[1234]) for v in expected)
        assert loop._scalars[paper_plan.timing.n_run_in] == (paper_plan.timing.n_run_in * paper_plan.timing.dt_s, True)
    assert first._f_t is second._f_t and first._tables is not second._tables


def test_a_plan_with_other_forcing_gets_its_own_tables(paper_plan):
    sines = list(paper_plan.forcing.target)
    sines[0] = sines[0].model_copy(update={"amplitude_deg": sines[0].amplitude_deg * 2})
    other = paper_plan.model_copy(update={"forcing": paper_plan.forcing.model_copy(update={"target": sines})})
    ticks = np.arange(other.timing.n_ticks + 1)
    a, b = TrackingLoop(paper_plan, "C3"), TrackingLoop(other, "C3")
    assert np.array_equal(b._f_t, forcing.target(other).sample(ticks)) and not np.array_equal(a._f_t, b._f_t)


def test_remnant_gain_with_shared_responses_is_the_same_number(paper_plan, monkeypatch):
    closed_loop._SHARED.clear()
    warm = {c: remnant_gain(paper_plan, c, 0.2) for c in paper_plan.conditions}
    again = {c: remnant_gain(paper_plan, c, 0.2) for c in paper_plan.conditions}
    monkeypatch.setattr(closed_loop, "_response", lambda block, w, dt: block.frequency_response(w, dt))
    fresh = {c: remnant_gain(paper_plan, c, 0.2) for c in paper_plan.conditions}
    assert warm == again == fresh and len(set(fresh.values())) == len(fresh)
