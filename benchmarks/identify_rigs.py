"""The direct identification (``eer identify``) on ten simulated rigs whose truth is known.

Each rig draws another truth around ``tests/structural_rig.py``'s generator (its
Gaussian Stribeck law, delta 2, against the identification's delta 1): friction f_s,
f_c, beta, mu; the wall heat transfer h_a, h_b, h_t; the piston mass m_p and the load;
pressure sensors with gain errors within +-1 %, zero offsets within +-5 kPa and a lag
of 0-2 ms (:func:`structural_rig.sensed_with`), and the bench's noise. Six rigs have the
sample campaign's cylinder (63/20/200 mm), two a 50/16/150 mm and two an 80/25/250 mm
one (flow areas and dead volumes scaled with the bore's area). Every run is the bench's
controller program (PREDICT, the bench's stop rules, end detection from the declared
stroke) at a drawn supply pressure (5-7 bar), critical pressure (0.5-1.5 bar) and tank
(2-5 L), simulated at rtol 1e-7. Then
``pipeline.identify.run_identify.identify_campaign(runs, ParameterSet.named())``.

Printed, per rig, every measured quantity against its truth (error, error / stderr,
whether value +- 1.96 stderr covers the truth, the interval's width), the friction law's
95 % band (``friction_law.law_band``) at 0.05, 0.1, 0.2, 0.4 m/s against the truth's own
law; then how many of the rigs cover the truth per quantity, and the must-holds:
friction within 3 N of the truth with a band that covers it and is at most 10 N wide,
g_pa and g_pb within 0.15 percentage points, h_t within 10 % and inside its interval.
The ratio line compares the identification's CPU time with the simulation of the same
rig's runs, both in this process. The results go to
``benchmarks/results/identify-rigs.md`` (with the date and commit).

The friction law's f_s is not compared: with the generator's other Stribeck exponent it
is another number (the map starts at 0.02 m/s, where the drop's tail is all it sees).
The pressure sensors' lag is a continuous first-order lag (``sensed_with``'s
``continuous``), so its truth is its time constant.

Run: ``nice -n 10 .venv/bin/python benchmarks/identify_rigs.py [--rigs N] [--no-write]``
(simulated rigs are cached in ``$TMPDIR/eer-identify-rigs``).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

# first: pipeline pins numpy's and OpenBLAS's floating-point paths (pipeline.fp_env)
import pipeline  # noqa: F401

# isort: split
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

SEED = 20261225
N_RIGS = 10
RUNS_PER_RIG = 6
SPEEDS = (0.05, 0.1, 0.2, 0.4)  # [m/s]
Z95 = 1.959963984540054
SOLVER = {"rtol": 1e-7}
#: cylinders (bore, rod, stroke) [mm] by rig: six of the sample campaign's, two smaller,
#: two larger
GEOMETRY = [(63.0, 20.0, 200.0)] * 6 + [(50.0, 16.0, 150.0)] * 2 + [(80.0, 25.0, 250.0)] * 2
#: parameters that scale with the bore's area on another cylinder
SCALED = ("A_reg", "A_sa", "A_sb", "A_ae", "A_ea", "A_et", "A_eo", "A_bo", "V0_a", "V0_b")
#: must-hold limits: friction [N], band width [N], gains [-], h_t [relative]
FRICTION_TOL_N, BAND_MAX_N, GAIN_TOL, H_T_REL = 3.0, 10.0, 1.5e-3, 0.10
#: quantities compared with the truth, in table order
COMPARED = ("g_pa", "g_pb", "stop_offset_n", "m_p", "load_mass_kg", "lag_s", "h_t", "f_c",
            "beta", "mu")
CACHE = Path(tempfile.gettempdir()) / "eer-identify-rigs"


def draw_rig(rng: np.random.Generator, k: int) -> dict:
    """Rig ``k``'s truth, sensors, cylinder and runs [SI; bench units for the runs]."""
    from structural_rig import TRUTH

    from pipeline.model import ParameterSet

    bore, rod, stroke = GEOMETRY[k]
    f_c = rng.uniform(50.0, 100.0)
    law = {"f_c": f_c, "f_s": f_c * rng.uniform(1.3, 2.2), "beta": rng.uniform(20.0, 100.0),
           "mu": rng.uniform(5.0, 60.0)}
    named = ParameterSet.named().values()
    scale = (bore / 63.0) ** 2
    values = {**{n: float(named[n]) for n in SCALED}, **TRUTH, **law,
              "h_a": rng.uniform(15.0, 60.0), "h_b": rng.uniform(15.0, 60.0),
              "h_t": math.exp(rng.uniform(math.log(8.0), math.log(60.0))),
              "m_p": rng.uniform(0.8, 2.5)}
    for n in SCALED:
        values[n] = values[n] * scale
    cols = ("p_a", "p_b", "p_t")
    sensors = {"gain": {c: rng.uniform(-0.01, 0.01) for c in cols},
               "offset": {c: rng.uniform(-5e3, 5e3) for c in cols},
               "lag_s": rng.uniform(0.0, 2e-3)}
    load = rng.uniform(20.0, 40.0)
    p_amb, t_amb = rng.uniform(99e3, 103e3), rng.uniform(288.0, 298.0)
    runs = [{"supply_pressure_bar": round(rng.uniform(5.0, 7.0), 1),
             "critical_pressure_bar": round(rng.uniform(0.5, 1.5), 1),
             "tank_volume_l": round(rng.uniform(2.0, 5.0), 1)} for _ in range(RUNS_PER_RIG)]
    return {"k": k, "geometry": {"bore_mm": bore, "rod_mm": rod, "stroke_mm": stroke},
            "values": {n: float(v) for n, v in values.items()}, "sensors": sensors,
            "load_mass_kg": load, "ambient_pressure_pa": p_amb, "ambient_temperature_k": t_amb,
            "runs": runs}


