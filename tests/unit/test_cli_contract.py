"""The command line's contract: a help text for every option, and one table of exit statuses
(hoexp.errors.ExitStatus) that the README lists and main() follows."""

from __future__ import annotations

import argparse
import io
import re
from contextlib import redirect_stderr
from pathlib import Path

import pytest

from hoexp.cli import build_parser, main
from hoexp.errors import ExitStatus, FaultError, HoexpError, PlanError, RecordingError, RecordingFault, UsageError

README = Path(__file__).resolve().parents[2] / "README.md"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _summaries(parser: argparse.ArgumentParser) -> dict[str, str | None]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a.help for a in action._choices_actions}


def test_every_command_has_a_summary_and_a_description():
    """`hoexp --help` lists each command with a one-line summary; `hoexp CMD --help` opens with a description
    of its own (a sentence or more, not the summary again)."""
    parser = build_parser()
    subs, summaries = _subparsers(parser), _summaries(parser)
    assert set(summaries) == set(subs)
    short = [n for n, text in summaries.items() if not text or len(text) < 20]
    undescribed = [
        n
        for n, sub in subs.items()
        if not sub.description or len(sub.description) < 40 or sub.description == summaries[n]
    ]
    assert not short, "commands without a summary in hoexp --help: " + ", ".join(short)
    assert not undescribed, "commands without a description in hoexp CMD --help: " + ", ".join(undescribed)
    for name, sub in subs.items():
        assert sub.description.split()[0] in sub.format_help(), name  # argparse prints it


def test_every_option_and_positional_of_every_command_has_help():
    missing, bare = [], []
    for name, sub in _subparsers(build_parser()).items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            what = f"hoexp {name} {'/'.join(action.option_strings) or action.dest}"
            if not action.help or action.help == argparse.SUPPRESS or len(action.help) < 12:
                missing.append(what)
            if action.option_strings and action.nargs != 0 and action.choices is None and action.metavar is None:
                bare.append(what)  # argparse would show the dest in capitals, e.g. ZENOH_CONFIG
    assert not missing, "options without a useful help text: " + ", ".join(missing)
    assert not bare, "options taking a value without a metavar: " + ", ".join(bare)


def test_every_command_has_a_help_line():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helped = {c.dest for c in action._choices_actions if c.help}
    assert helped == set(action.choices)


def test_the_help_of_run_and_console_renders():
    subs = _subparsers(build_parser())
    for name in ("run", "console"):
        text = subs[name].format_help()
        for option in ("--subject", "--clock", "--joystick", "--speed", "--zenoh-config"):
            assert option in text, (name, option)
        assert "%(default)" not in text and "(default: None)" not in text


def test_exit_statuses_are_distinct_and_match_the_run_outcomes():
    from hoexp.station.loop import EXIT_STATUS

    values = [int(s) for s in ExitStatus]
    assert len(set(values)) == len(values)
    named = {"completed": ExitStatus.OK, "invalid": ExitStatus.INVALID_RUN, "aborted": ExitStatus.INTERRUPTED}
    assert named == EXIT_STATUS  # hoexp run's outcomes are rows of the table
    assert ExitStatus.USAGE == 2  # argparse's own status
    for status in ExitStatus:
        assert status.summary and "\n" not in status.summary


def test_error_classes_carry_their_status():
    assert HoexpError("x").exit_status == ExitStatus.REFUSED
    assert PlanError("x").exit_status == ExitStatus.REFUSED
    assert RecordingError("x").exit_status == ExitStatus.REFUSED
    assert UsageError("x").exit_status == ExitStatus.USAGE
    assert FaultError("x").exit_status == ExitStatus.FAULT
    fault = RecordingFault("disk full")
    assert isinstance(fault, RecordingError) and fault.exit_status == ExitStatus.FAULT


def test_readme_lists_exactly_the_exit_statuses():
    text = README.read_text(encoding="utf-8")
    section = text.split("## Exit statuses", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\|\s*(\d+)\s*\|\s*`(\w+)`\s*\|", section, flags=re.MULTILINE)
    assert {(int(v), n) for v, n in rows} == {(int(s), s.name) for s in ExitStatus}
    assert len(rows) == len(ExitStatus)


def _main(monkeypatch, func):
    """main(["plan", "smoke"]) with `func` in place of the command; (status, stderr)."""
    import hoexp.cli.experiment as experiment

    monkeypatch.setattr(experiment, "cmd_plan", func)  # build_parser() in main() picks it up
    err = io.StringIO()
    with redirect_stderr(err):
        status = main(["plan", "smoke"])
    return status, err.getvalue()


def _raise(exc):
    def func(_args):
        raise exc

    return func


@pytest.mark.parametrize(
    ("exc", "status"),
    [
        (UsageError("--a and --b exclude each other"), ExitStatus.USAGE),
        (PlanError("bad.yaml: conditions.C0.display: ..."), ExitStatus.REFUSED),
        (RecordingFault("cannot write recording x.mcap: No space left on device"), ExitStatus.FAULT),
        (KeyboardInterrupt(), ExitStatus.INTERRUPTED),
    ],
)
def test_main_maps_errors_to_statuses(monkeypatch, exc, status):
    got, err = _main(monkeypatch, _raise(exc))
    assert got == status and "Traceback" not in err, err
    if isinstance(exc, HoexpError):
        assert err.splitlines()[0] == f"hoexp: error: {exc}"
    if status == ExitStatus.USAGE:
        assert "hoexp plan --help" in err


def test_an_unexpected_exception_is_one_line_with_the_fault_status(monkeypatch):
    monkeypatch.delenv("HOEXP_DEBUG", raising=False)
    got, err = _main(monkeypatch, _raise(ZeroDivisionError("division by zero")))
    assert got == ExitStatus.FAULT
    assert err.strip().splitlines() == [
        "hoexp: unexpected error: ZeroDivisionError: division by zero (run again with HOEXP_DEBUG=1 for the traceback)"
    ]
    monkeypatch.setenv("HOEXP_DEBUG", "1")
    got, err = _main(monkeypatch, _raise(ZeroDivisionError("division by zero")))
    assert got == ExitStatus.FAULT and "Traceback" in err and err.strip().endswith("(the traceback is above)")


def test_argparse_usage_errors_exit_with_the_usage_status():
    with redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exit_:
        main(["run", "smoke"])  # --subject, --condition, ... missing
    assert exit_.value.code == ExitStatus.USAGE


def test_command_line_checks_are_usage_errors():
    err = io.StringIO()
    with redirect_stderr(err):
        status = main(["analyze", "nothing-here", "--fn", "0.1"])
    assert status == ExitStatus.USAGE and "--c-from" in err.getvalue()
    with redirect_stderr(io.StringIO()):
        assert main(["montecarlo", "smoke", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == ExitStatus.USAGE
        assert main(["analyze", "x.mcap", "--grid", "n_q=1-2"]) == ExitStatus.USAGE
        assert main(["plan", "no-such-plan-anywhere"]) == ExitStatus.REFUSED
        run = ["run", "smoke", "--subject", "1", "--condition", "C0", "--kind", "training", "--index", "1"]
        assert main([*run, "--pilot", "keyboard", "--display", "session"]) == ExitStatus.USAGE
        assert main(["console", "smoke", "--pilot", "mouse", "--display", "session"]) == ExitStatus.USAGE
