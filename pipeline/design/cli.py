"""``eer design``: predict a space of operating points, mark the Pareto front, recommend one.

Every input is checked before the first simulation; a bad one (malformed SPEC,
unknown column, a range outside the fitted campaign without ``--extrapolate``)
is one line on stderr, exit status 2, and nothing written. All outputs are
computed in memory and then written, each atomically: an error or Ctrl-C leaves
no half-written file. Exit status 1 when no point meets the constraints (the
design is still written; recommendation.json says why there is no point).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pipeline.options import DIR, OUT_DIR, TEXT, add_print_config_argument
from pipeline.paths import DEFAULT

DEFAULT_RUNS = str(DEFAULT.runs)
DEFAULT_CONFIG = str(DEFAULT.config)
#: files of a design folder
OUTPUTS = (
    "design.csv",
    "design_draws.csv",
    "recommendation.json",
    "design.json",
    "design.html",
    "pareto.png",
    "pareto.svg",
)


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {"params": TEXT, "out": OUT_DIR, "reuse": DIR, "runs": DIR, "config": TEXT}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer design``."""
    from pipeline.design.settings import DRAW_SOLVER

    parser.add_argument("--params", default=None, help="params.json of `eer fit` (or a set)")
    parser.add_argument(
        "--out", default=None, help="folder for the design's files (required unless --print-config)"
    )
    parser.add_argument(
        "--space",
        default=None,
        help="factor=start:stop:step,... over supply_pressure_bar, critical_pressure_bar, "
        "tank_volume_l, load_mass_kg (a single value holds one fixed; default: the "
        "fitted campaign's ranges, at least 100 points)",
    )
    parser.add_argument("--load", type=float, default=None, help="moving mass [kg], held fixed")
    parser.add_argument(
        "--constraint",
        action="append",
        default=[],
        metavar="EXPR",
        help='"COL<=VALUE" or "COL>=VALUE" on a design.csv column (repeatable)',
    )
    goal = parser.add_mutually_exclusive_group()
    goal.add_argument("--maximize", metavar="COL", default=None, help="column to maximise")
    goal.add_argument("--minimize", metavar="COL", default=None, help="column to minimise")
    parser.add_argument(
        "--objectives",
        action="append",
        default=[],
        metavar="COL:SENSE,...",
        help="another Pareto front, e.g. efficiency:max,air_nl_per_cycle:min (repeatable; "
        "column pareto_<...>); `pareto` is always efficiency:max,t_3cycles_s:min",
    )
    parser.add_argument(
        "--samples", type=int, default=32, help="parameter draws for the 95 %% bands (0: none)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the parameter draws")
    parser.add_argument(
        "--draw-rtol",
        type=float,
        default=None,
        help="relative tolerance of the draws' simulations (default "
        f"{DRAW_SOLVER['rtol']:g}; the nominal point uses the validate: section's)",
    )
    parser.add_argument(
        "--draw-atol",
        type=float,
        default=None,
        help=f"absolute tolerance of the draws' simulations, scaled (default {DRAW_SOLVER['atol']:g})",
    )
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler for the points' simulations (default $EER_SCHEDULER; none: local)",
    )
    parser.add_argument(
        "--extrapolate",
        action="store_true",
        help="allow points outside the fitted ranges (marked in design.csv)",
    )
    parser.add_argument(
        "--search", default="grid", help="grid (every point of the SPEC) or nsga2 (pymoo)"
    )
    parser.add_argument("--population", type=int, default=24, help="NSGA-II population size")
    parser.add_argument("--generations", type=int, default=8, help="NSGA-II generations")
    parser.add_argument(
        "--reuse",
        default=None,
        metavar="DIR",
        help="recommend again from an earlier design in DIR (its design.csv, "
        "design_draws.csv, design.json) with new --constraint/--maximize/--objectives, "
        "without simulating",
    )
    parser.add_argument("--runs", default=DEFAULT_RUNS, help="folder of the ingested runs")
    parser.add_argument(
        "--config",
        default=None,
        help=f"params.yaml whose validate: section gives solver and controller "
        f"(default: ./{DEFAULT_CONFIG} if present)",
    )
    add_print_config_argument(parser, "validate")


