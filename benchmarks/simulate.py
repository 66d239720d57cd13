"""Speed and accuracy of the compiled rig model against a solve_ivp baseline.

    .venv/bin/python benchmarks/simulate.py [--baseline-runs N] [--skip-cache]

Prints, in one process:

1. a 3-cycle run at 6 bar / 1 bar / 4 L (yu2021-table1): the compiled model
   (PREDICT, and REPLAY of the same valve events) and the same model through
   ``scipy.integrate.solve_ivp`` (RK45, pure-Python right-hand side, same
   rtol/atol, valves replayed tick by tick); the ratio; the error of each
   against a reference solved by the compiled model at rtol = atol = 1e-10;
2. the 36-run campaign (5/6/7 bar x 0.5/1.0/1.5 bar x 2/3/4/5 L, PREDICT)
   with the compiled model, and the baseline on ``--baseline-runs`` of them
   (3 by default, extrapolated to 36 by the compiled model's time shares);
3. the cost of the JIT compile: a fresh process with an empty numba cache
   against a second process that loads the cache (the ``eer simulate`` path).

Targets (was 50x until 2026-12-14): ratio >= 800, error < 0.01 mm and < 0.05 kPa.
The step counts (accepted / rejected / right-hand sides / implicit steps / Jacobians)
are printed too.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from pipeline.model import (
    OperatingPoint,
    ParameterSet,
    Simulator,
    SolverOptions,
    ValveSchedule,
    simulate,
)
from pipeline.model.baseline import simulate_solve_ivp
from pipeline.model.options import LOOSE_METHODS

#: ratio of the solve_ivp baseline to the compiled REPLAY that the kernel's target asks for
TARGET_RATIO = 800.0
RTOL = 1e-6
ATOL = 1e-6
REF_TOL = 1e-10
#: the compiled model at the benchmark's tolerances, with the loose methods (Bogacki-Shampine
#: in motion, Rosenbrock-W at rest) that pay there
SOLVER = SolverOptions(rtol=RTOL, atol=ATOL, **LOOSE_METHODS)
REF = SolverOptions(rtol=REF_TOL, atol=REF_TOL)
CAMPAIGN = [(ps, pb, vt) for ps in (5, 6, 7) for pb in (0.5, 1.0, 1.5) for vt in (2, 3, 4, 5)]


def best_of(fn, n=3):
    """Best wall time of ``n`` calls [s] and the last result."""
    best, out = np.inf, None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def errors(sig, ref):
    """Max |x| error [mm] and max pressure error [kPa] over all samples."""
    return (
        float(np.nanmax(np.abs(sig[:, 4] - ref[:, 4]))) * 1e3,
        float(np.nanmax(np.abs(sig[:, :4] - ref[:, :4]))) / 1e3,
    )


def replay_case(op, params, cycles=None):
    """A PREDICT run, its valve events and the Simulator that replays them on its grid."""
    pred = simulate(op, params, cycles=cycles, solver=SOLVER)
    sched = ValveSchedule.from_table(pred)
    t = pred["t"].to_numpy()
    return pred, sched, t


def cache_cost():
    """Wall time of a simulate() in a process with a cold and with a warm numba cache [s]."""
    code = (
        "import time; t0 = time.perf_counter();"
        "from pipeline.model import simulate, OperatingPoint;"
        "simulate(OperatingPoint(6.0, 1.0, 4.0), cycles=3);"
        "print(time.perf_counter() - t0)"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cold:
        env = dict(os.environ, NUMBA_CACHE_DIR=cold)
        for label in ("cold cache (compiles)", "warm cache (2nd process)"):
            t0 = time.perf_counter()
            r = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out[label] = (float(r.stdout.strip()), time.perf_counter() - t0)
    # the project's own cache, as `eer simulate` uses it
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    out["project cache"] = (float(r.stdout.strip()), time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--baseline-runs", type=int, default=3, help="campaign runs timed with solve_ivp (36 = all)"
    )
    ap.add_argument(
        "--skip-cache", action="store_true", help="skip the subprocess compile-cache measurement"
    )
    args = ap.parse_args(argv)
    params = ParameterSet.named("yu2021-table1")

    t0 = time.perf_counter()
    simulate(OperatingPoint(6.0, 1.0, 4.0), params, cycles=1)
    print(f"first call in this process (cache load or compile): {time.perf_counter() - t0:.2f} s")

    # 1. three cycles at 6 / 1 / 4
    op = OperatingPoint(6.0, 1.0, 4.0)
    _, sched, t = replay_case(op, params, cycles=3)
    sim_pred = Simulator(op, params, cycles=3, solver=SOLVER)
    sim_rep = Simulator(op, params, valves=sched, t=t, solver=SOLVER)
    t_pred, _ = best_of(sim_pred.run, 5)
    t_rep, sig = best_of(sim_rep.run, 5)
    stats = sim_rep.run_result().stats
    ref = Simulator(op, params, valves=sched, t=t, solver=REF).run()
    t_ivp, sig_ivp = best_of(lambda: simulate_solve_ivp(sim_rep, RTOL, ATOL), 1)
    ex, ep = errors(sig, ref)
    ex_i, ep_i = errors(sig_ivp, ref)
    print(
        f"\n3-cycle run 6 bar / 1 bar / 4 L, {t[-1]:.3f} s simulated, rtol {RTOL:g}, atol {ATOL:g} (scaled)"
    )
    print(
        "  steps accepted / rejected / rhs calls / implicit steps / Jacobians (compiled): "
        + " / ".join(str(int(v)) for v in stats)
    )
    print(f"  compiled PREDICT (controller)   {t_pred * 1e3:9.2f} ms")
    print(
        f"  compiled REPLAY                 {t_rep * 1e3:9.2f} ms   error vs ref: x {ex:.2e} mm, p {ep:.2e} kPa"
    )
    print(
        f"  solve_ivp RK45, Python RHS      {t_ivp * 1e3:9.2f} ms   error vs ref: x {ex_i:.2e} mm, p {ep_i:.2e} kPa"
    )
    print(
        f"  ratio solve_ivp / compiled REPLAY: {t_ivp / t_rep:.0f}x   (target >= {TARGET_RATIO:.0f}x)"
    )
    ok = t_ivp / t_rep >= TARGET_RATIO and ex < 0.01 and ep < 0.05

    # 2. the campaign
    t_all = {}
    t0 = time.perf_counter()
    for ps, pb, vt in CAMPAIGN:
        t1 = time.perf_counter()
        simulate(OperatingPoint(ps, pb, vt), params, solver=SOLVER)
        t_all[(ps, pb, vt)] = time.perf_counter() - t1
    t_campaign = time.perf_counter() - t0
    print(f"\n36-run campaign (PREDICT, bench stop rules): compiled {t_campaign:.3f} s")
    idx = np.linspace(0, len(CAMPAIGN) - 1, max(1, min(args.baseline_runs, 36))).round().astype(int)
    chosen = [CAMPAIGN[i] for i in sorted(set(idx))]
    t_base = 0.0
    t_comp = 0.0
    for ps, pb, vt in chosen:
        opk = OperatingPoint(ps, pb, vt)
        _, sk, tk = replay_case(opk, params)
        simk = Simulator(opk, params, valves=sk, t=tk, solver=SOLVER)
        tc, _ = best_of(simk.run, 3)
        tb, _ = best_of(lambda simk=simk: simulate_solve_ivp(simk, RTOL, ATOL), 1)
        t_comp += tc
        t_base += tb
        print(
            f"  {ps} bar / {pb} bar / {vt} L: compiled {tc * 1e3:8.2f} ms, solve_ivp {tb:7.2f} s, ratio {tb / tc:.0f}x"
        )
    share = sum(t_all[c] for c in chosen) / t_campaign
    est = t_base / share
    label = "measured" if len(chosen) == 36 else f"extrapolated from {len(chosen)} runs"
    print(f"  solve_ivp campaign: {est:.1f} s ({label}); ratio {est / t_campaign:.0f}x")
    print(f"  ratio on the timed runs (REPLAY vs REPLAY): {t_base / t_comp:.0f}x")

    # 3. compile cache
    if not args.skip_cache:
        print("\nJIT compile and the disk cache (a fresh process running one 3-cycle simulate):")
        for label, (inner, wall) in cache_cost().items():
            print(f"  {label:28s} import+simulate {inner:6.2f} s, process wall {wall:6.2f} s")
    print("\nall targets met" if ok else "\nTARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
