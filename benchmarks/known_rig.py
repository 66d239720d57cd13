"""A rig whose true parameters are known, fitted as a new user would.

The full-campaign version of ``tests/test_calibrate_structural.py``. A campaign of the
sample campaign's 36 operating points (their settings, geometry and load) is made by a
generator that the fitted model does not describe exactly (``tests/structural_rig.py``:
another friction law, unequal valve delays, pressure sensors with offsets and a 1 ms
lag, the bench's noise). Unlike the test, the bench controller runs each run (PREDICT
with the bench's stop rules, rtol 1e-8), so the valve events are the generator's own,
not the sample campaign's. Each run is written as a bench MCAP file, and then
``eer ingest`` and ``eer fit`` run with the project's ``params.yaml`` (default holdout),
exactly as on a bench's logs.

Printed: every free parameter whose meaning the two models share (the wall heat
transfer, the effective areas, the dead volumes, Val2's and Val3's delays, the pressure
gains, and the zero offsets where they are free) with the generator's value, the fit's value and ``ci95``, ``identified`` and
whether the claim holds (the interval covers the truth, or the parameter is flagged);
the friction force at 0.05 / 0.1 / 0.2 / 0.4 m/s against ``friction_curve`` (a claim
while every varied friction parameter is identified); the end stops' gains against the
generator's. The friction law's own parameters (f_s, f_c, beta, mu, u_s) are not
compared: with another Stribeck law they are other numbers. Exit status 1 when a claim
fails.

Run: ``.venv/bin/python benchmarks/known_rig.py [--out DIR] [--config params.yaml]``
(the generation about 1 min, then ``eer fit``'s time).
"""

from __future__ import annotations

import argparse
import json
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
sys.path.insert(0, str(ROOT / "tests"))

#: free parameters of the same meaning in the generator and the fitted model
SHARED = ("h_a", "h_b", "h_t", "A_sa", "A_sb", "A_ae", "A_et", "A_eo", "A_bo", "V0_a",
          "V0_b", "V_e", "d_v2", "d_v3", "g_pa", "g_pb", "g_pt", "o_pa", "o_pb", "o_pt")
FRICTION = ("f_s", "f_c", "beta", "mu", "u_s")
SPEEDS = (0.05, 0.1, 0.2, 0.4)  # [m/s]
SEED = 20261224


def write_generated(meta, path: Path, rng, note: str):
    """The generator's run at ``meta``'s operating point (the bench controller, rtol
    1e-8, then ``structural_rig.sensed``), written as a bench MCAP file to ``path``;
    returns the simulated table."""
    from structural_rig import TRUTH, sensed

    from pipeline.ingest.mcap_writer import write_run_mcap
    from pipeline.model import OperatingPoint, ParameterSet, SolverOptions, simulate

    truth = ParameterSet.named().with_values(TRUTH)
    sim = simulate(
        OperatingPoint.from_meta(meta), truth, solver=SolverOptions(rtol=1e-8, atol=1e-9)
    )
    sensed(sim, float(meta.ambient_pressure_pa), rng)
    strings = {**meta.to_strings(), "notes": f"SIMULATION: {note} (tests/structural_rig.py), "
               "bench controller"}
    write_run_mcap(path, sim, strings, rig_meta=meta.rig_strings())
    return sim


def truth_values() -> dict:
    """The generator's parameter values [SI] and sensor gains [-] and offsets [Pa], by the
    fitted model's names."""
    from structural_rig import GAIN, OFFSET, TRUTH

    from pipeline.model import ParameterSet

    values = dict(ParameterSet.named().with_values(TRUTH).values())
    sensors = {f"{k}_{c.replace('_', '')}": table[c] for k, table in (("g", GAIN), ("o", OFFSET))
               for c in ("p_a", "p_b", "p_t")}
    return {**values, **sensors}


def generate(raw: Path, out: Path, quiet: bool = False) -> dict:
    """Write the generator's campaign to ``out`` (one MCAP per run of ``raw``); returns
    the generator's parameter values [SI] and gains [-]."""
    from pipeline.ingest import read_run

    rng = np.random.default_rng(SEED)
    out.mkdir(parents=True, exist_ok=True)
    files = sorted(raw.glob("*.mcap"))
    for k, path in enumerate(files, 1):
        meta = read_run(path).meta
        sim = write_generated(meta, out / path.name, rng, "benchmarks/known_rig.py")
        if not quiet:
            print(f"  generated {path.stem}: {sim['t'].iloc[-1]:.2f} s ({k}/{len(files)})",
                  flush=True)
    return truth_values()


