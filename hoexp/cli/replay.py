"""``hoexp replay``: recordings in the Rerun viewer (extra ``replay``)."""

from __future__ import annotations


def add_parsers(sub) -> None:
    from ..replay_cli import add_replay_command

    p = add_replay_command(sub)
    p.set_defaults(func=cmd_replay, extra="replay")


def cmd_replay(args) -> int:
    from ..replay_cli import cmd_replay as run

    return run(args)
