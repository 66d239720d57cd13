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

The machine may be shared: besides wall times it prints CPU times (the baseline's
process time; the design's parent plus worker processes, from ``getrusage``), whose
ratio does not depend on what else runs, and the wall time the design would take on
``--workers`` free cores (CPU time / workers).

Target: the default design in at most 2 min on 2 cores. ``--out``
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


def _cpu() -> float:
    """CPU time of this process and its finished children (the worker pool) [s]."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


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

    from pipeline.design import cli
    from pipeline.ingest.reader import load_runs
    from pipeline.model import ParameterSet
    from pipeline.validate.config import load_validate_config
    from pipeline.validate.core import simulate_run

    cfg = load_validate_config(None)
    run = next(r for r in load_runs(a.runs) if r.meta.run_id == "ps6_pb1.0_vt4")
    params = ParameterSet.from_file_or_name(a.params)
    simulate_run(run, params, "predict", cfg.solver.kwargs(), cfg.controller)  # warm-up (kernel cache)
    times, cpus = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_run(run, params, "predict", cfg.solver.kwargs(), cfg.controller)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    base, base_cpu = min(times), min(cpus)
    print(
        f"baseline: one eer validate predict simulation (ps6_pb1.0_vt4): {base:.3f} s wall, "
        f"{base_cpu:.3f} s CPU"
    )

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
    t0, c0 = time.perf_counter(), _cpu()
    status = cli.run(args)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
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
    print(
        f"CPU: {cpu:.1f} s in all = {cpu / n:.3f} s per point = {cpu / n / base_cpu:.1f} x the "
        f"baseline's CPU (ideal {sims}); on {a.workers} free core(s): about "
        f"{cpu / a.workers:.0f} s wall"
    )
    failed = int((frame["status"] != "ok").sum())
    print(
        f"points that did not simulate: {failed}; "
        f"median draws ok {int(np.median(frame['n_draws']))}; files in {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