def claims(doc: dict, truth: dict) -> tuple[list[list], list[list], list[str]]:
    """The fit's claims about the generator: rows of the parameter table, rows of the
    friction table, and the failures (a claim whose interval misses the truth)."""
    from pipeline.calibrate.friction_curve import friction_magnitude

    params, fails, rows = doc["parameters"], [], []
    for name in SHARED:
        p = params.get(name)
        if not p or not p.get("vary"):
            continue
        lo, hi = p["ci95"]
        covered = lo <= truth[name] <= hi
        ok = covered or not p["identified"]
        rows.append([name, truth[name], p["value"], lo, hi, p["identified"],
                     "covered" if covered else ("flagged" if ok else "MISS")])
        if not ok:
            fails.append(f"{name}: {truth[name]:.4g} outside [{lo:.4g}, {hi:.4g}], identified")
    claimed = all(params[n]["identified"] for n in FRICTION if params.get(n, {}).get("vary"))
    curve = {round(r["v_m_s"], 6): r for r in doc.get("friction_curve") or []}
    frows = []
    for v in SPEEDS:
        r = curve[v]
        f_true = friction_magnitude(v, truth)
        covered = r["lo_n"] <= f_true <= r["hi_n"]
        ok = covered or not claimed
        frows.append([v, f_true, r["force_n"], r["lo_n"], r["hi_n"],
                      "covered" if covered else ("flagged" if ok else "MISS")])
        if not ok:
            fails.append(f"friction at {v} m/s: {f_true:.1f} N outside "
                         f"[{r['lo_n']:.1f}, {r['hi_n']:.1f}] N, friction identified")
    return rows, frows, fails


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="folder to keep the campaign and fit in")
    ap.add_argument("--config", default=str(ROOT / "params.yaml"))
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    tmp = None if args.out else tempfile.TemporaryDirectory(prefix="eer-known-rig-")
    work = Path(args.out or tmp.name)
    eer = [sys.executable, "-m", "pipeline"]
    q = ["--quiet"] if args.quiet else []

    t0 = time.perf_counter()
    truth = generate(ROOT / "raw_data", work / "raw", args.quiet)
    t_gen = time.perf_counter() - t0
    subprocess.run([*eer, "ingest", str(work / "raw"), "--out", str(work / "runs"), *q],
                   check=True, cwd=ROOT)
    t1 = time.perf_counter()
    fit = subprocess.run([*eer, "fit", "--runs", str(work / "runs"), "--config", args.config,
                          "--out", str(work / "fit" / "params.json"), *q], cwd=ROOT)
    t_fit = time.perf_counter() - t1
    if fit.returncode != 0:  # a fit stopped at its evaluation limit is written, status 0
        print(f"known rig: eer fit failed (exit {fit.returncode})")
        return 1
    doc = json.loads((work / "fit" / "params.json").read_text())
    rows, frows, fails = claims(doc, truth)

    print(f"\nknown rig: campaign generated in {t_gen:.1f} s, eer fit {t_fit:.1f} s "
          f"(status {doc['fit']['status']}, chi-square {doc['fit']['chisqr']:.6g})")
    print(f"{'parameter':<10}{'truth':>12}{'fitted':>12}{'ci95 lo':>12}{'ci95 hi':>12}"
          f"{'identified':>12}  claim")
    for name, tv, v, lo, hi, ident, verdict in rows:
        print(f"{name:<10}{tv:>12.4g}{v:>12.4g}{lo:>12.4g}{hi:>12.4g}{ident!s:>12}  {verdict}")
    print(f"\n{'v [m/s]':<10}{'truth [N]':>12}{'fitted [N]':>12}{'band lo':>12}{'band hi':>12}"
          "  claim")
    for v, ft, f, lo, hi, verdict in frows:
        print(f"{v:<10}{ft:>12.1f}{f:>12.1f}{lo:>12.1f}{hi:>12.1f}  {verdict}")
    gains = ((doc["fit"].get("trust") or {}).get("end_stop_gains") or {}).get("gains") or {}
    for name, g in gains.items():
        z = (g["measured"] - truth[name]) / g["se_measured"]
        print(f"end stops {name}: {100 * g['measured']:.3f} +- {100 * g['se_measured']:.3f} % "
              f"against the generator's {100 * truth[name]:.3f} % (z = {z:+.1f})")
    n_cov = sum(r[-1] == "covered" for r in rows)
    n_flag = sum(r[-1] == "flagged" for r in rows)
    print(f"\n{n_cov} of {len(rows)} intervals cover the generator's value, {n_flag} more are "
          f"flagged; friction: {sum(r[-1] == 'covered' for r in frows)} of {len(frows)} "
          f"speeds covered")
    for f in fails:
        print(f"CLAIM FAILS: {f}")
    if tmp is not None:
        tmp.cleanup()
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
