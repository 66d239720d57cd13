"""``eer ingest PATH... [--out DIR] [--profile bench.yaml]``: bench logs to run tables and runs.csv."""

from __future__ import annotations

import sys

from pipeline.options import FILE_OR_DIR, OUT_DIR, TEXT
from pipeline.paths import DEFAULT

#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"paths": FILE_OR_DIR, "profile": TEXT, "out": OUT_DIR}


def add_arguments(parser) -> None:
    parser.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="MCAP or CSV files (with --profile also TDMS, LVM), or folders of them",
    )
    parser.add_argument(
        "--profile",
        default=None,
        metavar="FILE",
        help="bench profile (YAML) mapping another bench's TDMS/LVM/CSV logs onto the "
        "run table (docs/ingest.md; `eer profile LOG` writes a first one)",
    )
    parser.add_argument(
        "--out", default=str(DEFAULT.runs), help=f"output folder (default {DEFAULT.runs})"
    )
    parser.add_argument(
        "--salvage",
        action="store_true",
        help="keep what can be read of a truncated MCAP or TDMS file",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the number of cores)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address (default $EER_SCHEDULER; none: local)",
    )


def run(args) -> int:
    from pipeline.ingest.batch import ingest
    from pipeline.parallel import scheduler_address

    _runs, results = ingest(
        args.paths,
        args.out,
        salvage=args.salvage,
        workers=args.workers,
        scheduler=scheduler_address(args.scheduler),
        quiet=args.quiet,
        profile=args.profile,
    )
    failed = 0
    for res in results:
        if res.error:
            failed += 1
            print(res.error, file=sys.stderr)
        elif "duplicate_of" in res.row:
            print(f"{res.path}: same run as {res.row['duplicate_of']} (skipped)", file=sys.stderr)
        elif not args.quiet:
            row = res.row
            for note in filter(None, [row.get("gap_details"), row.get("warnings")]):
                for part in note.split("; "):
                    print(f"{res.path}: warning: {part}", file=sys.stderr)
    if not args.quiet:
        ok = len(results) - failed
        print(f"ingest: {ok} run(s) read, {failed} failed -> {args.out}/runs.csv", file=sys.stderr)
    return 1 if failed else 0
