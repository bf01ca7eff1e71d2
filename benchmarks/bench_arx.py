"""Benchmark of the full ARX grid identification on one dataset, against the naive path.

Usage::

    .venv/bin/python benchmarks/bench_arx.py [--repeat 7] [--naive 500] [--seed 0] [--warm-cache] [--floor]

Dataset: a linear closed loop like the paper's condition C3 (Table 4 operator, ``Kc = 10``
double integrator, Table 2 forcing functions, remnant through the Eq. 15 filter scaled to
``F_n = sigma_n^2 / sigma_u^2 = 0.15``), simulated at 100 Hz with 20 s run-in; the 81.92 s
window (8192 samples) is passed to :func:`hoexp.analysis.identify`, which decimates it to
2048 samples at 25 Hz and fits all 43,680 grid models (37,128 distinct fits).

Measured, on one core (all thread pools set to 1 before numpy/numba are imported):

* fast path: wall time of ``identify`` (min and median of ``--repeat`` calls, compiled);
* numba compile: the first call with an empty numba cache (a fresh ``NUMBA_CACHE_DIR``, unless
  ``--warm-cache``) minus a compiled call;
* naive reference: per model ``numpy.linalg.lstsq`` on its own regressor matrix plus
  ``scipy.signal.lfilter`` simulation and ``V`` (:mod:`hoexp.analysis.reference`), timed on a
  random sample of ``--naive`` distinct models and extrapolated to all 37,128 distinct fits;
* peak memory: ``tracemalloc`` peak of one ``identify`` call (numpy allocations) and the
  process peak RSS (``ru_maxrss``) after the fast runs;
* accuracy: max relative difference of ``V`` (stable models with finite ``V``) and of the
  coefficient vector over the sampled models.

Measured 2026-12-22 (issue 24 part 2) on a 2-core AMD EPYC VM (Zen 3, 2.45 GHz, AVX2, no
AVX-512), shared with other jobs, ``taskset -c 1 ... --warm-cache``: fast path 204 ms wall (min
of 9; 0.143 s on a quieter run), CPU time (``time.process_time``, min of 5) 188 ms, of which fit
36 ms (the refinement 19 ms), simulation 135 ms (FIR products ~70 ms at ~72 % of the FMA peak on
13 zero-padded lags, all-pole recursion ~52 ms at ~1.7 cycles per 4-model tap: load/store bound),
stability 1.6 ms, model table 2 ms. Naive path 0.61 ms/model (contended); max rel V diff 3.8e-11.
Tried without gain (results bit-identical, slower): splitting the simulation groups by
``n_be``/``n_bx`` class to cut the padding (smaller GEMMs and recursion loops cost more than the
~25 % fewer FIR flops save), time blocks of 32/128/256, two or three taps per recursion pass;
a contiguous ``R^T`` in the refinement (~1 ms) and ``fastmath`` reassociation of the fit (~4 ms,
coefficients change by up to 1e-6 absolute on ill-conditioned fits).
Also tried without gain (2026-12-22, second session; scratch kernels in ``/tmp/i24I/mine``):
per-``n_a`` recursion passes with the taps unrolled (one specialisation per ``n_a``) and the
error sum fused, 1.14x slower (bit-identical), 1.04x with classes {5-7}, {3-4}, {1-2} padded
(the per-row loop set-up and alias checks over 40-model slices cost more than the saved
stores; non-contiguous 2-D views or a flat buffer with computed offsets do not vectorise at
all, 1.7-2.9x slower); taps oldest first with the error fused into the ``a_1`` pass, 1.03x
slower (V within 6e-14); holding 4 models' history in scalars with time innermost: LLVM does
not SLP-vectorise it (scalar FMAs only), so register-resident history needs explicit SIMD.

Third session on it (2026-12-22, seventh session), quiet machine, ``taskset -c 1 ... --repeat 15
--warm-cache``: 190.8 / 187.9 ms before, **181.6 / 174.4 ms** after the recursion computes four
samples per pass with each model's 7 past outputs and coefficients in registers, taps oldest
first in two partial sums (``_kernels._recursion_4``; V within 1.1e-13 relative of the old kernel,
identical selections at 601 values of c on three datasets). Split of the simulation
(``/tmp``-scratch kernels, loaded): GEMM + error sum ~80 ms, old recursion ~55 ms, new ~40 ms.
Tried without gain: the same kernel specialised per ``n_a`` class (closures with a constant tap
count; LLVM vectorises the model loop only over ``range(M)`` on row views, not over a class's
``range(lo, hi)``; on sliced views it vectorises but 40-model classes leave most work to the scalar
remainder: 1.2x slower); the FIR part fused into the same pass (13 coefficient rows and 52 inputs:
too many pointers for LLVM's runtime alias checks, not vectorised). What is left for <= 0.1 s is
explicit SIMD (an llvmlite-level kernel or a compiled extension) for both the FIR and the recursion
without the 42 % zero padding of the FIR part.

Fourth session on it (2026-12-22, eighth session). ``--floor`` prints this core's dgemm rate
(39.1 GFLOP/s: 8 FMA per cycle at 2.445 GHz, the full AVX2 peak), the simulation's exact
arithmetic (FIR 566 M + recursion 304 M + error 38 M FMA: a 46.4 ms floor at that peak; the kernels
do 1,521 M with the padded taps, at ~61 % of the peak) and the CPU time per stage (quiet: resample
0.9, table 1.8, fit 31.8-36.5, stability 1.7, simulation 127, rest 4.5-8 ms). Done: the grid's
structure (model table, families, simulation groups) built once per grid, the coefficients
gathered inside the simulation kernel, the lower envelope without a three-key sort: results bit-
identical, ~175-183 -> ~160-164 ms (interleaved runs, the old tree via a worktree). Tried without
gain: explicit 4-lane SIMD (a numba type backed by LLVM ``<4 x double>`` with load/broadcast/FMA
intrinsics) in one fused pass per packet of 4 models that share their FIR regressors (n_a
descending in the lanes: exact FIR taps, recursion taps per packet, 87.5 % of lanes used, no
runtime alias checks): correct (V within 3.6e-11) but 1.25-1.4x slower than the matrix product +
register recursion, and its FIR part alone already slower than both together (a tap costs a
broadcast load, a coefficient load and loop control: ~2 cycles per vector FMA, where the dgemm
kernel reaches ~0.7); the recursion in two classes (7 taps for n_a >= 4, 3 taps below: 25 % fewer
FMAs) equal to the one 7-tap pass. So on this VM 0.1 s needs the simulation at >= 80 % of the FMA
peak on the exact work (100 - fit 32 - rest ~10 = ~58 ms for 46 ms of arithmetic) or the least
squares vectorised as well: hand-scheduled kernels beyond what numba's LLVM emits from loops.

Ninth session, another host: a Zen 1 EPYC (family 23, model 1, 2.0 GHz, 128-bit FMA units), quiet,
``taskset -c 1 ... --repeat 7 --warm-cache --floor``: fast path 668 ms (the eighth session's tree
before its change: 704 ms), dgemm 18.1 GFLOP/s, simulation floor 100.5 ms for the exact work;
stages: fit 45.8, simulation 586, rest 11 ms. The simulation runs at ~17 % of this core's peak
(61 % on the Zen 3 host): here 0.1 s lies below the arithmetic floor of the simulation plus the fit.

Tenth session (Zen 1 host): the simulation's time block 64 -> 16 (``batch._TIME_BLOCK``): the FIR
product of each block is OpenBLAS's dgemm of a (block x 13) by (13 x ~280 models) matrix, and on
this core it ran at 3.2 GFLOP/s for 64 rows but 5.9 for 16 (5.6 ms vs 2.5 ms per group of 280
models over 2,048 samples; 24 and 32 rows are as slow as 64); simulation 630 -> 317 ms, fast path
668 -> 392 ms (``taskset -c 1 ... --repeat 7 --warm-cache --floor``). Results bit-identical (V,
envelope and critical c on three datasets; any block that is a multiple of the recursion's four
rows gives the same bits). Not measured on the Zen 3 host (64 was its best of 32-256).

Twelfth session, another host: a Zen 5 EPYC (family 26, model 2, AVX-512, 2.6 GHz), quiet,
``taskset -c 1``. At the session's start (23ab26c) ``--repeat 7 --warm-cache --floor``: fast path
106.9 ms (median 108.5), dgemm 66.8 GFLOP/s, simulation 87.5 ms (floor 27.2 ms for the exact
work), fit 18.1 ms. Two changes, results bit-identical (V, coefficients, envelope and critical c on
seeds 0-2: 34.94, 35.58, 50.63): (1) the time block is measured once per process
(``batch.time_block``: the fastest of ``TIME_BLOCKS`` = 16, 64, 256; ~6 ms): here 16 -> 256,
simulation 83.5 -> 67.8 ms (the FIR products 56 -> 41 ms, the recursion 35 -> 29 ms; 512-2048 no
faster); (2) a family's members solved in lockstep (``_kernels._forward_members``,
``_backward_members``): the triangular solves are chains of divisions, one member after another
left the core waiting; ``fit_grid`` 18.0-19.9 -> 13.0-15.8 ms interleaved (with and without the
refinement, in one measurement before: 22.1-22.4 and 8.5-9.0 ms). Interleaved
``--repeat 9 --warm-cache``: 108.1 / 108.8 ms (23ab26c), 93.5 / 96.2 (block), 84.6 / 82.3 (both).
Tried without gain here, bit-identical: the recursion split at n_a = 4 (a 4-tap kernel on sliced
rows: 44.6 vs 33.3 ms), groups split by n_a or n_be class (smaller products and recursions cost more
than the 24 % / 15 % padding saved: 79-96 vs 72 ms), column-oriented forward substitution, the
refinement's dot products four at a time.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

THREAD_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=7, help="timed fast calls (default 7)")
    p.add_argument("--naive", type=int, default=500, help="models for the naive path (default 500)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--warm-cache", action="store_true", help="use the normal numba cache (no cold compile)")
    p.add_argument("--floor", action="store_true", help="also time the stages and print the work's arithmetic floor")
    return p.parse_args()


ARGS = _parse() if __name__ == "__main__" else None
for _v in THREAD_VARS:
    os.environ[_v] = "1"
if ARGS is not None and not ARGS.warm_cache:
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="hoexp-numba-")

import resource  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from hoexp.analysis import identify, resample  # noqa: E402
from hoexp.analysis import synthetic as syn  # noqa: E402
from hoexp.analysis.reference import naive_fit, naive_simulate  # noqa: E402

FS = 100.0
WINDOW = 8192
RUN_IN = 2000
KC = 10.0
C3 = dict(K_pe=0.2899, T_L=0.3662, K_px=0.1767, tau_e=0.3168, tau_x=0.1223, omega_nm=11.8858, zeta_nm=0.1406)


def dataset(seed: int, f_n: float = 0.15):
    """C3-like closed loop at 100 Hz; remnant scaled (by superposition) to the given F_n."""
    t = np.arange(WINDOW + RUN_IN) / FS
    T2 = syn.TABLE2
    f_t = syn.sum_of_sines(t, T2["n_t"], T2["A_t"], T2["phi_t"])
    w_d = 2 * np.pi * T2["n_d"] / syn.WINDOW_S
    d_in = syn.sum_of_sines(t, T2["n_d"], T2["A_d"] * w_d**2 / KC, T2["phi_d"])
    p = C3
    H_pe = syn.precision_model(p["K_pe"], p["T_L"], p["tau_e"], p["omega_nm"], p["zeta_nm"], FS)
    H_px = syn.output_response_model(p["K_px"], p["tau_x"], p["omega_nm"], p["zeta_nm"], FS)
    H_c = syn.double_integrator(KC, FS)
    n1 = signal.lfilter(*syn.remnant_filter(fs_hz=FS), np.random.default_rng(seed).standard_normal(t.size))
    forced = syn.simulate_closed_loop(H_pe, H_px, H_c, f_t, d_in, 0 * t, FS, run_in=RUN_IN)
    noise = syn.simulate_closed_loop(H_pe, H_px, H_c, 0 * t, 0 * t, n1, FS, run_in=RUN_IN)
    # F_n = K^2 var(n1) / var(u_f + K u_n)  (u_f and u_n nearly uncorrelated)
    k = np.sqrt(f_n * forced.u.var() / (noise.n.var() - f_n * noise.u.var()))
    cl = syn.simulate_closed_loop(H_pe, H_px, H_c, f_t, d_in, k * n1, FS, run_in=RUN_IN)
    return cl.u, cl.e, cl.x, float(cl.n.var() / cl.u.var())


def naive_v(u, e, x, orders, first_row):
    """Naive path for one model: lstsq fit, lfilter simulation, V on the second half."""
    a, b_e, b_x = naive_fit(u, e, x, orders, first_row)
    u_hat = naive_simulate(e, x, a, b_e, b_x, orders[3], orders[4])
    half = u.shape[0] // 2
    with np.errstate(all="ignore"):
        return float(np.mean((u_hat[half:] - u[half:]) ** 2)), np.r_[a, b_e, b_x]


def dgemm_rate(n: int = 1536, repeat: int = 5) -> float:
    """This core's double-precision matrix-product rate (flop/s): the practical FMA peak."""
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        a @ b
        best = min(best, time.process_time() - t0)
    return 2.0 * n**3 / best


