"""The ``eer`` command line: one sub-command per pipeline step.

Each step lives in its own module with two functions, ``add_arguments(parser)``
and ``run(args) -> int`` (the exit status), so steps are added without touching
the others.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from pipeline import __version__
from pipeline.errors import EERError

#: sub-command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "ingest": ("pipeline.ingest.cli", "read bench logs (MCAP, CSV) into run tables and runs.csv"),
    "profile": (
        "pipeline.ingest.profile_cli",
        "list a TDMS/LVM/CSV log's channels and write a bench profile skeleton",
    ),
    "energy": ("pipeline.energy.cli", "recovered energy and efficiency per cycle and run"),
    "simulate": ("pipeline.model.cli", "simulate the EER rig for an operating point"),
    "fit": ("pipeline.calibrate.cli", "calibrate the model on a campaign (lmfit)"),
    "validate": ("pipeline.validate.cli", "validation metrics of a parameter set"),
    "design": ("pipeline.design.cli", "settings to run: Pareto front and recommendation from the model"),
    "report": ("pipeline.report.cli", "HTML and PDF validation report"),
    "run": ("pipeline.run", "the whole pipeline: ingest, energy, fit, validate, report"),
}


def build_parser() -> argparse.ArgumentParser:
    """Return the ``eer`` argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="eer", description="Exhaust-energy-recovery bench data pipeline."
    )
    parser.add_argument("--version", action="version", version=f"eer-pipeline {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        try:
            module = import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # step not installed in this build
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``eer`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args._module.run(args) or 0)
    except EERError as exc:
        print(f"eer {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"eer {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
