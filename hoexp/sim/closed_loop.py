"""Frequency-domain view of the simulated closed loop: crossover, phase margin, remnant gain.

Everything here is computed from the *implemented* discrete blocks (the same objects the
tick steps), so what it predicts is what the simulation does. With v = u + f_d,input the
input of Hc, the loop of Figs. 1a/2a is

    U (1 + L) = H_pe F_t - L D + N,    L = H_pe G + H_px R,

with G the ZOH double integrator from v to x, R the path from v to the perceived rate
(Kc * washout rate * platform delay for motion, the output rate for pursuit, 0 without
an output response) and D the disturbance at the Hc input (G D = F_d).

The remnant intensity K_n follows in closed form: with P the power of u due to the
forcing functions and R_n, Q_n the variances of n and of its part of u per unit K_n^2,
F_n = K_n^2 R_n / (P + K_n^2 Q_n), i.e. K_n^2 = F_n P / (R_n - F_n Q_n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoexp.plan import Plan
from hoexp.sim import forcing
from hoexp.sim.lti import DiscreteLTI
from hoexp.sim.pilot import for_condition as pilot_for_condition
from hoexp.sim.platform import PlatformModel
from hoexp.sim.vehicle import ControlledElement, Washout


@dataclass(frozen=True)
class LoopResponses:
    """Discrete frequency responses at `omega_rad_s` of one condition's loop blocks."""

    omega_rad_s: np.ndarray
    h_pe: np.ndarray
    """Pilot error response, delay included (from e to u)."""
    h_px: np.ndarray
    """Pilot output response on the perceived rate (u = ... - h_px * rate)."""
    g: np.ndarray
    """Hc from v to x."""
    r: np.ndarray
    """From v to the perceived rate x_p_rate."""
    h_n: np.ndarray
    """Remnant filter per unit K_n."""

    @property
    def open_loop(self) -> np.ndarray:
        """L = H_pe G + H_px R (loop broken at the pilot output)."""
        return self.h_pe * self.g + self.h_px * self.r


_SHARED: dict[tuple, np.ndarray] = {}
"""Frequency responses of blocks that are the same in every condition of a plan (the controlled
element, the remnant filter), by the block's matrices, dt and the frequencies; read-only."""


def _response(block: DiscreteLTI, w: np.ndarray, dt: float) -> np.ndarray:
    """``block.frequency_response(w, dt)``, computed once for the same matrices, `dt` and `w`."""
    key = (*((m.shape, m.tobytes()) for m in (block.ad, block.bd, block.cd, block.dd)), dt, w.tobytes())
    response = _SHARED.get(key)
    if response is None:
        response = block.frequency_response(w, dt)
        response.setflags(write=False)
        while len(_SHARED) >= 8:
            _SHARED.pop(next(iter(_SHARED)))
        _SHARED[key] = response
    return response


def loop_responses(plan: Plan, condition: str, omega_rad_s) -> LoopResponses:
    """Frequency responses of the blocks the tick steps for `condition`."""
    sp = plan.simulated_pilot
    if sp is None:
        raise ValueError(f"plan {plan.name!r} has no simulated_pilot section")
    dt = plan.timing.dt_s
    w = np.asarray(omega_rad_s, float).ravel()
    cond = plan.conditions[condition]
    pilot = pilot_for_condition(plan, condition, k_n=1.0)
    element = ControlledElement(plan.controlled_element.gain_kc, dt)
    g_full = _response(element, w, dt)[:, :, 0]
    g, g_rate = g_full[:, 0], g_full[:, 1]
    h_pe = pilot.delay_e.frequency_response(w, dt) * pilot.error_response.frequency_response(w, dt)[:, 0, 0]
    h_px = np.zeros_like(h_pe)
    r = np.zeros_like(h_pe)
    if pilot.has_output_response:
        h_px = pilot.delay_x.frequency_response(w, dt) * pilot.output_response.frequency_response(w, dt)[:, 0, 0]
        if cond.has_motion:
            washout = Washout(cond.motion.k_mf, cond.motion.omega_mf_rad_s, dt)
            rate = plan.controlled_element.gain_kc * washout.frequency_response(w, dt)[:, 1, 0]
            r = rate * PlatformModel(plan.platform, dt).observed_rate_response(w, dt)
        elif cond.display == "pursuit":
            r = g_rate
    h_n = _response(pilot.remnant_filter, w, dt)[:, 0, 0]
    return LoopResponses(w, h_pe, h_px, g, r, h_n)


@dataclass(frozen=True)
class Margins:
    crossover_rad_s: float
    """Highest frequency where |L| = 1, rad/s."""
    phase_margin_deg: float
    """180 deg + phase of L at the crossover, deg."""


def margins(plan: Plan, condition: str) -> Margins:
    """Crossover frequency and phase margin of L = H_pe G + H_px R (discrete, as simulated)."""
    dt = plan.timing.dt_s
    w = np.geomspace(1e-2, np.pi / dt * (1 - 1e-9), 100_000)
    ell = loop_responses(plan, condition, w).open_loop
    mag = np.abs(ell)
    i = np.nonzero(mag >= 1.0)[0][-1]
    lw, lm = np.log(w[i : i + 2]), np.log(mag[i : i + 2])
    wc = float(np.exp(lw[0] - lm[0] * (lw[1] - lw[0]) / (lm[1] - lm[0])))
    phase = np.angle(loop_responses(plan, condition, [wc]).open_loop[0])  # in (-pi, pi]
    return Margins(wc, float(np.degrees(phase) + 180.0))


