"""Batched closed-loop runs of the simulated pilot for the Monte Carlo study (paper Sec. III.C).

This is not a second simulator: :func:`simulate_block` drives the experiment's own tick unit
(:class:`hoexp.tick.TrackingLoop` with forcing functions, Kc/s^2 and washout, the
:class:`hoexp.platform.PlatformModel` with its 30 ms delay and the
:class:`hoexp.inputs.ModelPilotSource`) with :func:`hoexp.clock.run_ticks` and the
:class:`hoexp.clock.FastClock`, a batch of independent realizations at once. Each
realization has its own remnant seed (:func:`realization_seed`), so its signals do not depend
on which batch it is stepped in.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from hoexp.errors import UsageError
from hoexp.plan import Plan
from hoexp.sim.clock import FastClock, run_ticks
from hoexp.sim.platform import PlatformModel
from hoexp.sim.sources import ModelPilotSource
from hoexp.sim.tick import TrackingLoop

__all__ = ["WindowSignals", "average_runs_of", "f_n_key", "realization_seed", "run_seeds", "simulate_block", "with_kc"]


def f_n_key(f_n: float) -> int:
    """F_n in millionths: the identity of a noise level in seeds, file names and tables."""
    return round(float(f_n) * 1e6)


def condition_key(condition: str) -> int:
    """A stable integer for a condition name (CRC-32 of its UTF-8 bytes).

    Derived from the name, not from the condition's position in the plan, so a subset of
    conditions (``--conditions C3``) or a reordered plan gives the same realizations.
    """
    return zlib.crc32(condition.encode("utf-8"))


def realization_seed(seed: int, condition: str, f_n: float, realization: int) -> np.random.SeedSequence:
    """The remnant seed of one realization.

    ``SeedSequence([seed, crc32(condition), round(f_n * 1e6), realization])``: any realization
    can be recomputed on its own, and neither the batch it is stepped in nor the other
    conditions, noise levels or realization counts of the study change it. Kc is deliberately
    not part of the seed: studies at different Kc use common random numbers.

    Parameters
    ----------
    seed : int
        Study seed (>= 0).
    condition : str
        Condition name.
    f_n : float
        Noise intensity F_n.
    realization : int
        Realization index (>= 0).

    Returns
    -------
    numpy.random.SeedSequence

    Examples
    --------
    >>> s = realization_seed(1, "C3", 0.15, 7)
    >>> s.entropy == realization_seed(1, "C3", 0.15000000001, 7).entropy
    True
    """
    return np.random.SeedSequence([int(seed), condition_key(condition), f_n_key(f_n), int(realization)])


def run_seeds(seed: int, condition: str, f_n: float, realization: int, n_runs: int = 1) -> list[np.random.SeedSequence]:
    """The remnant seeds of the `n_runs` runs averaged into one realization (``--average-runs``).

    Run 0 is :func:`realization_seed` itself, run ``j >= 1`` has
    ``SeedSequence([seed, crc32(condition), round(f_n * 1e6), realization, j])``. So ``n_runs = 1``
    is exactly the single-run study, and studies with different numbers of averaged runs use
    common random numbers: run 0 of every averaged realization is the single-run realization.

    Examples
    --------
    >>> one = run_seeds(1, "C3", 0.15, 7)
    >>> five = run_seeds(1, "C3", 0.15, 7, 5)
    >>> one[0].entropy == five[0].entropy == realization_seed(1, "C3", 0.15, 7).entropy
    True
    >>> five[4].entropy[-2:]
    [7, 4]
    """
    first = realization_seed(seed, condition, f_n, realization)
    return [first] + [np.random.SeedSequence([*first.entropy, int(j)]) for j in range(1, int(n_runs))]


def average_runs_of(data: dict) -> int:
    """The number of averaged runs a study folder's metadata or a result file records (1 if none:
    files written before ``--average-runs`` existed are single runs)."""
    return int(data.get("average_runs", 1))


def with_kc(plan: Plan, kc: float | None) -> Plan:
    """`plan` with ``controlled_element.gain_kc`` replaced by `kc` (unchanged for ``None``).

    Raises
    ------
    UsageError
        If `kc` is not a finite positive number (a :class:`~hoexp.errors.HoexpError`).
    """
    if kc is None:
        return plan
    kc = float(kc)
    if not (np.isfinite(kc) and kc > 0):
        raise UsageError(f"--kc {kc}: the controlled-element gain Kc must be a finite number > 0")
    element = plan.controlled_element.model_copy(update={"gain_kc": kc})
    return plan.model_copy(update={"controlled_element": element})


@dataclass(frozen=True)
class WindowSignals:
    """Measurement-window signals of a batch of runs, arrays of shape (batch, n_window).

    Attributes
    ----------
    u, e, x : ndarray
        Operator output, displayed error and controlled-element output (deg), as recorded.
    n : ndarray
        The remnant the pilot added to u (deg); only the simulation knows it.
    fs_hz : float
        Tick rate.
    """

    u: np.ndarray
    e: np.ndarray
    x: np.ndarray
    n: np.ndarray
    fs_hz: float

    @property
    def f_n_measured(self) -> np.ndarray:
        """var(n) / var(u) over the window, per realization."""
        return self.n.var(axis=1) / self.u.var(axis=1)

    def averaged(self, n_runs: int) -> WindowSignals:
        """Every `n_runs` consecutive rows averaged sample by sample into one row.

        Rows ``i * n_runs .. (i + 1) * n_runs - 1`` become row ``i``, averaged as
        :func:`hoexp.reports.report.analyze_average` averages recorded runs
        (``np.mean`` of the runs' windows over the run axis), so a simulated average and a
        recorded one of the same signals are equal bit for bit. ``n_runs = 1`` returns `self`.
        """
        n_runs = int(n_runs)
        if n_runs == 1:
            return self
        b = self.u.shape[0]
        if n_runs < 1 or b % n_runs:
            raise ValueError(f"{b} rows cannot be averaged in groups of {n_runs}")

        def avg(a):
            return np.stack([np.mean(a[i : i + n_runs], axis=0) for i in range(0, b, n_runs)])

        return WindowSignals(avg(self.u), avg(self.e), avg(self.x), avg(self.n), self.fs_hz)


def simulate_block(plan: Plan, condition: str, k_n: float, seeds) -> WindowSignals:
    """Run a batch of closed-loop realizations of one condition and return their windows.

    Parameters
    ----------
    plan : Plan
        Plan with a ``simulated_pilot`` section (Kc already applied, see :func:`with_kc`).
    condition : str
        Condition name.
    k_n : float
        Remnant intensity (:func:`hoexp.closed_loop.remnant_gain`).
    seeds : sequence of int or numpy.random.SeedSequence
        One remnant seed per realization; the batch size is ``len(seeds)``.

    Returns
    -------
    WindowSignals
    """
    seeds = list(seeds)
    b = len(seeds)
    if b == 0:
        raise ValueError("simulate_block needs at least one seed")
    loop = TrackingLoop(plan, condition, batch=b)
    source = ModelPilotSource(plan, condition, k_n=k_n, batch=b, seed=seeds)
    platform = PlatformModel(plan.platform, plan.timing.dt_s, batch=b)
    first, end = loop.window
    out = np.empty((4, end - first, b))
    remnant = source.pilot

    def sink(s):
        if first <= s.k < end:
            i = s.k - first
            out[0, i], out[1, i], out[2, i] = s.u, s.e, s.x
            # The remnant of this tick's u (the pilot stepped once, just before loop.step).
            out[3, i] = remnant.last_remnant

    run_ticks(loop, source, platform, FastClock(), sink, n_ticks=end)
    u, e, x, n = (np.ascontiguousarray(a.T) for a in out)
    return WindowSignals(u, e, x, n, float(plan.timing.tick_rate_hz))
