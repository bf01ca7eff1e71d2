"""An independent reference of the Monte Carlo closed loop (issue 14), to check ``hoexp montecarlo``.

The paper's loop written again from its equations with numpy/scipy only — none of ``hoexp.sim``:
continuous-time blocks discretised by zero-order hold at a fine step (default 1 kHz), delays as
whole fine steps, the operator continuous (no 100 Hz tick, no stick hold), the platform a pure
delay inside the output response's total τ_x (the delay counted once) unless ``--extra-delay-ms``
adds more:

    u = H_pe(s) e(t − τ_e) − K_px H_nm(s) ẋ_p(t − τ_x) + n,   ẋ_p = K_mf s/(s + ω_mf) ẋ
    x = Kc/s² (u + d),  d = f_d shaped by 1/Hc (so that f_d is the disturbance's effect on x)
    n = K_n ω_n³/((s² + 2ζ_n ω_n s + ω_n²)(s + ω_n)) w,  K_n such that E var(n) / E var(u) = F_n

The signals are sampled at the plan's tick rate and each realization is identified with hoexp's
ARX/mBIC engine (the engine was checked separately against an independent replication). Prints the
critical-c quartiles and the fraction selecting H_px at c = 1, 3, 5, 10, as ``hoexp montecarlo``
does, so the two can be compared::

    .venv/bin/python benchmarks/reference_loop.py --kc 4 --fn 0.2 --conditions C1,C2,C3 --realizations 200
    .venv/bin/hoexp montecarlo roggenkamper2016_yaw --kc 4 --fn 0.2 --conditions C1,C2,C3 --realizations 200
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.signal import cont2discrete, tf2ss


def _zoh(num, den, dt):
    a, b, c, d = tf2ss(num, den)
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), dt, method="zoh")
    return ad, bd, cd, dd


class Block:
    """A SISO LTI block for a batch: x' = A x + B u, y = C x + D u (ZOH at step dt)."""

    def __init__(self, num, den, dt, batch):
        self.a, self.b, self.c, self.d = _zoh(num, den, dt)
        self.x = np.zeros((self.a.shape[0], batch))

    def step(self, u):
        y = (self.c @ self.x)[0] + self.d[0, 0] * u
        self.x = self.a @ self.x + self.b * u
        return y


class Delay:
    """A pure delay of n fine steps for a batch."""

    def __init__(self, n, batch):
        self.buf = np.zeros((max(int(n), 0) + 1, batch))
        self.i = 0

    def step(self, u):
        self.buf[self.i] = u
        self.i = (self.i + 1) % len(self.buf)
        return self.buf[self.i].copy()


def forcing(sines, omega_m):
    a = np.array([s.amplitude_deg for s in sines])
    w = np.array([s.n for s in sines]) * omega_m
    p = np.array([s.phase_rad for s in sines])
    return a, w, p


def envelope(t, fade_in, out_start, fade_out):
    env = np.ones_like(t)
    if fade_in > 0:
        env *= 0.5 * (1 - np.cos(np.pi * np.clip(t / fade_in, 0, 1)))
    if fade_out > 0:
        env *= 0.5 * (1 + np.cos(np.pi * np.clip((t - out_start) / fade_out, 0, 1)))
    return env