def _meta(rig: dict, j: int):
    from pipeline.ingest.meta import RunMeta

    r = rig["runs"][j]
    run_id = (f"rig{rig['k']}_{j}_ps{r['supply_pressure_bar']}_pb{r['critical_pressure_bar']}"
              f"_vt{r['tank_volume_l']}")
    return RunMeta(run_id=run_id, **r, load_mass_kg=rig["load_mass_kg"],
                   ambient_pressure_pa=rig["ambient_pressure_pa"],
                   ambient_temperature_k=rig["ambient_temperature_k"], recovery=True,
                   date="2026-12-25", rig=f"simulated rig {rig['k']}",
                   notes="SIMULATION: benchmarks/identify_rigs.py", **rig["geometry"])


def simulate_rig(rig: dict) -> list:
    """The rig's runs through its sensors: a list of runs (``meta``, ``data``)."""
    from structural_rig import sensed_with

    from pipeline.model import OperatingPoint, ParameterSet, simulate

    truth = ParameterSet.named().with_values(rig["values"])
    rng = np.random.default_rng([SEED, rig["k"]])
    s = rig["sensors"]
    runs = []
    for j in range(len(rig["runs"])):
        meta = _meta(rig, j)
        sim = simulate(OperatingPoint.from_meta(meta), truth, solver=SOLVER)
        sensed_with(sim, float(meta.ambient_pressure_pa), rng, s["gain"], s["offset"],
                    s["lag_s"])
        runs.append(SimpleNamespace(meta=meta, data=sim))
    return runs


def _cache_key(rig: dict) -> str:
    src = b"".join((ROOT / p).read_bytes() for p in ("tests/structural_rig.py",
                                                     "pipeline/model/solver.py",
                                                     "pipeline/model/controller_kernel.py"))
    blob = json.dumps([rig, SOLVER], sort_keys=True).encode() + src
    return hashlib.sha256(blob).hexdigest()[:16]


def cached_runs(rig: dict) -> tuple[list, float | None]:
    """The rig's runs from the cache, or simulated and cached; and the simulation's time
    [s] (None from the cache)."""
    path = CACHE / f"rig{rig['k']}-{_cache_key(rig)}.pkl"
    if path.exists():
        return pickle.loads(path.read_bytes()), None
    t0 = time.process_time()
    runs = simulate_rig(rig)
    dt = time.process_time() - t0
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps(runs))
    tmp.replace(path)
    return runs, dt


def truths(rig: dict) -> dict:
    """The truth of every compared quantity [SI]."""
    from pipeline.identify.end_stops import Geometry, offset_force_n

    g, o = rig["sensors"]["gain"], rig["sensors"]["offset"]
    geo = Geometry.of(_meta(rig, 0))
    v = rig["values"]
    return {"g_pa": g["p_a"], "g_pb": g["p_b"],
            "stop_offset_n": offset_force_n(geo, g["p_a"], g["p_b"], o["p_a"], o["p_b"]),
            "m_p": v["m_p"], "load_mass_kg": rig["load_mass_kg"],
            "lag_s": rig["sensors"]["lag_s"], "h_t": v["h_t"], "f_c": v["f_c"],
            "beta": v["beta"], "mu": v["mu"]}