def _fail(message: str) -> int:
    print(f"eer design: {message}", file=sys.stderr)
    return 2


def parse_goals(args: argparse.Namespace) -> dict:
    """Constraints, objective and Pareto objective sets, checked against design.csv's columns."""
    from pipeline.design.pareto import DEFAULT_OBJECTIVES, check_column, parse_objectives
    from pipeline.design.recommend import parse_constraint
    from pipeline.design.table import numeric_columns

    valid = numeric_columns()
    constraints = [parse_constraint(c, valid) for c in args.constraint]
    if args.minimize:
        objective, sense = check_column(args.minimize, valid, "--minimize"), "min"
    else:
        objective = check_column(args.maximize or "efficiency", valid, "--maximize")
        sense = "max"
    extra = [parse_objectives(o, valid) for o in args.objectives]
    return {
        "constraints": constraints,
        "objective": objective,
        "sense": sense,
        "objective_sets": [DEFAULT_OBJECTIVES, *extra],
    }


def prepare(args: argparse.Namespace) -> dict:
    """Every input, checked; raises ``EERError`` on the first bad one (nothing run yet)."""
    from pipeline.config import cli_config_and_overrides
    from pipeline.design.campaign import fit_campaign
    from pipeline.design.draws import fit_uncertainty
    from pipeline.design.search import SEARCHES
    from pipeline.design.space import (
        MAX_GRID_POINTS,
        describe_outside,
        design_space,
    )
    from pipeline.errors import ParameterError
    from pipeline.fit_record import fit_record, read_fit_record
    from pipeline.model import ParameterSet
    from pipeline.parallel import scheduler_address
    from pipeline.validate.config import load_validate_config

    if args.search not in SEARCHES:
        raise ParameterError(f"--search {args.search!r}: expected one of {', '.join(SEARCHES)}")
    if args.samples < 0:
        raise ParameterError(f"--samples {args.samples}: must be 0 or more")
    goals = parse_goals(args)
    config, overrides = cli_config_and_overrides(args, DEFAULT_CONFIG)
    cfg = load_validate_config(config, overrides)  # a bad params.yaml stops it first
    params_path = str(args.params)
    pset = ParameterSet.from_file_or_name(params_path)
    if Path(params_path).suffix.lower() == ".json":
        record = read_fit_record(params_path)  # a fit's file: its runs and uncertainty
    else:  # a named set or a YAML file: no run list, no uncertainty
        record = fit_record(pset.to_dict(), params_path)
    campaign = fit_campaign(record, args.runs, params_path)
    space = design_space(campaign, args.space, args.load)
    outside = space.outside()
    if outside and not args.extrapolate:
        raise ParameterError(
            "--space: "
            + describe_outside(outside, space.spans)
            + " (the model was fitted there only; --extrapolate to predict anyway)"
        )
    if args.search == "grid" and space.n_points > MAX_GRID_POINTS:
        raise ParameterError(
            f"--space: {space.n_points} grid points (most {MAX_GRID_POINTS}); "
            "use a coarser step or --search nsga2"
        )
    if args.search == "nsga2" and not space.varied:
        raise ParameterError("--search nsga2: the space varies no factor")
    return {
        "params": params_path,
        "record": record,
        "pset": pset,
        "campaign": campaign,
        "space": space,
        **goals,
        "uncertainty": fit_uncertainty(record, pset),
        "solver": cfg.solver.kwargs(),
        "draw_solver": draw_solver(args),
        "controller": dict(cfg.controller),
        "workers": args.workers if args.workers is not None else cfg.workers,
        "scheduler": scheduler_address(getattr(args, "scheduler", None)),
    }


def draw_solver(args) -> dict:
    """The draws' solver tolerances: ``--draw-rtol``/``--draw-atol`` over :data:`DRAW_SOLVER`."""
    import math

    from pipeline.design.settings import DRAW_SOLVER
    from pipeline.errors import ParameterError

    out = dict(DRAW_SOLVER)
    for key in ("rtol", "atol"):
        value = getattr(args, f"draw_{key}", None)
        if value is None:
            continue
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f"--draw-{key} {value}: must be a positive number")
        out[key] = float(value)
    return out


