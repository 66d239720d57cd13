"""``eer run [RAW_DIR] [--out DIR] [--workers N] [--scheduler ADDR]``: the whole pipeline.

Ingest, energy, fit, validate, report, then the summary (``data/metrics.json``,
``data/runs.csv``), in that order. Each step is the same ``eer <step>`` command line
that ``dvc.yaml`` runs (the step table, ``pipeline.workflow.steps``), called in-process.

- Failure isolation: a run that fails in one step is listed with its reason and the
  others go on; a step that fails as a whole is recorded and the later steps run on
  what exists (the report notes what is missing). The exit status is 1 when anything
  failed, 0 otherwise.
- Resuming: every output is written atomically; a finished step leaves a stamp with
  the hashes of its inputs, parameters, code and outputs, so the next ``eer run``
  skips the steps that are up to date and redoes an interrupted one (``--force``
  redoes all).
- Scale-out: ``--scheduler tcp://host:8786`` (or ``EER_SCHEDULER``) sends the per-run
  work of every step that maps over runs (ingest, the fit's simulations, validation,
  the report's per-run sections) to a Dask cluster; see ``docs/scaling.md``. The
  address is read once, here, and passed to each step as its ``--scheduler``.
- Messages: the step log (``eer run: [i/n] ...``) and the steps' failures go through
  ``logging`` (logger ``pipeline.workflow.run``; the ``eer`` CLI shows them on stderr,
  ``--quiet`` keeps only the failures); the closing summary is the command's output
  (stdout).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import time
from pathlib import Path

from pipeline.errors import EERError
from pipeline.options import FILE_OR_DIR, OUT_DIR, TEXT
from pipeline.paths import DEFAULT
from pipeline.workflow import steps as rs

log = logging.getLogger(__name__)


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"raw": FILE_OR_DIR, "out": OUT_DIR, "config": TEXT, "profile": TEXT}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer run``."""
    parser.add_argument(
        "raw",
        nargs="?",
        default=str(DEFAULT.raw),
        metavar="RAW_DIR",
        help=f"folder of bench logs (default {DEFAULT.raw}/)",
    )
    parser.add_argument(
        "--out",
        default=".",
        metavar="DIR",
        help="output root: DIR/data/... and DIR/reports/ (default: the current folder)",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="params.yaml of the fit and validation (default ./params.yaml if present)",
    )
    parser.add_argument(
        "--profile",
        default=None,
        metavar="FILE",
        help="bench profile for TDMS/LVM/CSV logs of another bench (docs/ingest.md)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes per step (default: each step's own, the number of cores)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="Dask scheduler, e.g. tcp://host:8786 (default $EER_SCHEDULER; none: local)",
    )
    parser.add_argument(
        "--steps",
        default=None,
        help=f"comma-separated subset of {','.join(rs.STEPS)} (default: all, in order)",
    )
    parser.add_argument(
        "--force", action="store_true", help="redo every step, even those up to date"
    )


class Terminated(BaseException):
    """SIGTERM arrived: unwind like Ctrl-C so temporary files are removed."""


#: The signal that interrupted this run (compiled code may turn the interrupt into
#: another exception, e.g. numba's SystemError; this tells them apart).
_SIGNALLED: list[int] = []


@contextlib.contextmanager
def _signals_as_exceptions():
    """SIGINT -> KeyboardInterrupt, SIGTERM -> Terminated, and remember which came."""

    def handler(signum, frame):
        _SIGNALLED.append(signum)
        if signum == signal.SIGTERM:
            raise Terminated(signum)
        raise KeyboardInterrupt

    _SIGNALLED.clear()
    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _reraise_if_signalled() -> None:
    if _SIGNALLED:
        if _SIGNALLED[0] == signal.SIGTERM:
            raise Terminated(signal.SIGTERM)
        raise KeyboardInterrupt


