"""``hoexp export``: recordings as CSV, MAT (MATLAB) or Parquet tables; the library is
:mod:`hoexp.exchange`."""

from __future__ import annotations

import sys
import time

FORMATS = ("csv", "mat", "parquet")
"""As :data:`hoexp.exchange.export.FORMATS` (repeated here: ``hoexp --help`` imports no numpy)."""


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "export",
        help="export recordings as CSV, MAT (MATLAB) or Parquet tables with units, metadata and events",
        description="Export run recordings: one table per run (every tick signal, with units), its "
        "metadata and events, and an index table with one row per run (index.csv, and index.mat or "
        "index.parquet). The output folder mirrors the recordings below their common folder; "
        "existing files are never overwritten. See docs/export.md.",
    )
    p.add_argument(
        "paths", nargs="+", metavar="RUN_OR_FOLDER", help="recordings: MCAP files or folders (e.g. a session)"
    )
    p.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="csv: table + <run>.meta.json (metadata, units, events); mat: MAT v5 for MATLAB/Octave/scipy; "
        "parquet: pyarrow/pandas/R arrow (needs the 'data' extra)",
    )
    p.add_argument(
        "--out",
        default="export",
        metavar="DIR",
        help="output folder, created if missing (default: export); an existing file in it is never overwritten",
    )
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    from hoexp.cli import check_extra
    from hoexp.errors import ExitStatus

    if args.format == "parquet":
        check_extra("export --format parquet", "data")
    from hoexp.exchange.export import export_paths

    t0 = time.perf_counter()
    print(f"exporting to {args.out} ({args.format}):", flush=True)
    result = export_paths(args.paths, args.out, args.format, log=lambda line: print(line, flush=True))
    wall = time.perf_counter() - t0
    for path in result.index_files:
        print(f"index: {path}")
    print(f"{len(result.rows)} run(s) exported, {len(result.files)} file(s), in {wall:.1f} s")
    if result.failed:
        for _, why in result.failed:
            print(f"hoexp: error: not exported: {why}", file=sys.stderr)
        print(
            f"hoexp: error: {len(result.failed)} of {len(result.failed) + len(result.rows)} recording(s) could "
            "not be read (named above); the others were exported",
            file=sys.stderr,
        )
        return ExitStatus.PARTIAL
    return ExitStatus.OK