def stages(u, e, x, repeat: int) -> dict:
    """CPU time (min of `repeat`) of each stage of :func:`identify` and of the whole call, s."""
    from hoexp.analysis import _kernels
    from hoexp.analysis.batch import fit_grid, simulate_grid
    from hoexp.analysis.grid import ArxGrid, model_table

    pt, best = time.process_time, {}
    for _ in range(repeat):
        t0 = pt()
        u25, e25, x25 = (np.ascontiguousarray(s) for s in resample(np.vstack([u, e, x]), FS))
        t1 = pt()
        grid = ArxGrid()
        table = model_table(grid)
        t2 = pt()
        fit = fit_grid(u25, e25, x25, grid, table)
        t3 = pt()
        _kernels.schur_cohn_stable(fit.a, fit.n_a)
        t4 = pt()
        simulate_grid(u25, e25, x25, fit)
        t5 = pt()
        identify(u, e, x, FS)
        t6 = pt()
        got = dict(
            resample=t1 - t0, table=t2 - t1, fit=t3 - t2, stability=t4 - t3, simulation=t5 - t4, identify=t6 - t5
        )
        best = {k: min(best.get(k, np.inf), v) for k, v in got.items()}
    best["rest"] = best["identify"] - sum(v for k, v in best.items() if k != "identify")
    return best