def compare(doc: dict, rig: dict) -> tuple[list[dict], list[dict]]:
    """Rows of the quantities and of the friction band against the truth."""
    from pipeline.identify.friction_law import LAW_PARAMETERS, law_band, magnitude
    from pipeline.model import ParameterSet

    q, rows = doc["quantities"], []
    for name, true in truths(rig).items():
        if name not in q:
            rows.append({"name": name, "truth": true, "missing": doc["not_measured"].get(name)})
            continue
        val, se = q[name]["value"], q[name]["stderr"]
        err = val - true
        rows.append({"name": name, "truth": true, "value": val, "stderr": se, "err": err,
                     "z": err / se if se > 0 else math.inf, "covered": abs(err) <= Z95 * se,
                     "width": 2 * Z95 * se})
    tv = ParameterSet.named().with_values(rig["values"]).values()
    true_f = magnitude(np.array(SPEEDS), np.array([tv[n] for n in LAW_PARAMETERS]),
                       {"delta": tv["delta"], "u_e": tv["u_e"]})
    law = doc["friction"]["law"]
    band = []
    for row, f in zip(law_band(SPEEDS, law, doc["model"]["law_fixed"]), true_f, strict=True):
        err = row["force_n"] - f
        band.append({**row, "truth": float(f), "err": err,
                     "covered": row["lo_n"] <= f <= row["hi_n"],
                     "width": row["hi_n"] - row["lo_n"]})
    return rows, band


def _fmt(x: float) -> str:
    return f"{x:.4g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"


