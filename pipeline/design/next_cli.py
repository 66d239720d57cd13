"""``eer next``: which runs to make next, so that the parameters left unidentified become so.

Reads a fit's params.json (covariance, flags, ``fit.residual_model``) and the runs it
was fitted on (their operating points: the default space, as ``eer design``'s),
predicts every candidate point of ``--space``, forms the information its run would
add (:mod:`pipeline.design.next_info`), and chooses ``--count`` points greedily by
D-optimality on the targets (:mod:`pipeline.design.next_choice`). Writes
``next.csv``, ``next.json`` and ``next.html`` to ``--out``, each atomically, after
every candidate is done; bad input is one line and exit 2, with nothing written.
See docs/next.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pipeline.options import DIR, OUT_DIR, TEXT
from pipeline.paths import DEFAULT

#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"params": TEXT, "runs": DIR, "out": OUT_DIR, "config": TEXT}

OUTPUTS = ("next.csv", "next.json", "next.html")
#: most candidates of a grid (each costs a predict and a Jacobian of replays)
MAX_CANDIDATES = 2000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer next``."""
    parser.add_argument("--params", default=str(DEFAULT.params),
                        help="params.json of `eer fit` (default: %(default)s)")
    parser.add_argument("--runs", default=str(DEFAULT.runs),
                        help="folder of the ingested runs the fit used (default: %(default)s)")
    parser.add_argument("--out", default=str(DEFAULT.next),
                        help="folder for next.csv, next.json, next.html (default: %(default)s)")
    parser.add_argument(
        "--space", default=None,
        help="factor=start:stop:step,... over supply_pressure_bar, critical_pressure_bar, "
        "tank_volume_l, load_mass_kg, as in `eer design` (default: the fitted campaign's "
        "ranges, at least 100 points)",
    )
    parser.add_argument("--count", type=int, default=3, help="runs to choose (default: 3)")
    parser.add_argument(
        "--target", default=None, metavar="PARAM,...",
        help="parameters whose intervals to shrink (default: those the fit flags not "
        "identified, except those that only compensate a model error)",
    )
    parser.add_argument("--extrapolate", action="store_true",
                        help="allow candidates outside the fitted ranges")
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler (default $EER_SCHEDULER; none: local)")
    parser.add_argument(
        "--config", default=None,
        help=f"params.yaml whose validate: section gives the predict mode's solver and "
        f"controller (default: ./{DEFAULT.config} if present)",
    )


def _fail(message: str) -> int:
    print(f"eer next: {message}", file=sys.stderr)
    return 2


def check_valid_ranges(space) -> None:
    """ParameterError when a level lies outside the metadata's valid range
    (:data:`pipeline.ingest.meta.VALID_RANGES`, bench units)."""
    from pipeline.errors import ParameterError
    from pipeline.ingest.meta import VALID_RANGES

    for factor, levels in space.levels.items():
        lo, hi = VALID_RANGES[factor]
        bad = [float(v) for v in levels if not lo <= float(v) <= hi]
        if bad:
            shown = ", ".join(f"{v:g}" for v in bad[:4]) + (" ..." if len(bad) > 4 else "")
            raise ParameterError(
                f"--space: {factor} {shown} outside the valid range [{lo:g}, {hi:g}] of the "
                "run metadata (pipeline/ingest/meta.py)"
            )


def prepare(args: argparse.Namespace) -> dict:
    """Every input, checked; raises ``EERError`` on the first bad one (nothing run yet)."""
    from pipeline.config import cli_config_and_overrides
    from pipeline.design.campaign import fit_campaign
    from pipeline.design.next_plan import next_problem
    from pipeline.design.space import describe_outside, design_space
    from pipeline.errors import ParameterError
    from pipeline.fit_record import read_fit_record
    from pipeline.parallel import scheduler_address
    from pipeline.validate.config import load_validate_config

    if args.count < 1:
        raise ParameterError(f"--count {args.count}: must be 1 or more")
    config, overrides = cli_config_and_overrides(args, str(DEFAULT.config))
    cfg = load_validate_config(config, overrides)
    record = read_fit_record(args.params)
    targets = args.target.split(",") if args.target else None
    problem = next_problem(record, targets)
    campaign = fit_campaign(record, args.runs, str(args.params))
    space = design_space(campaign, args.space)
    check_valid_ranges(space)
    outside = space.outside()
    if outside and not args.extrapolate:
        raise ParameterError(
            "--space: " + describe_outside(outside, space.spans)
            + " (the model was fitted there only; --extrapolate to predict anyway)"
        )
    if space.n_points > MAX_CANDIDATES:
        raise ParameterError(
            f"--space: {space.n_points} candidates (most {MAX_CANDIDATES}); use a coarser step"
        )
    if args.count > space.n_points:
        raise ParameterError(
            f"--count {args.count}: more than the {space.n_points} candidates of the space"
        )
    return {
        "params": str(args.params),
        "record": record,
        "problem": problem,
        "campaign": campaign,
        "space": space,
        "solver": cfg.solver.kwargs(),
        "controller": dict(cfg.controller),
        "workers": args.workers if args.workers is not None else cfg.workers,
        "scheduler": scheduler_address(getattr(args, "scheduler", None)),
    }


def evaluate(points, plan: dict, quiet: bool) -> list[dict]:
    """:func:`~pipeline.design.next_info.candidate_information` of every point, in parallel."""
    from pipeline.design.next_info import candidate_information
    from pipeline.model.jit_cache import announce_compile
    from pipeline.parallel import map_runs

    pr = plan["problem"]
    base = plan["campaign"].base()
    tasks = [
        (dict(p), base, plan["params"], tuple(pr.names), pr.values, pr.steps, pr.upper,
         pr.model, plan["solver"], plan["controller"])
        for p in points.to_dict("records")
    ]
    announce_compile()
    return map_runs(candidate_information, tasks, workers=plan["workers"],
                    scheduler=plan.get("scheduler"), description="eer next: candidates",
                    quiet=quiet)


def run(args: argparse.Namespace) -> int:
    """Choose the next runs and write their files (see the module docstring)."""
    from pipeline.design.next_outputs import build_outputs
    from pipeline.errors import EERError

    quiet = bool(getattr(args, "quiet", False))
    try:
        plan = prepare(args)
    except EERError as exc:
        return _fail(str(exc))
    t0 = time.perf_counter()
    points = plan["space"].grid()
    results = evaluate(points, plan, quiet)
    n_ok = sum(r["status"] == "ok" for r in results)
    if n_ok < args.count:
        return _fail(f"only {n_ok} of {len(results)} candidates simulated; --count "
                     f"{args.count} cannot be met (see the errors with --workers 1)")
    files, doc = build_outputs(points, results, plan, args.count, time.perf_counter() - t0)
    write_outputs(Path(args.out), files)
    if not quiet:
        print(f"eer next: {len(points)} candidates; chosen "
              + ", ".join(c["point_id"] for c in doc["chosen"]) + f" ({args.out})",
              file=sys.stderr)
    return 0


def write_outputs(out: Path, files: dict) -> None:
    """Write every file into ``out``, each atomically."""
    from pipeline.atomic import write_text

    for name in OUTPUTS:
        write_text(out / name, files[name])