def simulate(plan, condition, k_n, rng_seeds, fine_hz, extra_delay_s=0.0):
    """Closed loop of one condition, a batch of realizations; returns u, e, x, n at the tick rate."""
    tm = plan.timing
    dt = 1.0 / fine_hz
    m = round(fine_hz / tm.tick_rate_hz)
    n_fine = tm.n_ticks * m
    t = np.arange(n_fine) * dt
    env = envelope(t, tm.fade_in_s, tm.run_in_s + tm.measurement_window_s, tm.fade_out_s)
    kc = plan.controlled_element.gain_kc
    at, wt, pt = forcing(plan.forcing.target, tm.omega_m_rad_s)
    ad, wd, pd = forcing(plan.forcing.disturbance, tm.omega_m_rad_s)
    f_t = env * (np.sin(np.multiply.outer(t, wt) + pt) @ at)
    # d such that Kc/s^2 d = f_d: amplitude A w^2 / Kc, phase + pi
    d_in = env * (np.sin(np.multiply.outer(t, wd) + pd + np.pi) @ (ad * wd**2 / kc))
    b = len(rng_seeds)
    p = plan.simulated_pilot.parameters[condition]
    r = plan.simulated_pilot.remnant
    cond = plan.conditions[condition]
    wnm2 = p.omega_nm_rad_s**2
    nm = [1.0, 2 * p.zeta_nm * p.omega_nm_rad_s, wnm2]
    h_pe = Block([p.k_pe * p.t_lead_s * wnm2, p.k_pe * wnm2], nm, dt, b)
    delay_e = Delay(round(p.tau_e_s * fine_hz), b)
    motion = cond.has_motion or cond.display == "pursuit"
    use_x = p.k_px > 0 and motion
    if use_x:
        h_px = Block([p.k_px * wnm2], nm, dt, b)
        delay_x = Delay(round((p.tau_x_s + extra_delay_s) * fine_hz), b)
        if cond.has_motion:
            w_mf = cond.motion.omega_mf_rad_s
            washout = Block([cond.motion.k_mf, 0.0], [1.0, w_mf], dt, b)  # on the rate x_dot
    wn, zn = r.omega_n_rad_s, r.zeta_n
    h_n = Block([wn**3], np.polymul([1, 2 * zn * wn, wn * wn], [1, wn]), dt, b)
    rngs = [np.random.default_rng(s) for s in rng_seeds]
    # white noise of unit variance per *tick*, held over the tick's fine steps (band-limited like the experiment)
    w_ticks = np.stack([g.standard_normal(tm.n_ticks) for g in rngs], axis=1)
    xs = np.zeros((2, b))  # x, x_dot: exact double integrator over a fine step
    out = np.empty((4, tm.n_ticks, b))
    for j in range(n_fine):
        x, xd = xs
        e = f_t[j] - x
        u = h_pe.step(delay_e.step(e))
        if use_x:
            rate = washout.step(xd) if cond.has_motion else xd
            u = u - h_px.step(delay_x.step(rate))
        n = k_n * h_n.step(w_ticks[j // m])
        u = u + n
        if j % m == 0:
            out[:, j // m] = e, u, x, n
        acc = kc * (u + d_in[j])
        xs = np.array([x + dt * xd + 0.5 * dt * dt * acc, xd + dt * acc])
    lo, hi = tm.n_run_in, tm.n_run_in + tm.n_window
    e, u, x, n = (np.ascontiguousarray(a[lo:hi].T) for a in out)
    return u, e, x, n


def calibrate_k_n(plan, condition, f_n, fine_hz, extra_delay_s, n=20):
    """K_n with E var(n) / E var(u) = F_n, by superposition (the loop is linear)."""
    u0, _, _, _ = simulate(plan, condition, 0.0, [0], fine_hz, extra_delay_s)
    u1, _, _, n1 = simulate(plan, condition, 1.0, list(range(10_000, 10_000 + n)), fine_hz, extra_delay_s)
    u_noise = u1 - u0  # the remnant's part of u at K_n = 1
    p_f, q, r = u0.var(), u_noise.var(axis=1).mean(), n1.var(axis=1).mean()
    return float(np.sqrt(f_n * p_f / (r - f_n * q)))


def main(argv=None) -> None:
    from hoexp.analysis.grid import ArxGrid
    from hoexp.montecarlo.simulate import WindowSignals, with_kc
    from hoexp.montecarlo.study import _identify_one
    from hoexp.plan import load_plan, resolve_plan_path
    from hoexp.reports.report import C_SWEEP

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="roggenkamper2016_yaw", help="plan name or file")
    ap.add_argument("--kc", type=float, default=4.0, help="controlled-element gain Kc, 1/s^2")
    ap.add_argument("--fn", type=float, default=0.2, help="remnant intensity F_n")
    ap.add_argument("--conditions", default="C1,C2,C3", help="comma-separated conditions")
    ap.add_argument("--realizations", type=int, default=100, help="realizations per condition")
    ap.add_argument("--fine-hz", type=float, default=1000.0, help="simulation rate, Hz (a multiple of the tick rate)")
    ap.add_argument("--extra-delay-ms", type=float, default=0.0, help="motion delay added to tau_x, ms")
    ap.add_argument("--batch", type=int, default=50, help="realizations simulated together")
    args = ap.parse_args(argv)
    plan = with_kc(load_plan(resolve_plan_path(args.plan)), args.kc)
    grid = ArxGrid()  # the paper's 43,680 models, as `hoexp montecarlo`
    extra = args.extra_delay_ms / 1e3
    print(
        f"reference loop: Kc = {args.kc:g}, F_n = {args.fn:g}, {args.fine_hz:g} Hz, extra delay {args.extra_delay_ms:g} ms"
    )
    print("condition  K_n      F_n meas  H_px% c=1  c=3  c=5  c=10   critical c q25 / median / q75")
    for cond in args.conditions.split(","):
        t0 = time.perf_counter()
        k_n = calibrate_k_n(plan, cond, args.fn, args.fine_hz, extra)
        crit, sel, f_meas = [], [], []
        for start in range(0, args.realizations, args.batch):
            seeds = [[20261217, i] for i in range(start, min(start + args.batch, args.realizations))]
            u, e, x, n = simulate(plan, cond, k_n, seeds, args.fine_hz, extra)
            sig = WindowSignals(u, e, x, n, float(plan.timing.tick_rate_hz))
            f_meas.extend(sig.f_n_measured)
            for i in range(len(seeds)):
                res = _identify_one(sig, i, grid)
                crit.append(float(res["critical_c"]) if res["critical_c"] != "inf" else np.inf)
                sel.append(res["output_response"])
        sel = np.array(sel)
        at = [sel[:, int(np.argmin(np.abs(C_SWEEP - c)))].mean() * 100 for c in (1, 3, 5, 10)]
        q = np.percentile(crit, [25, 50, 75])
        print(
            f"{cond:<9}  {k_n:.4f}   {np.mean(f_meas):.4f}   "
            + "  ".join(f"{a:5.0f}" for a in at)
            + f"    {q[0]:6.2f} / {q[1]:6.2f} / {q[2]:6.2f}   ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