def print_floor(ident, u, e, x, repeat: int) -> dict:
    """The simulation's arithmetic at this core's matrix-product rate, next to the measured stages."""
    d = ident.models[ident.models["distinct"]]
    T = resample(np.vstack([u, e, x]), FS).shape[1]  # samples simulated per model (25 Hz)
    fma = {
        "FIR (exact taps n_be + n_bx)": float((d["n_be"] + d["n_bx"]).astype(float).sum() * T),
        "recursion (exact taps n_a)": float(d["n_a"].astype(float).sum() * T),
        "error sum (second half)": float(len(d) * ident.N),
    }
    padded = len(d) * T * int(d["n_be"].max() + d["n_bx"].max() + d["n_a"].max())
    rate = dgemm_rate()
    sim_floor = 2.0 * sum(fma.values()) / rate
    st = stages(u, e, x, repeat)
    print(f"dgemm rate     : {rate / 1e9:8.1f} GFLOP/s on this core (n = 1536, min of 5)")
    for k, v in fma.items():
        print(f"  {k:30s}: {v / 1e6:7.0f} M FMA")
    print(
        f"simulation floor: {sim_floor * 1e3:.1f} ms at that rate for the exact work "
        f"({sum(fma.values()) / 1e6:.0f} M FMA; the kernels do {padded / 1e6:.0f} M with the padded taps)"
    )
    print(f"stages (CPU, min of {repeat}): " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in st.items()))
    return dict(dgemm_gflops=rate / 1e9, simulation_floor_s=sim_floor, **{f"stage_{k}_s": v for k, v in st.items()})