def impulse_response_peak(plan: Plan, condition: str, duration_s: float = 60.0) -> tuple[float, float]:
    """Stability check by simulation: peak |x| of the closed loop's response to a stick impulse
    in the first and in the last 10 s of `duration_s` (a stable loop decays: last << first).

    Runs the real tick twice, with and without a 1-deg one-tick stick impulse, with the
    noiseless pilot; by linearity the difference is the impulse response.
    """
    from hoexp.sim.clock import FastClock, run_ticks
    from hoexp.sim.sources import ModelPilotSource
    from hoexp.sim.tick import TrackingLoop

    n = int(round(duration_s / plan.timing.dt_s))
    runs = []
    for impulse in (0.0, 1.0):
        loop = TrackingLoop(plan, condition)
        loop.n_ticks = min(loop.n_ticks, n)
        pilot = ModelPilotSource(plan, condition, k_n=0.0)

        class Kicked:  # used within this iteration only
            def reset(self, seed=None):
                pilot.reset(seed)  # noqa: B023

            def act(self, obs):
                return pilot.act(obs) + (impulse if obs.k == 10 else 0.0)  # noqa: B023

        xs = []
        run_ticks(
            loop,
            Kicked(),
            PlatformModel(plan.platform, plan.timing.dt_s),
            FastClock(),
            lambda s: xs.append(float(s.x[0])),  # noqa: B023
            n_ticks=loop.n_ticks,
        )
        runs.append(np.array(xs))
    diff = np.abs(runs[1] - runs[0])
    m = int(10.0 / plan.timing.dt_s)
    return float(diff[:m].max()), float(diff[-m:].max())


def forcing_power_in_u(plan: Plan, condition: str) -> float:
    """Variance of u due to the forcing functions alone (steady state, periodic window)."""
    t = plan.timing
    wt = np.array([s.n for s in plan.forcing.target]) * t.omega_m_rad_s
    at = np.array([s.amplitude_deg for s in plan.forcing.target])
    wd = np.array([s.n for s in plan.forcing.disturbance]) * t.omega_m_rad_s
    ad = np.array([s.amplitude_deg for s in plan.forcing.disturbance])
    lt = loop_responses(plan, condition, wt)
    ld = loop_responses(plan, condition, wd)
    d_amp = ad / np.abs(forcing.discrete_double_integrator_response(wd, plan.controlled_element.gain_kc, t.dt_s))
    u_t = np.abs(lt.h_pe / (1 + lt.open_loop)) * at
    u_d = np.abs(ld.open_loop / (1 + ld.open_loop)) * d_amp
    return float(np.sum(u_t**2) / 2 + np.sum(u_d**2) / 2)


def _noise_variances(plan: Plan, condition: str, n_freq: int = 1 << 16) -> tuple[float, float]:
    """(var(n), var of n's part of u) per unit K_n^2, for unit-variance white noise w[k]."""
    dt = plan.timing.dt_s
    theta = (np.arange(n_freq) + 0.5) * np.pi / n_freq  # midpoint rule on (0, pi)
    lr = loop_responses(plan, condition, theta / dt)
    r_n = float(np.mean(np.abs(lr.h_n) ** 2))
    q_n = float(np.mean(np.abs(lr.h_n / (1 + lr.open_loop)) ** 2))
    return r_n, q_n


def remnant_gain(plan: Plan, condition: str, f_n: float) -> float:
    """Remnant intensity K_n that gives F_n = var(n) / var(u) = `f_n` in `condition`.

    Raises
    ------
    ValueError
        If `f_n` is outside [0, 1) or cannot be reached in this loop.
    """
    if not 0 <= f_n < 1:
        raise ValueError(f"f_n = {f_n} must lie in [0, 1)")
    if f_n == 0:
        return 0.0
    p = forcing_power_in_u(plan, condition)
    r_n, q_n = _noise_variances(plan, condition)
    denom = r_n - f_n * q_n
    if denom <= 0:
        raise ValueError(
            f"F_n = {f_n} cannot be reached in condition {condition}: the loop amplifies the "
            f"remnant so much that var(n)/var(u) stays below {r_n / q_n:.3f}"
        )
    return float(np.sqrt(f_n * p / denom))


def averaged_f_n(plan: Plan, condition: str, f_n: float, n_runs: int) -> float:
    """F_n of the sample-by-sample average of `n_runs` runs that each have F_n = `f_n`.

    The runs share the forcing functions, so in a linear loop their average is one run whose
    remnant has 1/`n_runs` of the variance. With the per-run F = K^2 R / (P + K^2 Q) (P: forcing
    power in u; R, Q: variance of n and of its part of u per unit K_n^2):

        F_avg = F R / (N R - (N - 1) F Q)

    Examples
    --------
    ``averaged_f_n(plan, "C3", 0.15, 1) == 0.15``; for N = 5 it is 0.038 (Q/R = 1.74 at Kc = 10).
    """
    n_runs = int(n_runs)
    if n_runs < 1:
        raise ValueError(f"n_runs = {n_runs} must be >= 1")
    if n_runs == 1 or f_n == 0:
        return float(f_n)
    r_n, q_n = _noise_variances(plan, condition)
    return float(f_n * r_n / (n_runs * r_n - (n_runs - 1) * f_n * q_n))
