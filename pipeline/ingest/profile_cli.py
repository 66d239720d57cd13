"""``eer profile LOG [--out bench.yaml]``: list a log's channels and write a first profile.

Prints the log's groups, channels, units (from the channel properties where
the file has them), lengths and value ranges, and writes a bench profile
skeleton with every signal matched to its most likely channel
(:mod:`pipeline.ingest.profile_skeleton`). That is how a user of another
bench starts; ``eer ingest LOGS --profile bench.yaml`` then reads the logs.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.atomic import write_text
from pipeline.errors import EERError


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="a TDMS, LVM or CSV log of the bench")
    parser.add_argument(
        "--out",
        default="bench.yaml",
        metavar="FILE",
        help="profile skeleton to write (default bench.yaml; an existing file is kept "
        "unless --force)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite --out")
    parser.add_argument("--name", default=None, help="profile name (default: LOG's stem-bench)")
    parser.add_argument("--delimiter", default=None, help="CSV delimiter (default: sniffed)")
    parser.add_argument("--decimal", default=None, help="CSV decimal mark (default: sniffed)")
    parser.add_argument("--encoding", default="utf-8-sig", help="CSV text encoding")


def run(args) -> int:
    from pipeline.ingest.profile import load_profile
    from pipeline.ingest.profile_skeleton import describe, open_log, skeleton

    log = open_log(args.log, args.delimiter, args.decimal, args.encoding)
    print(describe(log))
    out = Path(args.out)
    if out.exists() and not args.force:
        raise EERError(f"{out}: exists; not overwritten (use --force or another --out)")
    write_text(out, skeleton(log, args.name))
    try:
        load_profile(out)
        state = "valid; fill in meta: before ingesting"
    except EERError as exc:
        state = f"not yet valid: {exc}"
    if not args.quiet:
        print(f"eer profile: wrote {out} ({state})", file=sys.stderr)
    return 0
