"""The operator-model fit on closed-loop data of the simulated pilot (issue 22).

A noiseless pilot is recovered to the discretisation's accuracy in every condition; with a
remnant (F_n = 0.15, C3), the coloured-residual 95 % bounds match the spread of the estimates
over repeated remnant realisations, and the plain s^2 (J^T J)^-1 bounds do not.
"""

import numpy as np
import pytest

from hoexp.analysis.opfit import fit_operator, prepare
from hoexp.analysis.opfit_ci import Z95, coloured_covariance, plain_covariance
from hoexp.sim.clock import FastClock, run_ticks
from hoexp.sim.closed_loop import remnant_gain
from hoexp.sim.platform import PlatformModel
from hoexp.sim.sources import ModelPilotSource
from hoexp.sim.tick import TrackingLoop

N_REALISATIONS = 30


def simulate_records(plan, condition, f_n, seeds):
    """Whole records (run-in included) of a batch of closed-loop runs: u, e, x (batch, T) and the window."""
    seeds = list(seeds)
    loop = TrackingLoop(plan, condition, batch=len(seeds))
    k_n = remnant_gain(plan, condition, f_n) if f_n > 0 else 0.0
    src = ModelPilotSource(plan, condition, k_n=k_n, batch=len(seeds), seed=seeds)
    first, end = loop.window
    out = np.empty((3, end, len(seeds)))

    def sink(s):
        out[0, s.k], out[1, s.k], out[2, s.k] = s.u, s.e, s.x

    run_ticks(
        loop, src, PlatformModel(plan.platform, plan.timing.dt_s, batch=len(seeds)), FastClock(), sink, n_ticks=end
    )
    return out[0].T, out[1].T, out[2].T, first, end


def _prepared(plan, condition, u, e, x, first, end):
    c = plan.conditions[condition]
    if c.has_motion:
        return prepare(u, e, x, 100.0, start=first, end=end, washout=(c.motion.k_mf, c.motion.omega_mf_rad_s))
    return prepare(u, e, x if c.display == "pursuit" else None, 100.0, start=first, end=end)


@pytest.mark.parametrize("condition", ["C0", "C1", "C3", "P0"])
def test_noiseless_pilot_is_recovered(paper_plan, condition):
    u, e, x, first, end = simulate_records(paper_plan, condition, 0.0, [1])
    fit = fit_operator(_prepared(paper_plan, condition, u[0], e[0], x[0], first, end))
    truth = paper_plan.simulated_pilot.parameters[condition].model_dump()
    # the pilot is discretised (first-order hold, linearly interpolated delays); the fit is continuous
    for key, value in fit.as_dict().items():
        assert value == pytest.approx(truth[key], rel=3e-3), key
    assert fit.vaf > 99.99


@pytest.fixture(scope="module")
def c3_realisations(paper_plan):
    u, e, x, first, end = simulate_records(paper_plan, "C3", 0.15, range(100, 100 + N_REALISATIONS))
    fits = [fit_operator(_prepared(paper_plan, "C3", u[i], e[i], x[i], first, end)) for i in range(len(u))]
    truth = paper_plan.simulated_pilot.parameters["C3"].model_dump()
    return fits, np.array([truth[k] for k in fits[0].keys])


def test_coloured_bounds_match_the_spread_of_realisations(c3_realisations):
    fits, truth = c3_realisations
    est = np.array([f.theta for f in fits])
    sigma = np.array([np.sqrt(np.diag(coloured_covariance(f.jac, f.residual, max_lag=500))) for f in fits])
    plain = np.array([np.sqrt(np.diag(plain_covariance(f.jac, f.residual))) for f in fits])
    sd = est.std(axis=0, ddof=1)
    ratio = sigma.mean(axis=0) / sd
    inside = np.abs(est - truth) <= Z95 * sigma
    bias = est.mean(axis=0) / truth - 1
    print(f"\n{N_REALISATIONS} realisations, C3, F_n = 0.15")
    for j, key in enumerate(fits[0].keys):
        print(
            f"  {key:15s} ratio {ratio[j]:.2f} (plain {plain.mean(0)[j] / sd[j]:.2f}) "
            f"coverage {inside[:, j].mean():.2f} bias {100 * bias[j]:+.1f} %"
        )
    print(f"  coverage of the truth, all parameters: {inside.mean():.3f}")
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio
    assert np.all(plain.mean(axis=0) / sd < 0.5)  # the white-residual bounds are far too narrow
    assert inside.mean() > 0.8  # nominal 0.95; the closed-loop bias of output error costs some
    assert np.all(inside.mean(axis=0) >= 0.6)
