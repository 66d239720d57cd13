"""``eer validate``: metrics of a parameter set on a campaign, replay and predict modes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pipeline.options import DIR, OUT_DIR, OUT_FILE, TEXT, add_print_config_argument
from pipeline.paths import DEFAULT

DEFAULT_OUT = str(DEFAULT.metrics_csv)
DEFAULT_RUNS = str(DEFAULT.runs)
DEFAULT_PARAMS = str(DEFAULT.params)
DEFAULT_CONFIG = str(DEFAULT.config)


#: the kinds of the path options, checked before the command runs (pipeline.options)
PATHS = {
    "runs": DIR,
    "params": TEXT,
    "out": OUT_FILE,
    "config": TEXT,
    "plots": OUT_DIR,
    "traces": OUT_DIR,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``eer validate``."""
    parser.add_argument("--runs", default=DEFAULT_RUNS, help="folder of ingested runs")
    parser.add_argument("--params", default=DEFAULT_PARAMS, help="params.json of `eer fit`")
    parser.add_argument("--out", default=DEFAULT_OUT, help="metrics CSV to write")
    parser.add_argument(
        "--config",
        default=None,
        help=f"params.yaml with a validate: section (default: ./{DEFAULT_CONFIG} if present)",
    )
    parser.add_argument(
        "--holdout",
        default=None,
        help="runs to mark holdout (default: the params file's holdout list)",
    )
    parser.add_argument(
        "--modes", default=None, help="comma-separated: replay,predict (default: both)"
    )
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler for the per-run simulations (default $EER_SCHEDULER; none: local)",
    )
    parser.add_argument(
        "--plots",
        default=None,
        help="folder for measured-vs-simulated figures of the holdout runs (optional; "
        "'none', the default, writes no figures)",
    )
    parser.add_argument(
        "--traces",
        default=None,
        help="folder for the simulated run tables, <run_id>.<mode>.parquet "
        "(default: sim/ beside --out; 'none' to store none)",
    )
    add_print_config_argument(parser, "validate")


def run(args: argparse.Namespace) -> int:
    """Write metrics.csv and its JSON summary (``<out stem>.summary.json``)."""
    from pipeline.atomic import write_csv, write_text
    from pipeline.campaign import select_holdout
    from pipeline.config import cli_config_and_overrides, config_yaml
    from pipeline.fit_record import read_fit_record
    from pipeline.ingest.reader import load_runs
    from pipeline.parallel import map_runs, scheduler_address
    from pipeline.schema import METRIC_SIGNALS, RUN_OK, SPLIT_FIT, SPLIT_HOLDOUT, SPLIT_UNSEEN
    from pipeline.validate.config import validate_section
    from pipeline.validate.core import metrics_frame, summary, validate_run

    scheduler = scheduler_address(getattr(args, "scheduler", None))
    config, overrides = cli_config_and_overrides(args, DEFAULT_CONFIG)
    if args.modes:
        overrides["modes"] = [m.strip() for m in args.modes.split(",") if m.strip()]
    # a bad key or value raises ConfigError: eer's dispatcher prints one line, exit 2
    raw, cfg = validate_section(config, overrides)
    if getattr(args, "print_config", False):
        print(config_yaml("validate", raw), end="")
        return 0
    quiet = bool(getattr(args, "quiet", False))
    record = read_fit_record(args.params)
    runs = load_runs(args.runs, quiet=quiet)
    if args.holdout is not None:
        holdout = set(select_holdout([r.meta for r in runs], args.holdout))
    else:
        holdout = set(record.runs_holdout)
    fitted = set(record.runs_fit)

    def split_of(run_id: str) -> str:
        if run_id in holdout:
            return SPLIT_HOLDOUT
        return SPLIT_FIT if not fitted or run_id in fitted else SPLIT_UNSEEN

    out = Path(args.out)
    traces = args.traces or str(out.parent / "sim")
    sim_dir = None if traces.lower() == "none" else traces
    if sim_dir:
        stale = Path(sim_dir)
        for old in stale.glob("*.parquet") if stale.is_dir() else []:
            old.unlink()  # traces of an earlier parameter set must not outlive it
    tasks = [
        (
            r,
            str(args.params),
            split_of(r.meta.run_id),
            cfg.modes,
            cfg.solver.kwargs(),
            cfg.controller,
            sim_dir,
            cfg.supply,
        )
        for r in runs
    ]
    from pipeline.model.jit_cache import announce_compile

    announce_compile()  # the first simulation may compile the kernel (about 1-2 min)
    results = map_runs(
        validate_run,
        tasks,
        workers=cfg.workers,
        scheduler=scheduler,
        description="validating",
        quiet=quiet,
    )
    frame = metrics_frame([row for rows in results for row in rows])
    write_csv(out, frame, float_format="%.6g")
    summ = summary(frame)
    write_text(out.with_suffix(".summary.json"), json.dumps(summ, indent=2) + "\n")
    if args.plots and args.plots.lower() != "none":  # not a folder called ./none
        from pipeline.model import ParameterSet
        from pipeline.validate.figures import save_overlays

        chosen = [r for r in runs if r.meta.run_id in holdout] or runs[:3]
        save_overlays(
            chosen,
            ParameterSet.from_file_or_name(str(args.params)),
            args.plots,
            cfg.modes,
            cfg.solver.kwargs(),
            cfg.controller,
            cfg.supply,
        )
    failed = frame[frame["status"] != RUN_OK]
    for _, row in failed.iterrows():
        print(f"eer validate: {row['run_id']} ({row['mode']}): {row['error']}", file=sys.stderr)
    if not quiet:
        for mode, splits in summ.items():
            for split, d in splits.items():
                med = {k: d[k]["median"] for k in (f"nrmse_{s}" for s in METRIC_SIGNALS)}
                print(
                    f"eer validate: {mode}/{split}: n={d['n_runs']} median "
                    + ", ".join(f"{k}={v:.4f}" for k, v in med.items() if v is not None)
                    + f"; cycles right {d['cycles_right']}/{d['n_runs']}",
                    file=sys.stderr,
                )
    return 1 if len(failed) else 0
