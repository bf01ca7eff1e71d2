"""Fixed, simple references for ``benchmarks/run.py``: the same work, done plainly.

Each benchmark of :mod:`suite` is divided by one of these, measured in the same process and the
same run, so that a slower or busier machine moves both and their ratio stays. None of them calls
the code that the optimisations touch (``hoexp.sim``, ``hoexp.recording``, the ARX grid path,
``hoexp.analysis.opfit``): do not speed them up, or every recorded ratio changes meaning.

* the tick: :func:`reference_loop.simulate` (numpy state-space blocks stepped in a Python loop)
  at the plan's tick rate, batch of one;
* the recording of a tick: a protobuf message built per tick, ``SerializeToString`` and
  ``mcap.writer.Writer.add_message`` (lz4 chunks), nothing else;
* the identification: the naive per-model path (:mod:`hoexp.analysis.reference`: own regressor
  matrix, ``numpy.linalg.lstsq``, ``scipy.signal.lfilter``) on a fixed sample of the grid's models,
  extrapolated to all distinct fits;
* the fit: :func:`scipy.optimize.least_squares` (finite-difference Jacobian, numpy FFT model) of the
  operator model to a fixed record of the reference loop, from four fixed starting points;
* real-time lateness: a ``time.sleep`` loop at 100 Hz.

The timed functions take ``timer`` (default :func:`time.perf_counter`; ``run.py`` passes
:func:`time.process_time`, the process's CPU time, which other processes on the core do not inflate).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

__all__ = ["tick_us", "per_realization_s", "record_us", "naive_model_s", "fit_s", "sleep_loop_lateness_ms"]

N_FIELDS = 19
"""Fields of the reference tick message: ``k`` (int64), ``in_window`` (bool), 17 doubles (as a tick)."""


def tick_us(plan, condition: str, repeat: int = 1, timer=time.perf_counter) -> float:
    """Reference loop's cost of one tick at the plan's tick rate, batch of one, us (min of `repeat`)."""
    from reference_loop import simulate

    fine = float(plan.timing.tick_rate_hz)
    best = float("inf")
    for _ in range(repeat):
        t0 = timer()
        simulate(plan, condition, 1.0, [1], fine)
        best = min(best, timer() - t0)
    return best / plan.timing.n_ticks * 1e6


def per_realization_s(plan, condition: str, batch: int, repeat: int = 1, timer=time.perf_counter) -> float:
    """Reference loop's cost of one realization in a batch of `batch`, s (min of `repeat`)."""
    from reference_loop import simulate

    best = float("inf")
    for _ in range(repeat):
        t0 = timer()
        simulate(plan, condition, 1.0, list(range(batch)), float(plan.timing.tick_rate_hz))
        best = min(best, timer() - t0)
    return best / batch


def _message_class():
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    f = descriptor_pb2.FileDescriptorProto(name="bench/tick.proto", package="bench", syntax="proto3")
    m = f.message_type.add(name="Tick")
    t = descriptor_pb2.FieldDescriptorProto
    for i in range(N_FIELDS):
        kind = t.TYPE_INT64 if i == 0 else t.TYPE_BOOL if i == 2 else t.TYPE_DOUBLE
        m.field.add(name=f"f{i}", number=i + 1, type=kind, label=t.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("bench.Tick")), f


def record_us(n_ticks: int, repeat: int = 1, timer=time.perf_counter) -> float:
    """Cost of recording one tick plainly (build, serialize, ``add_message``; lz4), us (min of `repeat`)."""
    from mcap.writer import CompressionType, Writer

    cls, proto = _message_class()
    names = [f"f{i}" for i in range(N_FIELDS)]
    rng = np.random.default_rng(0)
    values = rng.standard_normal((n_ticks, N_FIELDS)).tolist()
    for k, row in enumerate(values):
        row[0], row[2] = k, k % 2 == 0
    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeat):
            with open(os.path.join(tmp, f"ref{r}.mcap"), "wb") as fh:
                w = Writer(fh, compression=CompressionType.LZ4)
                w.start(profile="", library="bench")
                sid = w.register_schema("bench.Tick", "protobuf", proto.SerializeToString())
                cid = w.register_channel("/tick", "protobuf", sid)
                t0 = timer()
                for k, row in enumerate(values):
                    ns = 1_000_000_000 + k * 10_000_000
                    w.add_message(cid, ns, cls(**dict(zip(names, row))).SerializeToString(), ns, k)
                w.finish()
                best = min(best, timer() - t0)
    return best / n_ticks * 1e6