def evaluate(points, plan: dict, draws: list, quiet: bool, description: str) -> list[dict]:
    """``evaluate_point`` of every row of ``points``, on the worker pool."""
    from pipeline.design.evaluate import evaluate_point
    from pipeline.parallel import map_runs

    base = plan["campaign"].base()
    tasks = [
        (
            dict(p),
            base,
            plan["params"],
            draws,
            plan["solver"],
            plan["controller"],
            plan["draw_solver"],
        )
        for p in points.to_dict("records")
    ]
    from pipeline.model.jit_cache import announce_compile

    announce_compile()  # the first simulation may compile the kernel (about 1-2 min)
    return map_runs(
        evaluate_point,
        tasks,
        workers=plan["workers"],
        scheduler=plan.get("scheduler"),
        description=description,
        quiet=quiet,
    )


def run(args: argparse.Namespace) -> int:
    """Run the design and write its files (see the module docstring)."""
    from pipeline.design.draws import draw_sets
    from pipeline.errors import EERError

    if getattr(args, "print_config", False):
        return print_config(args)
    if not args.out:
        return _fail("--out DIR is required")
    quiet = bool(getattr(args, "quiet", False))
    if args.reuse:
        return run_reuse(args, quiet)
    if not args.params:
        return _fail("--params FILE is required (or --reuse DIR)")
    try:
        plan = prepare(args)
    except EERError as exc:
        return _fail(str(exc))
    t0 = time.perf_counter()
    space = plan["space"]
    draws = draw_sets(plan["uncertainty"], args.samples, args.seed)
    if args.samples and not plan["uncertainty"].names:
        draws = []
        print(
            f"eer design: {plan['params']}: no parameter has a stderr or ci95: no bands",
            file=sys.stderr,
        )
    if draws and plan["uncertainty"].held and not quiet:
        print(
            "eer design: held at their fitted values (see design.json): "
            + ", ".join(plan["uncertainty"].held),
            file=sys.stderr,
        )
    if args.search == "nsga2":
        from pipeline.design.search import nsga2_points

        points = nsga2_points(
            space,
            lambda pts: evaluate(pts, plan, [], True, "nsga2"),
            plan["objective_sets"][1 if len(plan["objective_sets"]) > 1 else 0],
            plan["constraints"],
            population=args.population,
            generations=args.generations,
            seed=args.seed,
        )
    else:
        points = space.grid()
    results = evaluate(points, plan, draws, quiet, "designing")
    elapsed = time.perf_counter() - t0
    from pipeline.design.table import design_table

    frame, draw_values = design_table(points, results, space.extrapolated(points))
    info = design_info(plan, args, elapsed, len(frame))
    return finish(frame, draw_values, plan, info, args, quiet)


def print_config(args: argparse.Namespace) -> int:
    """``--print-config``: the effective ``validate:`` section the design simulates with."""
    from pipeline.config import ConfigError, cli_config_and_overrides, config_yaml
    from pipeline.validate.config import validate_section

    try:
        raw, _ = validate_section(*cli_config_and_overrides(args, DEFAULT_CONFIG))
    except ConfigError as exc:
        return _fail(str(exc))
    print(config_yaml("validate", raw), end="")
    return 0


def finish(frame, draw_values, plan: dict, info: dict, args, quiet: bool) -> int:
    """Build, write and announce the outputs; return the exit status."""
    files, status, message = build_outputs(frame, draw_values, plan, info)
    write_outputs(Path(args.out), files)
    n_failed = int((frame["status"] != "ok").sum())
    if n_failed:
        print(
            f"eer design: {n_failed} of {len(frame)} points did not simulate "
            "(status/error in design.csv)",
            file=sys.stderr,
        )
    if message:
        print(f"eer design: {message}", file=sys.stderr)
    elif not quiet:
        rec = json.loads(files["recommendation.json"])
        print(
            f"eer design: {len(frame)} points; recommended {rec['point_id']}: {rec['why']}",
            file=sys.stderr,
        )
    return status


