"""Speed of the joint calibration on the sample campaign (the calibration's target: < 3 min on 2 cores).

Prints, in one process:

* the wall time of one campaign evaluation (every fit run simulated once, replay mode)
  serially (1 worker, the baseline) and on the process pool (``--workers``), and their
  ratio;
* the wall time of the whole ``fit_campaign`` (global multi-start stage + final local
  least-squares + uncertainty) with the project's fit configuration, its stages, the
  number of simulations, the ratio of the fit time to the 180 s target, and the CPU
  per simulation;
* with ``--seeds N``, the same for N multi-start seeds and their medians: one fit's
  time moves by a factor 1.4 with the seed alone (docs/model.md, "The knotted
  boundary"), so a ratio of two codes' fit times means something only as a ratio of
  medians;
* with ``--batches``, where the fit's wall time goes: its simulation batches by stage,
  the forward-difference Jacobians (batches of at least ``JAC_MIN_VECTORS`` parameter
  vectors) apart from the single evaluations, and the fit's time without the Jacobians
  (what analytic sensitivities could at best leave; docs/model.md, "What bounds the
  fit's time").

Run: ``.venv/bin/python benchmarks/calibrate.py [--runs DIR] [--config params.yaml]
[--workers 2] [--holdout none|default] [--seeds 1] [--batches]``. Without ``--runs`` the sample
campaign in ``raw_data/`` is ingested into a temporary folder first (not timed).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# first, before numpy loads: pin numpy's and OpenBLAS's floating-point paths, as the
# eer command does (pipeline.fp_env)
from pipeline import fp_env

fp_env.pin()

# isort: split
import numpy as np  # noqa: E402 (after the pin)

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 180.0
#: a simulation batch of at least this many parameter vectors is a forward-difference
#: Jacobian (19 columns simulated for the project's 22 free parameters: the pressure
#: gains' columns need no simulation); an evaluation batch has one vector, or a few
JAC_MIN_VECTORS = 10
#: the fit's stages in the order they run, as ``FitResult.timings`` times them [s]
STAGES = ("prepare_s", "global_s", "local_s", "trust_s")


def _cpu() -> tuple[float, float]:
    """CPU seconds of this process and of its finished children (the worker pools)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def _campaign_eval(runs, cfg, workers: int) -> tuple[float, float]:
    """Wall time of one all-runs evaluation (after warm-up) and its residual norm."""
    from pipeline.calibrate.evaluators import Evaluator
    from pipeline.calibrate.problem import Residuals, prepare_run
    from pipeline.model import ParameterSet

    base = ParameterSet.from_file_or_name(cfg.start_set)
    vals = dict(base.values())
    v = np.array([p.value if p.value is not None else vals[p.name] for p in cfg.free])
    sig = [s.name for s in cfg.signals]
    items = [
        prepare_run(r, tuple(sig), cfg.decimate, supply=cfg.supply == "measured") for r in runs
    ]
    with Evaluator(items, base, cfg.names, cfg.solver.kwargs(), workers) as ev:
        ev.simulate([v])  # warm-up: builds the simulators, loads the compiled kernel
        t0 = time.perf_counter()
        sims = ev.simulate([v])[0]
        dt = time.perf_counter() - t0
    res = Residuals(items, sig, [s.sigma for s in cfg.signals], [s.weight for s in cfg.signals])
    return dt, float(np.linalg.norm(res.vector(sims)))


class _BatchLog:
    """Every simulation batch of the fit's local evaluators, timed: (start [s after
    ``t0``], parameter vectors, runs, wall [s]). A context manager that wraps
    ``Evaluator.simulate`` while it is open (the benchmark's instrument only)."""

    def __init__(self):
        self.rows: list[tuple[float, int, int, float]] = []
        self.t0 = time.perf_counter()

    def __enter__(self):
        from pipeline.calibrate.evaluators import local

        self._cls, self._orig = local.Evaluator, local.Evaluator.simulate

        def simulate(ev, vectors, runs=None):
            vectors = list(vectors)
            runs = None if runs is None else list(runs)  # counted, then simulated
            n_runs = len(ev.items) if runs is None else len(runs)
            t = time.perf_counter()
            out = self._orig(ev, vectors, runs)
            self.rows.append((t - self.t0, len(vectors), n_runs, time.perf_counter() - t))
            return out

        self._cls.simulate = simulate
        return self

    def __exit__(self, *exc):
        self._cls.simulate = self._orig
        self.wall = time.perf_counter() - self.t0  # the fit's wall time [s]

    def report(self, timings: dict) -> None:
        """Print the batches' wall time by stage and kind, and the fit without its
        Jacobians (``timings``: the fit's stage times [s], from the fit's start)."""
        total = self.wall
        edges = np.cumsum([timings.get(k, 0.0) for k in STAGES])
        names = [k[:-2] for k in STAGES] + ["supply"]
        table: dict[tuple[str, str], list[float]] = {}
        for start, n_vec, n_runs, wall in self.rows:
            stage = names[int(np.searchsorted(edges, start, side="right"))]
            kind = "Jacobian" if n_vec >= JAC_MIN_VECTORS else "evaluation"
            row = table.setdefault((stage, kind), [0, 0, 0.0])
            row[0] += 1
            row[1] += n_vec * n_runs
            row[2] += wall
        print("  simulation batches (stage, kind: batches, simulations, wall time):")
        for (stage, kind), (n, sims, wall) in sorted(table.items()):
            print(f"    {stage:7s} {kind:10s} {n:5d} {sims:7d} {wall:7.1f} s")
        jac = sum(v[2] for k, v in table.items() if k[1] == "Jacobian")
        evals = sum(v[2] for k, v in table.items() if k[1] == "evaluation")
        print(
            f"  Jacobians {jac:.1f} s, evaluations {evals:.1f} s, the rest (this process: "
            f"steps, SVDs, checks, pool starts) {total - jac - evals:.1f} s; the fit without "
            f"its Jacobians {total - jac:.1f} s"
        )


