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
from pipeline.options import FILE, OUT_FILE

#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"log": FILE, "out": OUT_FILE}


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
    parser.add_argument(
        "--delimiter", default=None, help="CSV delimiter: a character, or tab, \\t (default: found)"
    )
    parser.add_argument("--decimal", default=None, help="CSV decimal mark (default: found)")
    parser.add_argument(
        "--encoding", default=None, help="CSV text encoding, e.g. cp1252 (default: detected)"
    )
    parser.add_argument(
        "--skip-rows",
        type=int,
        default=None,
        metavar="N",
        help="CSV lines before the header row (default: found)",
    )


def check_csv_options(
    delimiter: str | None, decimal: str | None, encoding: str | None, skip_rows: int | None = None
) -> str | None:
    """The delimiter character (``tab`` and ``\\t`` are a tab), or ``ParameterError``
    naming the option when ``--delimiter``, ``--decimal``, ``--encoding`` or
    ``--skip-rows`` is not valid; the valid values are those of the profile's
    ``csv:`` section (:class:`pipeline.ingest.profile.CsvOptions`)."""
    import codecs
    from typing import get_args

    from pipeline.errors import ParameterError
    from pipeline.ingest.profile import CsvOptions, delimiter_named

    if delimiter is not None:
        delimiter = delimiter_named(delimiter)
    if skip_rows is not None and skip_rows < 0:
        raise ParameterError(f"--skip-rows {skip_rows}: must be 0 or more")

    marks = get_args(CsvOptions.model_fields["decimal"].annotation)
    if decimal is not None and decimal not in marks:
        raise ParameterError(f"--decimal {decimal!r}: expected one of {', '.join(marks)}")
    if delimiter is not None and len(delimiter) != 1:
        raise ParameterError(f"--delimiter {delimiter!r}: expected a single character, or tab")
    if delimiter is not None and delimiter == decimal:
        raise ParameterError(f"--delimiter {delimiter!r} and --decimal {decimal!r} are the same")
    try:
        if encoding is not None:
            codecs.lookup(encoding)
    except LookupError:
        raise ParameterError(
            f"--encoding {encoding!r}: not a text encoding Python knows (e.g. utf-8, cp1252)"
        ) from None
    return delimiter


def run(args) -> int:
    from pipeline.ingest.profile import load_profile
    from pipeline.ingest.profile_skeleton import describe, open_log, skeleton

    delimiter = check_csv_options(args.delimiter, args.decimal, args.encoding, args.skip_rows)
    log = open_log(args.log, delimiter, args.decimal, args.encoding, args.skip_rows)
    print(describe(log))
    out = Path(args.out)
    if out.exists() and not args.force:
        raise EERError(f"{out}: exists; not overwritten (use --force or another --out)")
    write_text(out, skeleton(log, args.name))
    lines = []
    try:
        load_profile(out)
        state = "valid; fill in meta: before ingesting"
    except EERError as exc:
        lines = getattr(exc, "defects", None) or [str(exc)]
        state = f"not yet valid, {len(lines)} defect(s) to fix:"
    if not args.quiet:
        if len(lines) == 1:
            state = f"(not yet valid: {lines[0]})"
        elif not lines:
            state = f"({state})"
        print(f"eer profile: wrote {out} {state}", file=sys.stderr)
        for line in lines if len(lines) > 1 else ():
            print(f"eer profile: {out}: {line}", file=sys.stderr)
    return 0