def run_reuse(args: argparse.Namespace, quiet: bool) -> int:
    """Recommend again from an earlier design's files (no simulation)."""
    from pipeline.design.table import read_design
    from pipeline.errors import EERError

    try:
        goals = parse_goals(args)
        frame, draw_values, info = read_design(args.reuse)
    except EERError as exc:
        return _fail(str(exc))
    info = {
        **info,
        "reused_from": str(args.reuse),
        "objectives": [[list(o) for o in objs] for objs in goals["objective_sets"]],
    }
    return finish(frame, draw_values, goals, info, args, quiet)


def design_info(plan: dict, args, elapsed: float, n_points: int) -> dict:
    """design.json: what the design was made from and with."""
    from pipeline import __version__

    space, unc = plan["space"], plan["uncertainty"]
    return {
        "params": plan["params"],
        "runs": plan["campaign"].source,
        "fit_runs": len(plan["campaign"].metas),
        "search": args.search,
        "n_points": n_points,
        "samples": int(args.samples),
        "seed": int(args.seed),
        "extrapolate": bool(args.extrapolate),
        "levels": {f: [float(v) for v in space.levels[f]] for f in space.levels},
        "fitted_spans": {f: list(space.spans[f]) for f in space.spans},
        "base": plan["campaign"].base(),
        "uncertainty": {"drawn": unc.method, "held": unc.held},
        "objectives": [[list(o) for o in objs] for objs in plan["objective_sets"]],
        "solver": plan["solver"],
        "draw_solver": plan["draw_solver"],
        "controller": plan["controller"],
        "elapsed_s": round(elapsed, 2),
        "software_version": __version__,
    }


def build_outputs(frame, draw_values, goals: dict, info: dict) -> tuple[dict, int, str]:
    """Every output file's content (bytes or text), the exit status and a message.

    ``goals``: ``constraints``, ``objective``, ``sense``, ``objective_sets``.
    """
    from pipeline.design.figures import pareto_figure_bytes
    from pipeline.design.html import design_html
    from pipeline.design.pareto import pareto_column, pareto_mask
    from pipeline.design.recommend import NoFeasiblePoint, no_recommendation, recommend
    from pipeline.design.table import draws_table

    frame = frame.drop(columns=[c for c in frame.columns if c.startswith("pareto")])
    for objs in goals["objective_sets"]:
        frame[pareto_column(objs)] = pareto_mask(frame, objs)
    tail = ["status", "error"]
    frame = frame[[c for c in frame.columns if c not in tail] + tail]
    status, message = 0, ""
    args = (goals["objective"], goals["sense"], goals["constraints"])
    try:
        rec = recommend(frame, draw_values, *args)
    except NoFeasiblePoint as exc:
        status, message = 1, str(exc)
        rec = no_recommendation(message, *args, len(frame))
    shown = {k: info[k] for k in ("params", "search", "n_points", "samples", "seed") if k in info}
    first = goals["objective_sets"][0]
    figs = pareto_figure_bytes(frame, first, rec)
    files = {
        "design.csv": frame.to_csv(index=False, float_format="%.6g"),
        "design_draws.csv": draws_table(frame, draw_values).to_csv(
            index=False, float_format="%.6g"
        ),
        "recommendation.json": json.dumps(rec, indent=2, allow_nan=False) + "\n",
        "design.json": json.dumps(info, indent=2, allow_nan=False) + "\n",
        "design.html": design_html(frame, rec if rec.get("point") else None, shown, first),
        "pareto.png": figs["png"],
        "pareto.svg": figs["svg"],
    }
    return files, status, message


def write_outputs(out: Path, files: dict) -> None:
    """Write every file of a design into ``out``, each atomically."""
    from pipeline.atomic import write_bytes, write_text

    for name in OUTPUTS:
        content = files[name]
        if isinstance(content, bytes):
            write_bytes(out / name, content)
        else:
            write_text(out / name, content)