def rig_table(rig: dict, rows: list[dict], band: list[dict], t_id: float) -> list[str]:
    """Markdown lines of one rig."""
    g, s = rig["geometry"], rig["sensors"]
    runs = ", ".join(f"{r['supply_pressure_bar']}/{r['critical_pressure_bar']}/"
                     f"{r['tank_volume_l']}" for r in rig["runs"])
    out = [f"### Rig {rig['k']}: {g['bore_mm']:g}/{g['rod_mm']:g}/{g['stroke_mm']:g} mm, "
           f"lag {s['lag_s'] * 1e3:.2f} ms, load {rig['load_mass_kg']:.1f} kg",
           "", f"Runs (p_s bar / p_b bar / V_t L): {runs}. Identified in {t_id:.1f} s CPU.", "",
           "| quantity | truth | identified | stderr | error | error/stderr | covered | "
           "95 % width |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "value" not in r:
            out.append(f"| {r['name']} | {_fmt(r['truth'])} | not measured: {r['missing']} "
                       "| | | | | |")
            continue
        out.append(f"| {r['name']} | {_fmt(r['truth'])} | {_fmt(r['value'])} | "
                   f"{_fmt(r['stderr'])} | {_fmt(r['err'])} | {r['z']:+.2f} | "
                   f"{'yes' if r['covered'] else '**no**'} | {_fmt(r['width'])} |")
    out += ["", "| v [m/s] | truth [N] | law [N] | 95 % band [N] | error [N] | covered | "
            "width [N] |", "|---|---|---|---|---|---|---|"]
    for b in band:
        out.append(f"| {b['v_m_s']:g} | {b['truth']:.1f} | {b['force_n']:.1f} | "
                   f"[{b['lo_n']:.1f}, {b['hi_n']:.1f}] | {b['err']:+.2f} | "
                   f"{'yes' if b['covered'] else '**no**'} | {b['width']:.1f} |")
    return [*out, ""]


def summary(results: list[tuple[dict, list[dict], list[dict]]]) -> list[str]:
    """Markdown lines of the coverage counts and the must-holds over every rig."""
    n = len(results)
    out = [f"### Coverage over {n} rigs (value +- 1.96 stderr contains the truth)", "",
           "| quantity | covered | median abs(error/stderr) | largest abs(error/stderr) |",
           "|---|---|---|---|"]
    for name in COMPARED:
        got = [r for _rig, rows, _b in results for r in rows if r["name"] == name and "value" in r]
        z = np.abs([r["z"] for r in got]) if got else np.array([np.nan])
        out.append(f"| {name} | {sum(r['covered'] for r in got)}/{n} | {np.median(z):.2f} | "
                   f"{np.max(z):.2f} |")
    for v in SPEEDS:
        got = [b for _rig, _rows, band in results for b in band if b["v_m_s"] == v]
        sd = [abs(b["err"]) / (b["width"] / (2 * Z95)) for b in got]
        out.append(f"| friction at {v:g} m/s | {sum(b['covered'] for b in got)}/{n} | "
                   f"{np.median(sd):.2f} | {np.max(sd):.2f} |")
    out += ["", "### Must-holds", "", "| must-hold | rigs that meet it | worst |", "|---|---|---|"]
    fr = [(rig["k"], b) for rig, _rows, band in results for b in band]
    checks = [
        ("friction within 3 N at every speed", lambda b: abs(b["err"]) <= FRICTION_TOL_N, "err",
         "N"),
        ("friction band covers the truth at every speed", lambda b: b["covered"], None, ""),
        ("friction band at most 10 N wide at every speed", lambda b: b["width"] <= BAND_MAX_N,
         "width", "N"),
    ]
    for label, ok, key, unit in checks:
        good = sum(all(ok(b) for k, b in fr if k == rig["k"]) for rig, _r, _b in results)
        worst = f"{max(abs(b[key]) for _k, b in fr):.2f} {unit}" if key else \
            f"{sum(not ok(b) for _k, b in fr)} of {len(fr)} rows missed"
        out.append(f"| {label} | {good}/{n} | {worst} |")
    for name, label in (("g_pa", "g_pa within 0.15 percentage points"),
                        ("g_pb", "g_pb within 0.15 percentage points")):
        errs = [abs(r["err"]) for _rig, rows, _b in results for r in rows
                if r["name"] == name and "value" in r]
        out.append(f"| {label} | {sum(e <= GAIN_TOL for e in errs)}/{n} | "
                   f"{max(errs) * 100:.3f} pp |")
    ht = [r for _rig, rows, _b in results for r in rows if r["name"] == "h_t" and "value" in r]
    rel = [abs(r["err"]) / r["truth"] for r in ht]
    out.append(f"| h_t within 10 % | {sum(e <= H_T_REL for e in rel)}/{n} | "
               f"{max(rel) * 100:.1f} % |")
    out.append(f"| h_t inside its interval | {sum(r['covered'] for r in ht)}/{n} | "
               f"{max(abs(r['z']) for r in ht):.2f} stderr |")
    return [*out, ""]


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=N_RIGS, help="how many of the rigs to run")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    from pipeline.identify.run_identify import identify_campaign
    from pipeline.model import ParameterSet

    rng = np.random.default_rng(SEED)
    rigs = [draw_rig(rng, k) for k in range(N_RIGS)][: args.rigs]
    base = ParameterSet.named()
    results, lines, t_sim0, t_id0 = [], [], None, None
    for rig in rigs:
        runs, t_sim = cached_runs(rig)
        t0 = time.process_time()
        doc = identify_campaign(runs, base)
        t_id = time.process_time() - t0
        if rig["k"] == 0:
            t_id0 = t_id
            t_sim0 = t_sim
        rows, band = compare(doc, rig)
        results.append((rig, rows, band))
        part = rig_table(rig, rows, band, t_id)
        if doc.get("excluded_runs"):
            part.insert(-1, f"Excluded runs: {doc['excluded_runs']}")
        lines += part
        print("\n".join(part), flush=True)
    if t_sim0 is None:  # rig 0 came from the cache: the baseline is simulated anyway
        t0 = time.process_time()
        simulate_rig(rigs[0])
        t_sim0 = time.process_time() - t0
    tail = summary(results)
    ratio = (f"identify_rigs: rig 0 ({len(rigs[0]['runs'])} runs) identified in {t_id0:.2f} s CPU,"
             f" simulated (PREDICT, rtol 1e-7, in this process) in {t_sim0:.2f} s CPU; "
             f"ratio identify / simulate = {t_id0 / t_sim0:.2f}")
    print("\n".join(tail) + "\n" + ratio)
    if not args.no_write:
        from pipeline.atomic import write_text

        head = [f"# The direct identification on {len(rigs)} simulated rigs",
                "", f"Measured {datetime.date.today().isoformat()}, commit {_commit()}, by "
                "`benchmarks/identify_rigs.py` (its docstring says how the rigs are drawn; "
                f"seed {SEED}).", "", ratio, ""]
        write_text(ROOT / "benchmarks" / "results" / "identify-rigs.md",
                   "\n".join(head + tail + ["## Per rig", ""] + lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
