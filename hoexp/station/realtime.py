"""The real-time clock: ticks at absolute deadlines t0 + k * dt (no drift over a run).

Each wait sleeps until just before the deadline and spins the last stretch, then returns
how late the tick starts. `speed` > 1 runs the same schedule faster than real time (demos,
tests of interruption); the experiment runs at speed 1.
"""

from __future__ import annotations

import os
import threading
import time


def raise_priority(priority: int = 50, cpu: int | None = None) -> str:
    """Ask for SCHED_FIFO and pin the calling thread to one CPU where the process may.

    Returns a description of what it got (recorded with every run), e.g.
    ``"SCHED_FIFO priority 50, cpu 1"`` or ``"SCHED_OTHER (SCHED_FIFO not permitted), cpu 1"``.
    """
    parts = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        parts.append(f"SCHED_FIFO priority {priority}")
    except (PermissionError, OSError, AttributeError):
        try:
            os.nice(-10)
            parts.append("SCHED_OTHER nice -10 (SCHED_FIFO not permitted)")
        except (PermissionError, OSError):
            parts.append("SCHED_OTHER (no raised priority permitted)")
    try:
        cpus = sorted(os.sched_getaffinity(0))
        chosen = cpus[-1] if cpu is None else cpu
        os.sched_setaffinity(0, {chosen})
        others = set(cpus) - {chosen}
        if others:
            # The process's other threads (MCAP writer, PFD, zenoh) keep off the tick's CPU, so a
            # thread holding the GIL is never preempted there by the tick waiting for that GIL.
            me = threading.get_native_id()
            for tid in os.listdir("/proc/self/task"):
                if int(tid) != me:
                    try:
                        os.sched_setaffinity(int(tid), others)
                    except OSError:
                        pass
        parts.append(f"cpu {chosen}" + (f" (other threads on {sorted(others)})" if others else ""))
    except (OSError, AttributeError):
        parts.append("no cpu affinity")
    return ", ".join(parts)


def restore_priority(saved) -> None:
    policy, param, affinity = saved
    try:
        os.sched_setscheduler(0, policy, param)
        restore_thread_affinity(affinity)
    except (PermissionError, OSError, AttributeError):
        pass


def save_priority():
    return os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)


def restore_thread_affinity(cpus) -> None:
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except OSError:
            pass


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

    def __init__(self, tick_rate_hz: float = 100.0, speed: float = 1.0, spin_s: float = 0.001, priority: bool = True):
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.period_s = 1.0 / (tick_rate_hz * speed)
        self.spin_s = spin_s
        self.t0 = None
        self.overruns = 0
        self.overrun_ticks: list[int] = []
        self.priority = priority
        self.scheduling = "not started"
        self._saved = None

    def start(self) -> None:
        """Raise the calling thread's priority (where allowed) and start the schedule."""
        if self.priority and self._saved is None:
            self._saved = save_priority()
            self.scheduling = raise_priority()
        elif not self.priority:
            self.scheduling = "SCHED_OTHER (not requested)"
        self.t0 = time.perf_counter()

    def stop(self) -> None:
        """Give the priority back (the thread goes on with other work between runs)."""
        if self._saved is not None:
            restore_priority(self._saved)
            self._saved = None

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
            self.overrun_ticks.append(k)
        return lateness