def _call_step(argv: list[str]) -> int:
    """Run ``eer <argv>`` in this process; EERError propagates (the caller records it).

    A step given no ``--scheduler`` works locally: the environment was read once, by
    ``eer run`` itself, and its answer is already in ``argv``.
    """
    from pipeline.cli import build_parser, prepare

    args = build_parser(argv).parse_args(argv)
    if getattr(args, "scheduler", "") is None:
        args.scheduler = ""  # "" = no scheduler (pipeline.parallel.scheduler_address)
    prepare(args)  # the step's options and paths, checked as `eer STEP` checks them
    return int(args._module.run(args) or 0)


def _layout(args) -> rs.Layout:
    config = args.config
    if config is None:
        config = DEFAULT.config if DEFAULT.config.exists() else None
    profile = getattr(args, "profile", None)
    return rs.Layout(
        raw=Path(args.raw),
        root=Path(args.out),
        config=Path(config) if config else None,
        profile=Path(profile) if profile else None,
    )


def _steps(spec: str | None) -> list[str]:
    if not spec:
        return list(rs.STEPS)
    chosen = [s.strip() for s in spec.split(",") if s.strip()]
    bad = [s for s in chosen if s not in rs.STEPS]
    if bad:
        raise EERError(f"--steps: unknown step(s) {', '.join(bad)} (steps: {', '.join(rs.STEPS)})")
    return [s for s in rs.STEPS if s in chosen]


def run_pipeline(
    lay: rs.Layout,
    steps: list[str] | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
    force: bool = False,
) -> tuple[int, dict[str, str], object]:
    """Run ``steps`` (default all) on layout ``lay``.

    Parameters
    ----------
    lay : Layout
        Where the run reads and writes.
    steps : list of str, optional
        Names of the steps to run (default all, in order).
    workers : int, optional
        ``--workers`` of every step that takes it (default: each step's own).
    scheduler : str, optional
        Dask scheduler address (e.g. ``tcp://host:8786``) given to every step that maps
        over runs as its ``--scheduler``; None: every step works locally (the
        environment is not read here: ``eer run`` reads ``$EER_SCHEDULER``).
    quiet : bool
        No step log and ``--quiet`` to every step (failures are still logged).
    force : bool
        Redo every step, even those up to date.

    Returns
    -------
    status : int
        0 when every step and every run succeeded, 1 otherwise.
    done : dict
        ``{step: 'ran' | 'up to date' | 'failed' | 'skipped'}``.
    outcome : pipeline.workflow.summary.Outcome
        What the summary step gathered (None when it was not run).
    """
    steps = list(steps or rs.STEPS)
    address = scheduler or None
    if address:  # workers resolve paths on their own machines: give them absolute ones
        lay = rs.Layout(
            raw=lay.raw.resolve(),
            root=lay.root.resolve(),
            config=lay.config.resolve() if lay.config else None,
            profile=lay.profile.resolve() if lay.profile else None,
        )
    if lay.raw.exists() and "ingest" in steps and not lay.raw.is_dir() and not lay.raw.is_file():
        raise EERError(f"{lay.raw}: not a file or folder")
    for tmp in rs.remove_temporaries(lay):
        if not quiet:
            log.info("eer run: removed %s left by an interrupted run", tmp)
    code = rs.code_hash()
    done: dict[str, str] = {}
    errors: dict[str, str] = {}
    status = 0
    outcome = None
    work = [s for s in steps if s != "summary"]
    with _signals_as_exceptions():
        for i, step in enumerate(work, 1):
            missing = [p for p in rs.step_needs(step, lay) if not p.exists()]
            if missing:
                done[step] = "skipped"
                errors[step] = f"not run: {', '.join(map(str, missing))} missing"
                status = 1
                continue
            fp = rs.fingerprint(step, lay, code)
            if not force and rs.up_to_date(step, lay, fp):
                done[step] = "up to date"
                if not quiet:
                    log.info("eer run: [%d/%d] %s: up to date", i, len(work), step)
                continue
            rc = _run_step(step, (i, len(work)), lay, fp, workers, address, quiet, errors, done)
            status = max(status, rc)
        if "summary" in steps:
            from pipeline.workflow.summary import collect, write_outputs

            outcome = collect(lay, errors)
            write_outputs(lay, outcome)
            done["summary"] = "ran"
            if outcome.failures:
                status = 1
    # stamps of steps that were up to date remember their own exit status
    for step, state in done.items():
        if state == "up to date":
            stamp = rs.read_stamp(step, lay) or {}
            status = max(status, 1 if stamp.get("status") else 0)
    return status, done, outcome


