"""The real-time clock: ticks at absolute deadlines t0 + k * dt (no drift over a run).

Each wait sleeps until just before the deadline and spins the last stretch, then returns
how late the tick starts. `speed` > 1 runs the same schedule faster than real time (demos,
tests of interruption); the experiment runs at speed 1.
"""

from __future__ import annotations

import time


class RealTimeClock:
    """Absolute-deadline clock.

    Parameters
    ----------
    tick_rate_hz : float
        Tick rate, Hz.
    speed : float
        Schedule speed-up (1 = real time).
    spin_s : float
        The last part of each wait is spent spinning instead of sleeping (sleep overshoots).
    """

    name = "realtime"

    def __init__(self, tick_rate_hz: float = 100.0, speed: float = 1.0, spin_s: float = 0.001):
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.period_s = 1.0 / (tick_rate_hz * speed)
        self.spin_s = spin_s
        self.t0 = None
        self.overruns = 0

    def start(self) -> None:
        self.t0 = time.perf_counter()

    def wait(self, k: int) -> float:
        """Wait for the deadline of tick k; return the start lateness in s (>= 0)."""
        deadline = self.t0 + k * self.period_s
        now = time.perf_counter()
        remaining = deadline - now
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while (now := time.perf_counter()) < deadline:
            pass
        lateness = now - deadline
        if lateness > self.period_s:  # started after its successor's deadline
            self.overruns += 1
        return lateness
