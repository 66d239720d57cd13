"""The ``eer`` command line: one sub-command per pipeline step.

Each step lives in its own module with two functions, ``add_arguments(parser)``
and ``run(args) -> int`` (the exit status), and a table ``PATHS`` of its path options'
kinds (``pipeline.options``), so steps are added without touching the others. Only
the module of the command that runs is imported, and its top level is light (numpy,
pandas, numba load inside ``run``): ``eer --help`` and ``eer COMMAND --help`` start in
a fraction of a second (``benchmarks/startup.py``).

The ``eer`` script (:func:`entry`, also ``python -m pipeline``) pins the floating-point
paths (:func:`pipeline.fp_env.pin`) before anything loads numpy.

Library messages go through ``logging`` (loggers under ``pipeline``); :func:`main`
installs the one handler that shows them on stderr, as plain lines, INFO and up
(``--quiet``: WARNING and up). API users route or silence them with the ``logging``
module; the progress bars are the CLIs' own (``pipeline.progress``).
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib import import_module

from pipeline.errors import EERError, ParameterError
from pipeline.options import check_paths
from pipeline.workflow.steps import by_name


def _step(name: str) -> tuple[str, str]:
    """(module, help) of a pipeline step's sub-command, from the step table."""
    spec = by_name(name)
    return spec.module, spec.help


#: sub-command -> (module, one-line help); the pipeline steps' from their table
#: (``pipeline.workflow.steps``; ``eer run`` is the command of the ``summary`` step)
COMMANDS: dict[str, tuple[str, str]] = {
    "ingest": _step("ingest"),
    "profile": (
        "pipeline.ingest.profile_cli",
        "list a TDMS/LVM/CSV log's channels and write a bench profile skeleton",
    ),
    "energy": _step("energy"),
    "identify": _step("identify"),
    "simulate": ("pipeline.model.cli", "simulate the EER rig for an operating point"),
    "fit": _step("fit"),
    "validate": _step("validate"),
    "design": ("pipeline.design.cli", "settings to run: Pareto front and recommendation from the model"),
    "next": ("pipeline.design.next_cli", "runs to make next so that the unidentified parameters become identified"),
    "report": _step("report"),
    "run": _step("summary"),
}


class _StderrHandler(logging.Handler):
    """Writes each record's message as one line to the *current* ``sys.stderr``
    (looked up per record, so a redirected or captured stderr gets the lines)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            print(self.format(record), file=sys.stderr)
        except Exception:
            self.handleError(record)


def setup_logging(quiet: bool = False) -> logging.Logger:
    """Show the ``pipeline`` loggers' messages on stderr: INFO and up, WARNING with ``quiet``.

    Installs one handler (calling this again only sets the level), so the lines users
    see are the messages themselves, as the commands printed them before.
    """
    logger = logging.getLogger("pipeline")
    handler = next((h for h in logger.handlers if isinstance(h, _StderrHandler)), None)
    if handler is None:
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    level = logging.WARNING if quiet else logging.INFO
    handler.setLevel(level)
    logger.setLevel(level)
    return logger


class _Version(argparse.Action):
    """``--version``: the package's version, read from its metadata only when asked."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        kwargs.setdefault("help", "show the version and exit")
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from pipeline import __version__

        print(f"eer-pipeline {__version__}")
        parser.exit()


def command_of(argv: list[str]) -> str | None:
    """The sub-command an ``eer`` command line names (its first word that is not an
    option; ``eer`` has no option that takes a value), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def _add_command(sub, name: str) -> None:
    """Add sub-command ``name`` with its options (importing its module)."""
    module_name, help_text = COMMANDS[name]
    try:
        module = import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return  # step not installed in this build: argparse says "invalid choice"
        raise
    p = sub.add_parser(name, help=help_text, description=help_text)
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    module.add_arguments(p)
    kinds = dict(getattr(module, "PATHS", {}))
    names = {}
    for action in p._actions:
        if action.dest in kinds:
            flags = [f for f in action.option_strings if f.startswith("--")]
            names[action.dest] = (flags or action.option_strings or [action.metavar or action.dest])[0]
    p.set_defaults(_module=module, _paths=kinds, _path_names=names)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """Return the ``eer`` argument parser.

    Parameters
    ----------
    argv : list of str or None
        The command line to parse: only the sub-command it names gets its options (only
        that module is imported); None: every sub-command gets them.
    """
    parser = argparse.ArgumentParser(
        prog="eer", description="Exhaust-energy-recovery bench data pipeline."
    )
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = None if argv is None else command_of(argv)
    for name, (_module, help_text) in COMMANDS.items():
        if argv is None or name == chosen:
            _add_command(sub, name)
        else:  # listed in `eer --help`; its options are added only when it runs
            sub.add_parser(name, help=help_text, description=help_text)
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


def prepare(args: argparse.Namespace) -> None:
    """Check a parsed command line before its command does any work: the shared
    options (:func:`check_common_options`) and every declared path option
    (``PATHS``, :func:`pipeline.options.check_paths`)."""
    check_common_options(args)
    check_paths(args, getattr(args, "_paths", {}), getattr(args, "_path_names", {}))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``eer`` console script; returns the exit status.

    0 on success, 1 when a run or input file failed (an ``EERError``, or an
    ``OSError`` naming a file), 2 on a usage error (argparse's, a value out of its
    valid range or a path of the wrong kind: ``ParameterError``), 130 after Ctrl-C.
    Errors are one line on stderr, ``eer COMMAND: message`` (``eer COMMAND: PATH:
    what is wrong`` for a file), with no traceback.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    setup_logging(bool(getattr(args, "quiet", False)))
    try:
        prepare(args)
        return int(args._module.run(args) or 0)
    except _usage_errors() as exc:
        print(f"eer {args.command}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except EERError as exc:
        # an error listing several defects (a bench profile's) keeps one line each
        for line in getattr(exc, "lines", None) or [exc]:
            print(f"eer {args.command}: {_one_line(line)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # a file that could not be read or written, found late
        if exc.filename is None:
            raise
        print(f"eer {args.command}: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"eer {args.command}: interrupted", file=sys.stderr)
        return 130


#: exit statuses of an interrupted command (Ctrl-C, SIGTERM)
INTERRUPTED = (130, 143)


def entry() -> None:
    """The ``eer`` console script and ``python -m pipeline``: :func:`main`, then exit.

    An interrupted command leaves at once (``os._exit``, after flushing its output and
    logs): its temporary files are gone by then (the atomic writes clean up as the
    interrupt unwinds them) and its worker processes stopped, but the interpreter's own
    exit joins every executor thread and child process without a timeout, and a pool
    stopped in the middle of forking a worker could hold it there for ever (seen once
    under load in tests/test_pipeline.py).
    """
    from pipeline import fp_env

    fp_env.pin()  # before any command loads numpy (pipeline.fp_env)
    status = main()
    if status in INTERRUPTED:
        import logging
        import os

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":  # pragma: no cover
    entry()