def _run_step(step, position, lay, fp, workers, address, quiet, errors, done) -> int:
    """Run one step of :func:`run_pipeline` and stamp it when its outputs are complete.

    Parameters
    ----------
    step : str
        Step name.
    position : tuple of int
        ``(i, n)``: the step's number and the number of steps, for the log.
    lay : Layout
        Where the run reads and writes.
    fp : dict
        The step's fingerprint (written to its stamp).
    workers : int or None
        ``--workers`` for a step that takes it.
    address : str or None
        Dask scheduler address for a step that takes ``--scheduler``.
    quiet : bool
        No step log and ``--quiet`` to the step.
    errors, done : dict
        ``{step: message}`` and ``{step: state}`` of :func:`run_pipeline`, filled in place.

    Returns
    -------
    int
        1 when the step exited non-zero or raised, 0 otherwise.
    """
    i, n = position
    spec = rs.by_name(step)
    argv = spec.argv(lay)
    if spec.workers and workers is not None:
        argv += ["--workers", str(workers)]
    if spec.workers and address:
        argv += ["--scheduler", address]
    if quiet:
        argv.insert(1, "--quiet")
    if not quiet:
        log.info("eer run: [%d/%d] eer %s", i, n, " ".join(argv))
    rs.clear_stamp(step, lay)
    rs.remove_outputs(step, lay)
    t0 = time.perf_counter()
    try:
        rc = _call_step(argv)
    except EERError as exc:
        _reraise_if_signalled()
        rc, errors[step] = 1, str(exc)
        log.error("eer %s: %s", step, exc)
    except (KeyboardInterrupt, Terminated):
        raise
    except Exception as exc:  # a bug in one step must not lose the others' outputs
        _reraise_if_signalled()
        kind = "failed" if isinstance(exc, OSError) else "crashed"  # OSError: I/O, network
        rc, errors[step] = 1, f"{kind}: {type(exc).__name__}: {exc}"
        log.error("eer %s: %s", step, errors[step])
    _reraise_if_signalled()  # a step that swallowed the interrupt is not finished
    if step not in errors and all(p.exists() for p in spec.outputs(lay)):
        rs.write_stamp(step, lay, fp, rc)
        done[step] = "ran"
    else:
        done[step] = "failed"
        errors.setdefault(step, f"exit status {rc}, outputs incomplete")
    if not quiet:
        log.info("eer run: %s %s in %.1f s", step, done[step], time.perf_counter() - t0)
    return 1 if rc else 0


def run(args: argparse.Namespace) -> int:
    """Run ``eer run``; returns 1 when any run or step failed, 0 otherwise."""
    from pipeline.parallel import scheduler_address

    lay = _layout(args)
    steps = _steps(args.steps)
    if "ingest" in steps and not lay.raw.exists():
        raise EERError(f"{lay.raw}: raw data folder not found")
    if "ingest" in steps:
        from pipeline.ingest.batch import find_logs

        find_logs([lay.raw], lay.profile)  # no bench log: say so now, not at the fit
    try:
        status, done, outcome = run_pipeline(
            lay,
            steps,
            workers=args.workers,
            scheduler=scheduler_address(args.scheduler),  # $EER_SCHEDULER: read here only
            quiet=args.quiet,
            force=args.force,
        )
    except Terminated:
        print("eer run: terminated; finished steps are kept, rerun to go on", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("eer run: interrupted; finished steps are kept, rerun to go on", file=sys.stderr)
        return 130
    if outcome is not None:
        if args.quiet:
            for f in outcome.failures:
                print(f"eer run: {f.source or f.run_id} ({f.step}): {f.reason}", file=sys.stderr)
        else:
            from pipeline.workflow.summary import closing_summary

            print(closing_summary(lay, outcome, done))
    return status
