"""Helpers shared by the tests: waiting for another process without a fixed sleep, and speed figures.

Tests assert behaviour, never speed (docs/NOTES.md). A test that measures a duration hands it to
:func:`record_timing`, which asserts nothing; ``benchmarks/suite_timings.py`` runs those tests on
one core and judges the figures against their limits.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(
    predicate: Callable[[], T],
    timeout_s: float,
    what: str,
    *,
    step_s: float = 0.02,
    why: Callable[[], str] | None = None,
) -> T:
    """Poll `predicate` until it returns a true value, and return that value.

    Parameters
    ----------
    predicate : callable
        Called with no arguments every `step_s` seconds.
    timeout_s : float
        Deadline in seconds (wall time) from the call; a hang guard, not a speed requirement.
    what : str
        The condition waited for, in words; the failure names it.
    step_s : float, optional
        Polling period in seconds.
    why : callable, optional
        Called on failure for more context (a process's output, say).

    Raises
    ------
    AssertionError
        When `predicate` is still false after `timeout_s` seconds.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"not within {timeout_s:g} s: {what}" + (f" ({why()})" if why else ""))
        time.sleep(step_s)


def listening(endpoint: str) -> bool:
    """Whether something accepts TCP connections on a zenoh endpoint ``tcp/HOST:PORT`` (a router there)."""
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=0.5):
            return True
    except OSError:
        return False


def token_seen(session, key_expr: str) -> bool:
    """Whether a zenoh `session` sees a liveliness token on `key_expr` (its holder is connected to it)."""
    return bool(list(session.liveliness().get(key_expr, timeout=1.0)))


def record_timing(name: str, value_s: float, limit_s: float) -> None:
    """Note a duration that a test measured; nothing is asserted (benchmarks/suite_timings.py judges it).

    Parameters
    ----------
    name : str
        What was timed, e.g. ``"write_tick_per_tick_s"``.
    value_s : float
        The measured duration in seconds.
    limit_s : float
        The speed goal in seconds, judged on a quiet core by the benchmark.

    Notes
    -----
    Written as one JSON line to the file named by ``HOEXP_TIMINGS`` when that is set, else dropped.
    """
    path = os.environ.get("HOEXP_TIMINGS")
    if not path:
        return
    test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" ", 1)[0]
    line = {"test": test, "name": name, "value_s": float(value_s), "limit_s": float(limit_s)}
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(line) + "\n")
