"""The ``hoexp`` command line: thin wiring over the library.

Every user error is a :class:`hoexp.errors.HoexpError`; :func:`main` prints its message and
exits with status 2 instead of showing a traceback.
"""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .errors import HoexpError


def _session_parser(sub) -> None:
    p = sub.add_parser("session", help="run (or resume) a subject's whole session of a plan")
    p.add_argument("plan", help="plan file (YAML) or the name of a shipped plan, e.g. smoke")
    p.add_argument("--subject", required=True, help="subject id from the plan's design.subjects")
    p.add_argument("--pilot", choices=["model"], default="model",
                   help="who flies: the simulated pilot ('model'); the station adds joystick/keyboard")
    p.add_argument("--clock", choices=["fast", "realtime"], default="fast",
                   help="fast: as fast as possible; realtime: 100 Hz wall clock")
    p.add_argument("--recordings", default="recordings", help="recordings root folder (default: recordings)")
    p.add_argument("--f-n", type=float, default=None, help="remnant intensity F_n (default: the plan's)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="with --clock realtime: run the wall-clock schedule this many times faster (demos, tests)")
    p.add_argument("--platform", choices=["model", "zenoh"], default="model",
                   help="model: the platform model in-process; zenoh: the `hoexp platform` process")
    p.add_argument("--rerun", nargs="?", const="spawn", default=None, metavar="ADDR_OR_DIR",
                   help="stream each run live to rerun: spawn a viewer (no value), connect to ADDR, or save .rrd "
                        "files into a folder")
    p.add_argument("--no-announce", action="store_true",
                   help="do not announce closed recordings on zenoh (for the analysis service)")
    from .commands import _zenoh_args

    _zenoh_args(p)


def _demo_parser(sub) -> None:
    p = sub.add_parser("demo", help="the smoke plan headless with the simulated pilot, then its analysis")
    p.add_argument("--plan", default="smoke", help="plan (default: the shipped smoke plan)")
    p.add_argument("--subject", default=None, help="subject (default: the plan's first)")
    p.add_argument("--recordings", default="recordings")
    p.add_argument("--report", default=None, help="analysis report folder (default: reports/<plan>)")
    p.add_argument("--no-analysis", action="store_true", help="record only")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hoexp", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"hoexp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _session_parser(sub)
    _demo_parser(sub)
    p = sub.add_parser("plan", help="validate a plan and show its orders, loop margins and remnant gains")
    p.add_argument("plan")
    p = sub.add_parser("recover", help="rebuild a readable, indexed MCAP file from one left by a killed process")
    p.add_argument("file")
    p.add_argument("-o", "--output", default=None, help="output file (default: <file>.recovered.mcap)")
    from .commands import add_more_commands

    add_more_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from . import commands

    try:
        return int(getattr(commands, "cmd_" + args.command.replace("-", "_"))(args) or 0)
    except HoexpError as exc:
        print(f"hoexp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nhoexp: interrupted; everything recorded so far is kept. Run the same command again to resume.",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
