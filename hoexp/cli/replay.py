"""``hoexp replay``: recordings in the Rerun viewer (extra ``replay``); the library is
:mod:`hoexp.replay`."""

from __future__ import annotations

import argparse
import time

from hoexp.errors import UsageError
from hoexp.replay.viewer import DEFAULT_CONNECT, DEFAULT_PORT  # standard library only at import


def add_parsers(subparsers) -> argparse.ArgumentParser:
    """Add ``hoexp replay`` to the CLI's subparsers; it dispatches to :func:`cmd_replay`."""
    p = subparsers.add_parser(
        "replay",
        help="open recordings in the Rerun viewer (or save .rrd files)",
        description="Replay run recordings in the Rerun viewer: signals, the display as the "
        "participant saw it, metadata and events; one rerun recording per run.",
    )
    p.add_argument("paths", nargs="*", metavar="PATH", help="recordings: MCAP files or folders (e.g. a whole session)")
    p.add_argument(
        "--save",
        metavar="OUT",
        default=None,
        help="write OUT.rrd (several runs: one file with one recording per run) or, for a folder "
        "name, one .rrd per run; no viewer is needed",
    )
    p.add_argument(
        "--connect",
        metavar="ADDR",
        nargs="?",
        const=DEFAULT_CONNECT,
        default=None,
        help=f"send to a running viewer (default address {DEFAULT_CONNECT})",
    )
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        metavar="PORT",
        help=f"port of the viewer to spawn on 127.0.0.1 (default {DEFAULT_PORT})",
    )
    p.add_argument(
        "--analysis",
        metavar="RESULTS",
        default=None,
        help="analysis results to log next to each run: a JSON file or a `hoexp analyze` report folder",
    )
    p.add_argument("--analyze", action="store_true", help="identify each completed measurement run now and log it")
    p.add_argument(
        "--mcap-blueprint",
        metavar="OUT.rbl",
        default=None,
        help="write the blueprint for rerun's own MCAP loader (application id hoexp-mcap) and exit",
    )
    p.set_defaults(func=cmd_replay, extra="replay")
    return p


def cmd_replay(args) -> int:
    """Run ``hoexp replay`` with parsed `args`; user errors raise :class:`~hoexp.errors.HoexpError`."""
    if args.mcap_blueprint:
        from hoexp.replay.blueprint import MCAP_APPLICATION_ID, mcap_blueprint, save_blueprint

        save_blueprint(mcap_blueprint(), args.mcap_blueprint, MCAP_APPLICATION_ID)
        print(
            f"wrote {args.mcap_blueprint}: open with "
            f"`rerun mcap convert RUN.mcap --application-id {MCAP_APPLICATION_ID} -o RUN.rrd && "
            f"rerun RUN.rrd {args.mcap_blueprint}`"
        )
        if not args.paths:
            return 0
    if not args.paths:
        raise UsageError("hoexp replay needs at least one recording (MCAP file or folder)")
    if args.save and args.connect:
        raise UsageError("use either --save or --connect, not both")
    results = None
    if args.analysis:
        from hoexp.replay.analysis import load_results

        results = load_results(args.analysis)
    t0 = time.perf_counter()
    from hoexp.replay.viewer import replay

    ids = replay(
        args.paths,
        save=args.save,
        connect=args.connect,
        port=args.port,
        results=results,
        analyze=args.analyze,
        log=lambda line: print(line, flush=True),
    )
    print(f"{len(ids)} run(s) replayed in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0
