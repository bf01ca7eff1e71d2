"""``hoexp replay``: recordings in the Rerun viewer (extra ``replay``)."""

from __future__ import annotations


def add_parsers(sub) -> None:
    from hoexp.replay.viewer import add_replay_command

    p = add_replay_command(sub)
    p.set_defaults(func=cmd_replay, extra="replay")


def cmd_replay(args) -> int:
    from hoexp.replay.viewer import cmd_replay as run

    return run(args)
