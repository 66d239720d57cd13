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
from pipeline.errors import EERError, ParameterError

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


#: Exit status of a usage error: argparse's, a bad option value or a contradiction
#: between values (``ParameterError``, or a metadata or unit error raised on values
#: given on the command line).
EXIT_USAGE = 2
#: Exit status of a run or input file that failed (``EERError`` otherwise).
EXIT_FAILED = 1


def _usage_errors() -> tuple[type[Exception], ...]:
    """The error classes that mean "the values given are not valid" (exit 2)."""
    from pipeline.ingest.meta import MetaError
    from pipeline.ingest.units import UnitError

    return (ParameterError, MetaError, UnitError)


def _one_line(exc: Exception) -> str:
    """The error's message on one line (a wrapped YAML or JSON error spans several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def check_common_options(args: argparse.Namespace) -> None:
    """``ParameterError`` for a value of an option many commands share that cannot be
    right: ``--workers`` below 1, ``--out`` naming the ``--runs`` input folder."""
    from pathlib import Path

    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        raise ParameterError(f"--workers {workers}: must be 1 or more")
    runs, out = getattr(args, "runs", None), getattr(args, "out", None)
    if runs is not None and out is not None and Path(out).resolve() == Path(runs).resolve():
        raise ParameterError(f"--out {out}: is the --runs input folder; write elsewhere")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``eer`` console script; returns the exit status.

    0 on success, 1 when a run or input file failed (an ``EERError``), 2 on a usage
    error (argparse's, or a value out of its valid range: ``ParameterError``), 130
    after Ctrl-C. Errors are one line on stderr, ``eer COMMAND: message``, with no
    traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        check_common_options(args)
        return int(args._module.run(args) or 0)
    except _usage_errors() as exc:
        print(f"eer {args.command}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except EERError as exc:
        print(f"eer {args.command}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"eer {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
