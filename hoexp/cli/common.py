"""Options and argument parsers shared by the command groups (standard library only)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from hoexp.errors import ExitStatus, UsageError

__all__ = ["run_options", "zenoh_args", "parse_grid", "parse_c_values", "serve", "plan_arg", "live_view"]


def live_view(target: str | None):
    """``--rerun`` value -> a per-run live sink factory, or None (imports rerun only when asked)."""
    if not target:
        return None
    from hoexp.replay.live import live_factory

    return live_factory(target)


def plan_arg(p, help_text: str = "plan file (YAML) or the name of a shipped plan, e.g. smoke") -> None:
    """The positional PLAN argument."""
    p.add_argument("plan", metavar="PLAN", help=help_text)


def run_options(p, *, clock: str, platform: str) -> None:
    """--clock, --speed, --platform, --f-n and --rerun, with the command's defaults."""
    other = {"fast": "realtime", "realtime": "fast"}[clock]
    p.add_argument(
        "--clock",
        choices=[clock, other],
        default=clock,
        help=f"realtime: ticks at the plan's rate (100 Hz) on the wall clock; fast: as fast as possible, no "
        f"waiting (default: {clock})",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="FACTOR",
        help="with --clock realtime: run the wall-clock schedule this many times faster, > 0 (demos, tests; "
        "default: %(default)s)",
    )
    p.add_argument(
        "--platform",
        choices=[platform, {"model": "zenoh", "zenoh": "model"}[platform]],
        default=platform,
        help=f"model: the platform model in-process; zenoh: the `hoexp platform` process (default: {platform})",
    )
    p.add_argument(
        "--f-n",
        type=float,
        default=None,
        metavar="F_N",
        help="with --pilot model: the simulated pilot's remnant intensity F_n = var(n)/var(u) in [0, 1) "
        "(default: the plan's)",
    )
    p.add_argument(
        "--rerun",
        nargs="?",
        const="spawn",
        default=None,
        metavar="ADDR_OR_DIR",
        help="stream each run live to rerun: spawn a viewer (no value), connect to ADDR, or save .rrd "
        "files into a folder (extra 'replay')",
    )


def zenoh_args(p) -> None:
    """The options every zenoh-connected command shares."""
    p.add_argument(
        "--station", default="lab", metavar="NAME", help="station name in the zenoh keys (default: %(default)s)"
    )
    p.add_argument(
        "--endpoint",
        default=None,
        metavar="ENDPOINT",
        help="loopback zenoh endpoint, e.g. tcp/127.0.0.1:7447 (default: $HOEXP_ZENOH_ENDPOINT, else "
        "tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="zenoh config file (JSON5) for a lab network; replaces the loopback defaults and --endpoint",
    )


def parse_grid(text: str | None):
    """``n_a=1-7,n_be=1-8,...`` -> ArxGrid (missing orders keep the paper's defaults)."""
    if not text:
        return None
    from hoexp.analysis.grid import ArxGrid

    ranges = {}
    for part in text.split(","):
        name, _, span = part.strip().partition("=")
        lo, _, hi = span.partition("-")
        if (
            name not in ("n_a", "n_be", "n_ke", "n_bx", "n_kx")
            or not lo.strip().isdigit()
            or (hi and not hi.strip().isdigit())
        ):
            raise UsageError(
                f"--grid: {part.strip()!r} is not ORDER=LOW-HIGH with ORDER one of n_a, n_be, "
                "n_ke, n_bx, n_kx and whole numbers"
            )
        lo_i, hi_i = int(lo), int(hi or lo)
        if hi_i < lo_i:
            raise UsageError(f"--grid: {part.strip()!r}: HIGH must be >= LOW")
        ranges[name] = range(lo_i, hi_i + 1)
    try:
        return ArxGrid(**ranges)
    except ValueError as exc:
        raise UsageError(f"--grid {text!r}: {exc}") from None


def parse_c_values(text: str | None):
    if not text:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--c {text!r}: give comma-separated numbers, e.g. 1,3,5,10") from None
    if any(not v > 0 for v in values):
        raise UsageError(f"--c {text!r}: every c must be > 0")
    return values


class Service(Protocol):
    """A long-running process's work (the platform stand-in, the analysis service)."""

    def healthy(self) -> bool:
        """False once its worker has died."""

    def close(self) -> None:
        """Stop and release everything."""


def serve(args, start: Callable[[object], Service], ready: str) -> int:
    """Open zenoh, start a service, print `ready`, run until SIGTERM or Ctrl-C, close cleanly.

    Exits with :attr:`~hoexp.errors.ExitStatus.FAULT` if the service's worker dies, so that a supervisor
    restarts it."""
    import signal
    import threading

    from hoexp.station.transport import open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    session = open_session(args.endpoint, args.zenoh_config)
    service = start(session)
    print(ready, flush=True)
    status = ExitStatus.OK
    try:
        while not stop.wait(0.5):
            if not service.healthy():  # a dead worker: exit non-zero so a supervisor restarts us
                print("hoexp: error: the service's worker stopped; exiting so that it can be restarted", flush=True)
                status = ExitStatus.FAULT
                break
    except KeyboardInterrupt:
        pass
    service.close()
    session.close()
    return int(status)