def naive_model_s(u, e, x, first_row: int, orders, repeat: int = 1, timer=time.perf_counter) -> float:
    """Naive path's cost per model (fit, simulation, V), s: mean over `orders` (min of `repeat`)."""
    from bench_arx import naive_v

    best = float("inf")
    for _ in range(repeat):
        t0 = timer()
        for o in orders:
            naive_v(u, e, x, o, first_row)
        best = min(best, timer() - t0)
    return best / len(orders)


# -- the fit's reference problem -------------------------------------------------------------------

_TRUE = np.array([0.2899, 0.3662, 0.1767, 0.3168, 0.1223, 11.8858, 0.1406])
"""Table 4's C3 operator: K_pe, T_L (s), K_px, tau_e (s), tau_x (s), omega_nm (rad/s), zeta_nm."""


def fit_problem(plan):
    """The fixed record (u, e, x) of the reference loop, paper plan C3 (K_n = 0.5, seed 1), deg."""
    from reference_loop import simulate

    u, e, x, _ = simulate(plan, "C3", 0.5, [1], float(plan.timing.tick_rate_hz))
    return u[0], e[0], x[0]


def _residual(theta, u, e_f, x_f, w, n):
    k_pe, t_l, k_px, tau_e, tau_x, w_nm, z_nm = theta
    s = 1j * w
    h_nm = w_nm**2 / (s * s + 2 * z_nm * w_nm * s + w_nm**2)
    h_pe = k_pe * (t_l * s + 1) * np.exp(-s * tau_e) * h_nm
    h_px = k_px * s * np.exp(-s * tau_x) * h_nm
    return np.fft.irfft(h_pe * e_f - h_px * x_f, 2 * n)[:n] - u


STARTS = (1.2, 0.8, 1.5, 0.6)
"""The reference fit's starting points, as multiples of :data:`_TRUE` (a fixed multi-start)."""


def fit_s(record, fs_hz: float, repeat: int = 1, max_nfev: int = 200, timer=time.perf_counter) -> tuple[float, int]:
    """Plain least-squares fits of the operator model to `record`, one from each of :data:`STARTS`:
    ``(s, total nfev)`` (time: min of `repeat`)."""
    from scipy.optimize import least_squares

    u, e, x = record
    n = u.size
    e_f, x_f = np.fft.rfft(e, 2 * n), np.fft.rfft(x, 2 * n)
    w = 2 * np.pi * np.fft.rfftfreq(2 * n, 1.0 / fs_hz)
    best, nfev = float("inf"), 0
    for _ in range(repeat):
        t0 = timer()
        sols = [least_squares(_residual, _TRUE * f, args=(u, e_f, x_f, w, n), max_nfev=max_nfev) for f in STARTS]
        best, nfev = min(best, timer() - t0), sum(sol.nfev for sol in sols)
    return best, nfev


def sleep_loop_lateness_ms(seconds: float, rate_hz: float = 100.0) -> np.ndarray:
    """Start lateness of each tick of a plain ``time.sleep`` loop at `rate_hz` for `seconds`, ms."""
    dt = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    late = np.empty(n)
    perf = time.perf_counter
    t0 = perf() + dt
    for k in range(n):
        deadline = t0 + k * dt
        now = perf()
        if deadline > now:
            time.sleep(deadline - now)
        late[k] = perf() - deadline
    return late * 1e3


if __name__ == "__main__":  # `references.py sleep-p99 SECONDS`: the real-time benchmark's yardstick process
    if len(sys.argv) != 3 or sys.argv[1] != "sleep-p99":
        raise SystemExit("usage: references.py sleep-p99 SECONDS")
    print(f"{np.percentile(sleep_loop_lateness_ms(float(sys.argv[2])), 99):.6f}")