def main(args):
    u, e, x, f_n = dataset(args.seed)
    print(f"dataset: C3-like closed loop, 100 Hz, {u.size} samples, F_n = {f_n:.3f}")

    t0 = time.perf_counter()
    ident = identify(u, e, x, FS)
    t_first = time.perf_counter() - t0

    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        ident = identify(u, e, x, FS)
        times.append(time.perf_counter() - t0)
    t_fast, t_med = min(times), float(np.median(times))
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    tracemalloc.start()
    identify(u, e, x, FS)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    m = ident.models
    n_distinct = int(m["distinct"].sum())
    u25, e25, x25 = resample(np.vstack([u, e, x]), FS)
    rng = np.random.default_rng(args.seed + 1)
    rows = rng.choice(np.flatnonzero(m["distinct"]), args.naive, replace=False)
    orders = [tuple(int(m[k][i]) for k in ("n_a", "n_be", "n_bx", "n_ke", "n_kx")) for i in rows]
    t0 = time.perf_counter()
    ref = [naive_v(u25, e25, x25, o, ident.first_row) for o in orders]
    t_naive_each = (time.perf_counter() - t0) / len(rows)
    t_naive = t_naive_each * n_distinct

    rel_v, rel_c = [], []
    for i, (v_ref, theta_ref) in zip(rows, ref):
        mod = ident.model(i)
        theta = np.r_[mod.a, mod.b_e, mod.b_x]
        rel_c.append(np.linalg.norm(theta - theta_ref) / np.linalg.norm(theta_ref))
        if mod.stable and np.isfinite(v_ref):
            rel_v.append(abs(mod.V - v_ref) / v_ref)

    print(
        f"grid: {ident.size} models ({n_distinct} distinct fits), N = {ident.N}, "
        f"fit rows {ident.first_row}..{ident.first_row + ident.n_fit_rows - 1}"
    )
    print(f"fast path      : {t_fast * 1e3:8.1f} ms (min of {args.repeat}), median {t_med * 1e3:.1f} ms")
    print(
        f"numba compile  : {max(t_first - t_fast, 0.0):8.2f} s  (first call {t_first:.2f} s, "
        f"{'warm cache' if args.warm_cache else 'empty cache'})"
    )
    print(
        f"naive path     : {t_naive:8.2f} s  ({t_naive_each * 1e3:.3f} ms/model x {n_distinct}, "
        f"from {len(rows)} models; x 43,680 rows: {t_naive_each * ident.size:.2f} s)"
    )
    print(f"speed-up       : {t_naive / t_fast:8.0f} x")
    print(f"peak memory    : {peak / 2**20:8.1f} MiB traced in identify(); process max RSS {rss_mib:.0f} MiB")
    print(
        f"max rel V diff : {max(rel_v):.2e} over {len(rel_v)} stable sampled models "
        f"(coefficients: {max(rel_c):.2e} over {len(rel_c)})"
    )
    print(
        f"selected c=1: {ident.selected(1.0).orders}, c=5: {ident.selected(5.0).orders}, "
        f"critical c = {ident.critical_c:.2f}"
    )
    floor = print_floor(ident, u, e, x, args.repeat) if args.floor else {}
    return dict(
        **floor,
        fast_s=t_fast,
        fast_median_s=t_med,
        compile_s=t_first - t_fast,
        naive_s=t_naive,
        ratio=t_naive / t_fast,
        traced_peak_mib=peak / 2**20,
        max_rss_mib=rss_mib,
        max_rel_v=max(rel_v),
        max_rel_coef=max(rel_c),
    )


if __name__ == "__main__":
    main(ARGS)
