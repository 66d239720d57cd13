"""``eer energy``: recovered energy and efficiency per cycle and run, paper tables, figures.

Reads the ingest's folder (``runs.csv`` + ``<run_id>.parquet``), writes
``energy_cycles.csv``, ``energy_runs.csv``, ``paper_tables.csv``,
``paper_tables.md`` and the figures (SVG + PNG) into ``--out``, all atomically.
Each run that failed to ingest or lacks a channel gets one ``FILE: defect``
line on stderr and NaN where its values are missing; the step still writes
every output. Exit status 0 when the outputs were written, 1 when nothing
could be computed (no usable run) or the folder is not an ingest output.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.atomic import write_csv, write_text
from pipeline.options import DIR, OUT_DIR
from pipeline.paths import DEFAULT

#: CSV numbers: 10 significant digits (far below every uncertainty, no binary noise)
FLOAT_FORMAT = "%.10g"


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"runs": DIR, "out": OUT_DIR}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer energy``."""
    parser.add_argument(
        "--runs",
        default=DEFAULT.runs,
        type=Path,
        help=f"ingest output folder (default {DEFAULT.runs})",
    )
    parser.add_argument(
        "--out",
        default=DEFAULT.energy,
        type=Path,
        help=f"output folder (default {DEFAULT.energy})",
    )
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")


def run(args: argparse.Namespace) -> int:
    """Run the energy step; return the exit status."""
    from pipeline.energy.campaign import campaign_energy
    from pipeline.energy.paper import paper_tables, to_markdown

    quiet = getattr(args, "quiet", False)
    result = campaign_energy(args.runs, quiet=quiet)
    out = Path(args.out)
    write_csv(out / "energy_cycles.csv", result.cycles, float_format=FLOAT_FORMAT)
    write_csv(out / "energy_runs.csv", result.runs, float_format=FLOAT_FORMAT)
    table = paper_tables(result.runs, result.cycles)
    write_csv(out / "paper_tables.csv", table, float_format=FLOAT_FORMAT)
    write_text(out / "paper_tables.md", to_markdown(table))
    messages = list(result.messages)
    if not args.no_figures:
        from pipeline.energy.figures import missing_for_figures, write_figures

        messages += missing_for_figures(result.runs)
        write_figures(result.runs, result.cycles, out)
    for msg in messages:
        print(msg, file=sys.stderr)
    ok = int((result.runs["status"] == "ok").sum())
    if not quiet:
        eta = result.runs.loc[
            result.runs["recovery"].astype(str).str.lower() == "true", "efficiency"
        ]
        rng = f"{100 * eta.min():.1f}-{100 * eta.max():.1f} %" if eta.notna().any() else "n/a"
        print(
            f"eer energy: {ok} of {len(result.runs)} run(s) computed, efficiency {rng}; "
            f"wrote {out}",
            file=sys.stderr,
        )
    return 0 if ok else 1
