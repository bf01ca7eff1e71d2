"""The whole tick in one compiled call, where every part of it runs in-process.

A run of the simulated pilot (:class:`~hoexp.sim.sources.ModelPilotSource`) on the in-process
platform model (:class:`~hoexp.sim.platform.PlatformModel`, a pure delay) has no outside party
within a tick: the pilot acts on the observation, the world steps, the platform delays the
setpoint. :class:`CompiledTick` does the three in one call of :func:`~hoexp.sim.kernels.tick_step`,
which inlines the very row code of the three kernels the objects' own ``step`` methods call (the
same arithmetic, in the same order, bit for bit: ``tests/unit/test_tick_kernels.py``), and leaves
the three objects as their ``step`` methods would have (:meth:`CompiledTick.sync`).

:func:`~hoexp.sim.clock.run_ticks` takes this path under any clock whenever :func:`compiled_tick`
offers one, and the objects' own calls otherwise (a human's stick, the platform process over
zenoh, actuator dynamics, a return to neutral under way).
"""

from __future__ import annotations

import numpy as np

from hoexp.sim.kernels import (
    RATE_MOTION,
    RATE_NONE,
    RATE_X_DOT,
    ROW_PILOT,
    TICK_ROWS,
    tick_step,
)
from hoexp.sim.platform import PlatformModel
from hoexp.sim.sources import ModelPilotSource
from hoexp.sim.tick import TrackingLoop

__all__ = ["CompiledTick", "compiled_tick"]

_RATE_COLUMN = {"motion": RATE_MOTION, "x_dot": RATE_X_DOT, None: RATE_NONE}


def compiled_tick(loop: TrackingLoop, source, platform) -> CompiledTick | None:
    """The compiled whole tick of these three objects (in their present state), or None where a
    part of the tick is not in-process compiled code."""
    if type(source) is not ModelPilotSource or "act" in vars(source) or type(platform) is not PlatformModel:
        return None
    delay = platform.compiled_delay
    if delay is None or source.pilot.batch != loop.batch or platform.batch != loop.batch:
        return None
    return CompiledTick(loop, source, platform, delay)


class CompiledTick:
    """Steps `loop`, `source` and `platform` one tick per call, as ``loop.step(source.act(obs))``
    and ``platform.step(loop.setpoint)`` would (build it with :func:`compiled_tick`).

    A call returns the tick's :class:`~hoexp.sim.signals.TickSample` fields but the two timing
    ones; the pilot's ``last_remnant`` follows every tick, the loop's and the platform's other
    state at :meth:`sync` (call it before the objects are used on their own again).
    """

    def __init__(self, loop: TrackingLoop, source: ModelPilotSource, platform: PlatformModel, delay: tuple):
        loop.report_platform(platform.latest_state())  # what the tick would take first
        self.loop, self.pilot, self.platform = loop, source.pilot, platform
        self.n_ticks = loop.n_ticks
        self.carry = loop.carried()
        self.rate_column = _RATE_COLUMN[source.rate_from]
        k_n, *pilot_arrays = self.pilot.kernel_args()
        self._args = (k_n, source.scale, *pilot_arrays, *loop.kernel_args(), *delay, self.carry)
        self._out: np.ndarray | None = None
        self._k = -1

    def __call__(self, k: int) -> tuple:
        """Step tick `k`; return its TickSample fields but the timing ones."""
        if k > self.n_ticks:
            raise IndexError(f"tick {k} is past the run's last tick {self.n_ticks}")
        noise, j = self.pilot.noise_row()
        out = np.empty((TICK_ROWS, self.carry.shape[0]))
        tick_step(k, self.rate_column, j, noise, *self._args, out)
        self.pilot.stepped_in(out, ROW_PILOT + 1)
        self._out, self._k = out, k
        return self.loop.values(k, out)

    def sync(self) -> None:
        """Leave the loop and the platform as their own ``step`` calls would have (after the last tick)."""
        out = self._out
        if out is None:  # no tick since the last sync
            return
        self._out = None
        reported = self.carry[:, 3:6].copy()  # the platform's state as reported after the last tick
        self.loop.stepped_in(self._k, out, reported)
        self.platform.stepped_in(self.loop.setpoint, reported)