def _timed_fit(
    runs, cfg, holdout, t_serial: float, workers: int, batches: bool = False
) -> tuple[float, float]:
    """One ``fit_campaign`` (after ``fit.direct`` and the cylinder's bounds, as
    eer fit applies them) timed and printed; returns (wall time [s], CPU per simulation
    [s], the process and its workers)."""
    from pipeline.calibrate.direct import prepare_config
    from pipeline.calibrate.fitting import fit_campaign

    own0, kids0 = _cpu()
    t0 = time.perf_counter()
    cfg, _ = prepare_config(cfg, runs, holdout)
    print(f"  fit.direct held {len(cfg.held)} ({', '.join(sorted(cfg.held))}); "
          f"{len(cfg.free)} free parameters fitted")
    log = _BatchLog() if batches else contextlib.nullcontext()
    with log:
        result = fit_campaign(runs, cfg, holdout=holdout)
    total = time.perf_counter() - t0
    own1, kids1 = _cpu()
    cpu = (own1 - own0) + (kids1 - kids0)
    tm = result.timings
    print(
        f"joint fit incl. multi-start: {total:.1f} s (target {TARGET_S:.0f} s, "
        f"ratio to target {total / TARGET_S:.2f}); global {tm.get('global_s', 0):.1f} s, "
        f"local {tm.get('local_s', 0):.1f} s, supply stage {tm.get('supply_s', 0):.1f} s"
    )
    st = result.stats
    n_sim = max(st["n_simulations"], 1)
    print(
        f"  simulations {st['n_simulations']}, nfev {st['nfev']}, Jacobians "
        f"{st['n_jacobians']} ({st['n_jacobians_broyden']} Broyden), status {st['status']}, "
        f"redchi {st['redchi']:.3g}"
    )
    print(f"  fit time in campaign evaluations (serial): {total / t_serial:.1f}")
    print(
        f"  CPU time of the fit (this process + its workers): {cpu:.1f} s = "
        f"{cpu / max(total, 1e-9):.2f} cores busy on average (the machine is shared: "
        f"fewer than {workers} means other processes took the rest)"
    )
    # the fit's time is its path (how many simulations, how far from the optimum) times
    # the cost of one simulation: the second does not depend on the path's luck (the
    # supply stage's simulations are in the workers' CPU but not in the count: ~5 %)
    print(
        f"  per simulation: {(kids1 - kids0) / n_sim * 1e3:.1f} ms of the workers' CPU; "
        f"this process {own1 - own0:.1f} s CPU (docs/model.md, \"The knotted boundary\")"
    )
    if batches:
        log.report(tm)
    return total, cpu / n_sim


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=None, help="folder of ingested runs")
    ap.add_argument("--config", default=str(ROOT / "params.yaml"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--holdout", default="none", help="'none' (all 36 runs) or 'default'")
    ap.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="fit this many times: the configured multi-start seed, then 1, 2, ...; prints "
        "the median (one fit's time moves by a factor 1.4 with the seed; docs/model.md)",
    )
    ap.add_argument(
        "--batches",
        action="store_true",
        help="print the fit's simulation batches by stage: Jacobians and evaluations",
    )
    args = ap.parse_args(argv)

    from pipeline.calibrate.config import load_fit_config
    from pipeline.campaign import select_holdout
    from pipeline.ingest.reader import load_runs

    tmp = None
    runs_dir = args.runs
    if runs_dir is None:
        tmp = tempfile.TemporaryDirectory()
        runs_dir = tmp.name
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pipeline",
                "ingest",
                str(ROOT / "raw_data"),
                "--out",
                runs_dir,
                "--quiet",
            ],
            check=True,
        )
    config = args.config if Path(args.config).exists() else None
    cfg = load_fit_config(config, {"workers": args.workers})
    runs = load_runs(runs_dir)
    holdout = select_holdout([r.meta for r in runs], args.holdout)
    fit_runs = [r for r in runs if r.meta.run_id not in holdout]
    print(
        f"machine: {os.cpu_count()} cores; {len(fit_runs)} fit runs; "
        f"{len(cfg.free)} free parameters before fit.direct; config "
        f"{config or 'packaged defaults'}"
    )

    t_serial, _ = _campaign_eval(fit_runs, cfg, 1)
    t_par, _ = _campaign_eval(fit_runs, cfg, args.workers)
    print(
        f"one campaign evaluation: serial {t_serial:.2f} s (baseline), "
        f"{args.workers} workers {t_par:.2f} s, ratio {t_serial / t_par:.2f}x"
    )

    others = (s for s in itertools.count(1) if s != cfg.multistart.seed)
    seeds = [cfg.multistart.seed, *itertools.islice(others, max(args.seeds, 1) - 1)]
    rows = []
    for seed in seeds:
        if len(seeds) > 1:
            print(f"seed {seed}:")
        over = {"workers": args.workers, "multistart": {"seed": seed}}
        rows.append(_timed_fit(runs, load_fit_config(config, over), holdout, t_serial,
                               args.workers, args.batches))
    if len(rows) > 1:
        times = [r[0] for r in rows]
        per = [r[1] for r in rows]
        print(
            f"over {len(rows)} seeds: fit time median {np.median(times):.1f} s "
            f"(min {min(times):.1f}, max {max(times):.1f}); CPU per simulation median "
            f"{np.median(per) * 1e3:.1f} ms (the process and its workers)"
        )
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
