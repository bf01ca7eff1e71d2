"""The ``hoexp`` command line: thin wiring over the library.

One module per command group (:data:`GROUPS`); each adds its subcommands with
``add_parsers(subparsers)`` and sets ``func`` on them. A group module imports only argparse
and the standard library at the top: the library parts a command needs are imported inside
that command, so ``hoexp --help`` and the real-time loop process load no more than they use.

Every user error is a :class:`hoexp.errors.HoexpError`; :func:`main` prints its message in
one line and exits with the error's status from :class:`hoexp.errors.ExitStatus` (usage error,
refused, fault) instead of showing a traceback. A command whose optional part is not installed
says which extra to install. An unexpected exception is one line too, with the fault status
(``HOEXP_DEBUG=1`` shows its traceback).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

from hoexp import __version__
from hoexp.errors import DEBUG_ENV, ExitStatus, HoexpError

GROUPS = ("experiment", "analysis", "fit", "station", "lab", "montecarlo", "study", "replay", "exchange")
"""The command groups, in the order ``hoexp --help`` lists them: ``hoexp.cli.<group>``."""

EXTRAS = {
    "station": ("zenoh", "pygame", "textual"),
    "replay": ("rerun", "pygame"),
    "cluster": ("dask", "distributed"),
    "data": ("pyarrow",),
    "stats": ("pingouin", "pandas", "jinja2"),
}
"""The optional parts (pip extras) and the top-level modules each installs (see pyproject.toml)."""

EXTRA_OF_MODULE = {m: extra for extra, mods in reversed(EXTRAS.items()) for m in mods}
"""Top-level module -> the first optional part that installs it."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hoexp",
        description=__doc__.splitlines()[0],
        epilog=exit_status_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"hoexp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        importlib.import_module(f"{__name__}.{group}").add_parsers(sub)
    return parser


def exit_status_help() -> str:
    """The exit-status table of :class:`hoexp.errors.ExitStatus` for ``hoexp --help``."""
    rows = [f"  {int(s):>3}  {s.summary}" for s in ExitStatus]
    return "exit statuses (see the README):\n" + "\n".join(rows)


def _missing_message(command: str, extra: str, module: str) -> str:
    return (
        f"`hoexp {command}` needs the optional part '{extra}' ({module} is not installed): pip install 'hoexp[{extra}]'"
    )


def check_extra(command: str, extra: str | None) -> None:
    """Raise HoexpError naming the extra to install if a module of `extra` is missing."""
    if extra is None:
        return
    for module in EXTRAS[extra]:
        if importlib.util.find_spec(module) is None:
            raise HoexpError(_missing_message(command, extra, module))


def missing_extra(exc: ModuleNotFoundError, command: str) -> str | None:
    """The one-line message for a missing optional dependency, or None if `exc` is not one."""
    top = (exc.name or "").partition(".")[0]
    if top not in EXTRA_OF_MODULE:
        return None
    return _missing_message(command, EXTRA_OF_MODULE[top], top)


def main(argv: list[str] | None = None) -> int:
    """Run ``hoexp`` with `argv`; returns the exit status (see :class:`hoexp.errors.ExitStatus`)."""
    args = build_parser().parse_args(argv)  # a usage error exits here with ExitStatus.USAGE
    try:
        check_extra(args.command, getattr(args, "extra", None))
        return int(args.func(args) or 0)
    except HoexpError as exc:
        print(f"hoexp: error: {exc}", file=sys.stderr)
        if exc.exit_status == ExitStatus.USAGE:
            print(f"hoexp: see `hoexp {args.command} --help`", file=sys.stderr)
        return int(exc.exit_status)
    except ModuleNotFoundError as exc:
        msg = missing_extra(exc, args.command)
        if msg is None:
            return _unexpected(exc)
        print(f"hoexp: error: {msg}", file=sys.stderr)
        return int(ExitStatus.REFUSED)
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (no flush error at exit)
        return int(ExitStatus.OK)
    except KeyboardInterrupt:
        print(
            "\nhoexp: interrupted; everything recorded so far is kept. Run the same command again to resume.",
            file=sys.stderr,
        )
        return int(ExitStatus.INTERRUPTED)
    except Exception as exc:  # noqa: BLE001  (one line and the fault status, not a traceback)
        return _unexpected(exc)


def _unexpected(exc: BaseException) -> int:
    """Report an exception that is no :class:`HoexpError` in one line; the traceback only with HOEXP_DEBUG=1."""
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
        where = "the traceback is above"
    else:
        where = f"run again with {DEBUG_ENV}=1 for the traceback"
    kind = "error" if isinstance(exc, OSError) else "unexpected error"
    text = " ".join(str(exc).split()) or "(no message)"
    print(f"hoexp: {kind}: {type(exc).__name__}: {text} ({where})", file=sys.stderr)
    return int(ExitStatus.FAULT)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
