"""``eer report``: the HTML and PDF validation report from the stored results."""

from __future__ import annotations

import argparse
import sys
import time

from pipeline.options import DIR, FILE, OUT_DIR, TEXT
from pipeline.paths import DEFAULT

#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {
    "runs": DIR,
    "energy": DIR,
    "params": TEXT,
    "metrics": FILE,
    "sim": DIR,
    "design": DIR,
    "identify": DIR,
    "out": OUT_DIR,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``eer report``."""
    parser.add_argument(
        "--runs",
        default=str(DEFAULT.runs),
        metavar="DIR",
        help="run tables and runs.csv of `eer ingest` (default: %(default)s)",
    )
    parser.add_argument(
        "--energy",
        default=str(DEFAULT.energy),
        metavar="DIR",
        help="output folder of `eer energy` (default: %(default)s)",
    )
    parser.add_argument(
        "--params",
        default=str(DEFAULT.params),
        metavar="FILE",
        help="fitted parameters of `eer fit` (default: %(default)s)",
    )
    parser.add_argument(
        "--metrics",
        default=str(DEFAULT.metrics_csv),
        metavar="FILE",
        help="validation metrics of `eer validate` (default: %(default)s)",
    )
    parser.add_argument(
        "--identify",
        default=str(DEFAULT.identify),
        metavar="DIR",
        help="output folder of `eer identify` (identify.json; default: %(default)s)",
    )
    parser.add_argument(
        "--sim",

        default=None,
        metavar="DIR",
        help="simulated traces stored by `eer validate` (default: sim/ beside --metrics)",
    )
    parser.add_argument(
        "--no-simulate",
        dest="simulate",
        action="store_false",
        help="no effect, kept for old scripts: the report never simulates, it draws the "
        "traces `eer validate` stored",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes for the per-run sections (default: the number of cores)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="Dask scheduler for the per-run sections (default $EER_SCHEDULER; none: local)",
    )
    # the sections of eer design and eer next: when DIR holds their output
    for flag, folder, step, holds in (
        ("--design", DEFAULT.design, "eer design", "design.csv"),
        ("--next", DEFAULT.next, "eer next", "next.json"),
    ):
        parser.add_argument(
            flag,
            default=str(folder),
            metavar="DIR",
            help=f"output folder of `{step}`; a section when it holds {holds} "
            "(default: %(default)s)",
        )
    parser.add_argument(
        "--out",
        default=str(DEFAULT.reports),
        metavar="DIR",
        help="folder for index.html and report.pdf (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    """Write the report; return 1 when it lists a failed run (a run that failed to
    read, in the energy step, to fit or to validate), else 0. Missing inputs are notes
    in the report and lines on stderr, not errors; when none of them exists the report
    is not written (``InputError``, exit status 1)."""
    from pipeline.errors import InputError
    from pipeline.parallel import scheduler_address
    from pipeline.report import build_report
    from pipeline.report.inputs import load_inputs, missing_notes, nothing_to_report
    from pipeline.report.sections import failed_runs

    start = time.perf_counter()
    inputs = load_inputs(args.runs, args.energy, args.params, args.metrics, args.identify)
    if nothing_to_report(inputs):
        raise InputError(
            args.runs,
            f"nothing to report: no runs.csv or run table here, and no output of eer energy "
            f"({args.energy}), eer fit ({args.params}) or eer validate ({args.metrics}); "
            "run eer ingest first",
        )
    for note in missing_notes(inputs):  # the report says so too, in its sections
        print(f"eer report: missing: {note}", file=sys.stderr)
    html, pdf = build_report(
        args.out,
        inputs=inputs,
        sim_dir=args.sim,
        workers=args.workers,
        scheduler=scheduler_address(args.scheduler),
        quiet=args.quiet,
        design_dir=args.design,
        next_dir=getattr(args, "next", None),
    )
    if not args.quiet:
        print(
            f"eer report: wrote {html} and {pdf} in {time.perf_counter() - start:.1f} s",
            file=sys.stderr,
        )
    failed = failed_runs(inputs).rows
    if failed and not args.quiet:
        print(f"eer report: {len(failed)} failed run(s) listed in the report", file=sys.stderr)
    return 1 if failed else 0
