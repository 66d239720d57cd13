"""``eer fit``: calibrate the model's rig parameters on a campaign."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from contextlib import contextmanager

from pipeline.errors import ParameterError
from pipeline.options import DIR, OUT_DIR, OUT_FILE, TEXT, add_print_config_argument
from pipeline.paths import DEFAULT

DEFAULT_OUT = str(DEFAULT.params)
DEFAULT_RUNS = str(DEFAULT.runs)
DEFAULT_CONFIG = str(DEFAULT.config)


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"runs": DIR, "config": TEXT, "out": OUT_FILE, "identify": OUT_DIR}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer fit``."""
    parser.add_argument("--runs", default=DEFAULT_RUNS, help="folder of ingested runs")
    parser.add_argument(
        "--config",
        default=None,
        help=f"params.yaml with a fit: section (default: ./{DEFAULT_CONFIG} if present)",
    )
    parser.add_argument("--out", default=DEFAULT_OUT, help="parameter file to write")
    parser.add_argument(
        "--identify",
        default=str(DEFAULT.identify),
        help=f"folder of eer identify's identify.json, whose measured parameters the fit "
        f"holds (default {DEFAULT.identify}; missing: the fit identifies them itself)",
    )
    parser.add_argument(
        "--holdout",
        default=None,
        help="runs kept out of the fit: 'default' (fixed split, see docs/calibration.md), "
        "'none', or comma-separated run ids (default: from the config)",
    )
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler for the per-run simulations (default $EER_SCHEDULER; none: local)",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of the multi-start")
    parser.add_argument(
        "--profile-runs",
        type=int,
        default=None,
        help="runs the profile likelihoods use (fit.profile.runs, default 4; 0 = every fit "
        "run, the deeper and slower analysis, docs/calibration.md)",
    )
    add_print_config_argument(parser, "fit")


@contextmanager
def messages_on_stderr(quiet: bool):
    """The ``pipeline.calibrate`` loggers printed on stderr as ``eer fit: MESSAGE``
    (INFO and up; warnings only with ``quiet``) while the command runs, and not also
    through the ``pipeline`` logger's handler that ``eer`` installs."""
    logger = logging.getLogger("pipeline.calibrate")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("eer fit: %(message)s"))
    level, propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False  # not a second time through eer's own "pipeline" handler
    try:
        yield logging.getLogger(__name__).info
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate


def run(args: argparse.Namespace) -> int:
    """Run the fit and write params.json; a failed fit raises FitError (exit 1)."""
    with messages_on_stderr(bool(getattr(args, "quiet", False))) as log:
        return _run(args, log)


def _run(args: argparse.Namespace, log) -> int:
    from pipeline.calibrate.config import fit_config, fit_section
    from pipeline.calibrate.fitting import fit_campaign
    from pipeline.calibrate.params_file import write_params
    from pipeline.campaign import select_holdout
    from pipeline.config import cli_config_and_overrides, config_yaml
    from pipeline.ingest.reader import load_runs
    from pipeline.parallel import scheduler_address

    config, overrides = cli_config_and_overrides(args, DEFAULT_CONFIG)
    if args.seed is not None:
        overrides["multistart"] = {"seed": args.seed}
    if getattr(args, "profile_runs", None) is not None:
        overrides["profile"] = {"runs": args.profile_runs}
    # a bad key or value raises ConfigError: eer's dispatcher prints one line, exit 2
    raw, section, where = fit_section(config, overrides)
    if getattr(args, "print_config", False):
        print(config_yaml("fit", raw), end="")
        return 0
    cfg = fit_config(section, raw, where)
    scheduler = scheduler_address(getattr(args, "scheduler", None))
    quiet = bool(getattr(args, "quiet", False))
    t0 = time.perf_counter()
    runs = load_runs(args.runs, quiet=quiet)
    spec = args.holdout if args.holdout is not None else cfg.holdout
    holdout = select_holdout([r.meta for r in runs], spec)
    if all(r.meta.run_id in set(holdout) for r in runs):
        raise ParameterError(
            f"holdout {spec!r} holds out every run of {args.runs} ({len(runs)}): no run to fit"
        )
    from pipeline.calibrate.direct import prepare_config

    cfg, ident = prepare_config(cfg, runs, holdout, args.identify, args.runs, log)
    log(f"{len(runs)} runs, {len(holdout)} held out, {len(cfg.free)} free parameters")
    # the scheduler is passed down (fit_campaign(..., scheduler=)), not set in the environment
    result = fit_campaign(runs, cfg, holdout=holdout, quiet=quiet, scheduler=scheduler)
    doc = write_params(args.out, result, cfg)
    from pipeline.calibrate.force_outputs import write_force_outputs

    write_force_outputs(runs, doc, args.out, ident, log)
    log(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")
    if not quiet:
        trust = result.trust
        for name, v, se, m in zip(
            result.names,
            result.values,
            result.uncertainty.stderr,
            result.uncertainty.stderr_method,
            strict=True,
        ):
            line = f"  {name:>12s} = {v:.6g} +- {se:.3g} ({m})"
            if trust is not None:
                lo, hi = trust.ci95[name]
                line += f", 95 % [{lo:.6g}, {hi:.6g}] ({trust.ci_method[name]})"
                if not trust.identified[name]:
                    line += " NOT identified"
            print(line, file=sys.stderr)
        if trust is not None:
            for sentence in trust.summary_lines():
                print(f"  {sentence}", file=sys.stderr)
        sup = result.supply
        if sup is not None:
            for name, v, se in zip(sup.names, sup.values, sup.stderr, strict=True):
                print(
                    f"  {name:>12s} = {v:.6g} +- {se:.3g} (acf-ess, supply stage)", file=sys.stderr
                )
        for f in result.flags:
            print(f"  poorly identified: {f}", file=sys.stderr)
    return 0
