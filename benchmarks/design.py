"""Time of the default ``eer design`` against one ``eer validate`` predict simulation.

    PYTHONPATH=. .venv/bin/python benchmarks/design.py [--params data/fit/params.json]
        [--runs data/runs] [--workers 2] [--samples 32] [--out DIR]

Prints, in one process:

1. the baseline: one predict-mode simulation as ``eer validate`` runs it
   (``pipeline.validate.core.simulate_run`` at ps6_pb1.0_vt4's operating point,
   best of 3, after a warm-up that loads the compiled kernel);
2. the default design (the fitted campaign's ranges, at least 100 points, with
   ``--samples`` parameter draws each) on ``--workers`` processes of
   ``pipeline.parallel``: wall time, points, time per point, and the per-point
   ratio to the baseline (with 1 + samples simulations per point, the ideal
   ratio on one core is 1 + samples; on W cores (1 + samples) / W).

Target (issue 15): the default design in at most 2 min on 2 cores. ``--out``
keeps the design's files (default: a temporary folder).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 120.0


def main(argv=None) -> int:
    """Run the benchmark; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="data/fit/params.json")
    ap.add_argument("--runs", default="data/runs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--constraint", action="append", default=[], help="passed to eer design (repeatable)"
    )
    a = ap.parse_args(argv)

    from pipeline.calibrate.adapter import load_parameter_set
    from pipeline.calibrate.runs_io import load_runs
    from pipeline.design import cli
    from pipeline.validate.config import load_validate_config
    from pipeline.validate.core import simulate_run

    cfg = load_validate_config(None)
    run = next(r for r in load_runs(a.runs) if r.meta.run_id == "ps6_pb1.0_vt4")
    params = load_parameter_set(a.params)
    simulate_run(run, params, "predict", cfg.solver, cfg.controller)  # warm-up (kernel cache)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate_run(run, params, "predict", cfg.solver, cfg.controller)
        times.append(time.perf_counter() - t0)
    base = min(times)
    print(f"baseline: one eer validate predict simulation (ps6_pb1.0_vt4): {base:.3f} s")

    out = a.out or tempfile.mkdtemp(prefix="eer-design-bench-")
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    args = parser.parse_args(
        [
            "--params",
            a.params,
            "--runs",
            a.runs,
            "--out",
            out,
            "--samples",
            str(a.samples),
            "--workers",
            str(a.workers),
        ]
        + [x for c in a.constraint for x in ("--constraint", c)]
    )
    args.quiet = True
    t0 = time.perf_counter()
    status = cli.run(args)
    wall = time.perf_counter() - t0
    import pandas as pd

    frame = pd.read_csv(Path(out) / "design.csv")
    n = len(frame)
    per_point = wall / n
    sims = 1 + a.samples
    print(
        f"default design: {n} points x {sims} simulations, {a.workers} worker(s): "
        f"{wall:.1f} s (exit status {status}); target {TARGET_S:.0f} s on 2 cores: "
        f"{'met' if wall <= TARGET_S else 'NOT met'}"
    )
    print(
        f"per point: {per_point:.3f} s = {per_point / base:.2f} x one validate predict "
        f"simulation (ideal {sims / a.workers:.1f} x: {sims} simulations on {a.workers} "
        f"worker(s)); per simulation {per_point * a.workers / sims:.3f} s of one core"
    )
    failed = int((frame["status"] != "ok").sum())
    print(
        f"points that did not simulate: {failed}; "
        f"median draws ok {int(np.median(frame['n_draws']))}; files in {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
