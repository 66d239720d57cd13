"""``eer next`` checked against the loop it promises, on a rig whose truth is known.

    PYTHONPATH=. .venv/bin/python benchmarks/next.py [--points 8] [--count 3]
        [--config params.yaml] [--quick] [--seed 1] [--workers 2] [--out DIR]
    PYTHONPATH=. .venv/bin/python benchmarks/next.py --time PARAMS --runs DIR

The loop (every step through the public commands ``eer ingest``, ``eer fit`` and
``eer next``, so that it keeps working while the fit changes):

1. a campaign of ``--points`` operating points spread over the sample campaign's 36
   (by p_s, p_b, V_t), made by the structurally different generator
   (``tests/structural_rig.py``, as ``benchmarks/known_rig.py``: another friction law,
   unequal valve delays, sensor offsets and lag, the bench's noise), ingested and
   fitted (``--holdout none``);
2. ``eer next`` on that fit (default space, ``--count`` runs; its targets, or, when the
   fit flags none, the three free parameters with the largest relative standard
   error);
3. the chosen runs made by the generator, added, and the campaign refitted;
4. the same number of runs drawn at random (seeded, ``--seed``) from the same
   candidates, added to the first campaign instead, and refitted.

Printed and written to ``benchmarks/results/next.md`` (with the date and commit):
per target the 95 % width before, predicted, reached with the chosen runs and with
the random ones, whether the refit identifies it and covers the truth; and the issue's
must-holds. ``--quick`` fits with fewer starts and evaluations and without the subset
refits (``QUICK``): minutes instead of tens of minutes, a rougher fit.

``--time PARAMS --runs DIR`` only times ``eer next`` (default space, 3 runs) on a fit,
wall and CPU (parent and workers), and the wall time on 2 free cores (CPU / 2).
``--scale PARAMS --runs DIR`` compares a predicted run's information with the
campaign's per run (:func:`scale_check`).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# first: pipeline pins numpy's and OpenBLAS's floating-point paths (pipeline.fp_env)
import pipeline  # noqa: F401

# isort: split
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
RESULTS = ROOT / "benchmarks" / "results" / "next.md"
#: fit: overrides of --quick (merged over --config's fit: section)
QUICK = {
    "multistart": {"n_starts": 4, "n_local": 1, "local_max_nfev": 4, "chains": 1},
    "local": {"subset_runs": 0, "max_nfev": 10},
    "uncertainty": {"bootstrap": 50, "boundary_noise": 0},
    "consistency": {"enabled": False},
    "profile": {"runs": 3},
    "supply_stage": {"enabled": False},
}
FACTOR_KEYS = ("supply_pressure_bar", "critical_pressure_bar", "tank_volume_l", "load_mass_kg")


def _cpu() -> float:
    """CPU time of this process and its finished children [s]."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def eer(*args: str, quiet: bool = True) -> None:
    """Run ``eer`` in a child process; raise on a non-zero exit."""
    cmd = [sys.executable, "-m", "pipeline", *args, *(["--quiet"] if quiet else [])]
    subprocess.run(cmd, check=True, cwd=ROOT)


def spread(metas, k: int):
    """``k`` metadata records spread over (p_s, p_b, V_t), every n-th in sorted order."""
    order = sorted(metas, key=lambda m: (m.supply_pressure_bar, m.critical_pressure_bar,
                                         m.tank_volume_l))
    picks = np.linspace(0, len(order) - 1, k).round().astype(int)
    return [order[i] for i in sorted(set(picks))]


def generate(metas, out: Path, rng, note: str) -> None:
    """The generator's run at each metadata record, as a bench MCAP file in ``out``."""
    from known_rig import write_generated

    out.mkdir(parents=True, exist_ok=True)
    for meta in metas:
        write_generated(meta, out / f"{meta.run_id}.mcap", rng, note)


def fit(raw: Path, work: Path, config: str, workers: int) -> dict:
    """``eer ingest`` and ``eer fit`` of the MCAP files in ``raw``; the params.json (an
    earlier one in ``work`` is taken as it is: a benchmark stopped half-way goes on)."""
    if (work / "params.json").exists():
        return json.loads((work / "params.json").read_text())
    eer("ingest", str(raw), "--out", str(work / "runs"), "--workers", str(workers))
    eer("fit", "--runs", str(work / "runs"), "--config", config, "--holdout", "none",
        "--workers", str(workers), "--out", str(work / "params.json"))
    return json.loads((work / "params.json").read_text())


def point_metas(points, base: dict, prefix: str):
    """RunMeta of operating points (``FACTOR_KEYS`` dicts), named ``<prefix><k>_...``."""
    from dataclasses import replace

    from pipeline.design.evaluate import point_id, point_meta

    return [replace(point_meta(p, base, f"{prefix}{k}_{point_id(p)}"),
                    date="2026-12-25T12:00:00") for k, p in enumerate(points, 1)]


def width(doc: dict, name: str) -> float:
    lo, hi = doc["parameters"][name]["ci95"]
    return float(hi - lo)


def compare(before: dict, nxt: dict, chosen: dict, rand: dict, truth: dict) -> tuple[list, dict]:
    """Rows per target and the must-holds."""
    rows = []
    for t, v in nxt["targets"].items():
        pred = v["ci95_after"][1] - v["ci95_after"][0]
        lo, hi = chosen["parameters"][t]["ci95"]
        rows.append({
            "target": t, "truth": truth.get(t), "now": width(before, t), "predicted": pred,
            "reached": width(chosen, t), "random": width(rand, t),
            "identified": bool(chosen["parameters"][t].get("identified")),
            "covers": t in truth and lo <= truth[t] <= hi,
        })
    n = len(rows)
    holds = {
        "every target's interval shrinks": all(r["reached"] < r["now"] for r in rows),
        "at least half identified and covering the truth":
            sum(r["identified"] and r["covers"] for r in rows) >= n / 2,
        "two thirds within a factor 2 of the prediction":
            sum(0.5 <= r["reached"] / r["predicted"] <= 2.0 for r in rows if r["predicted"] > 0)
            >= 2 * n / 3,
        "random runs shrink less (sum of log width ratios)":
            sum(np.log(r["random"] / r["now"]) for r in rows)
            > sum(np.log(r["reached"] / r["now"]) for r in rows),
    }
    return rows, holds


def write_section(title: str, body: str) -> None:
    """Put ``## title`` with ``body`` into benchmarks/results/next.md, replacing the
    section of that title (the loop and the timing are measured apart)."""
    head = "# `eer next`: measurements (benchmarks/next.py)\n"
    text = RESULTS.read_text("utf-8") if RESULTS.exists() else head
    parts = text.split("\n## ")
    kept = [p for p in parts[1:] if not p.startswith(title + "\n")]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n## ".join([parts[0].rstrip("\n") + "\n", *kept,
                                      f"{title}\n\n{body.strip()}\n"]), encoding="utf-8")


def report(rows, holds, info: dict) -> str:
    """The loop's section of benchmarks/results/next.md."""
    lines = [
        f"{info['date']}, commit {info['commit']}; {info['setup']}", "",
        "| target | truth | width now | predicted | reached (chosen) | reached (random) "
        "| identified | covers truth |", "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        truth = "" if r["truth"] is None else f"{r['truth']:.4g}"
        lines.append(f"| {r['target']} | {truth} | {r['now']:.4g} | {r['predicted']:.4g} | "
                     f"{r['reached']:.4g} | {r['random']:.4g} | {r['identified']} | "
                     f"{r['covers']} |")
    lines += ["", "| must hold | holds |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in holds.items()]
    lines += ["", info["notes"], ""]
    return "\n".join(lines)


def time_next(params: str, runs: str, workers: int, out: str | None) -> int:
    """Time ``eer next`` (default space, 3 runs) in this process's child; keep its files
    in ``out`` when given."""
    with tempfile.TemporaryDirectory(prefix="eer-next-time-") as tmp:
        folder = out or tmp
        t0, c0 = time.perf_counter(), _cpu()
        eer("next", "--params", params, "--runs", runs, "--out", folder, "--workers",
            str(workers))
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        doc = json.loads((Path(folder) / "next.json").read_text())
    line = (f"eer next: {doc['n_candidates']} candidates, {wall:.1f} s wall, {cpu:.1f} s CPU "
            f"(parent and workers); on 2 free cores about {cpu / 2:.1f} s (target 180 s); "
            "chosen " + ", ".join(c["point_id"] for c in doc["chosen"]))
    print(line)
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    write_section(f"Time of `eer next` (--time at {_commit()})",
                  f"{datetime.date.today().isoformat()}, commit {_commit()}; {params}, "
                  f"--workers {workers}, load average {load} (2 cores):\n\n{line}")
    return 0


def scale_check(params: str, runs: str, points: int = 5) -> int:
    """A predicted run's information against the campaign's per run: for ``points`` of the
    fit's operating points (spread), the diagonal of the mean predicted information
    (before the inflation to the reported scale) over the diagonal of the fit's
    ``acf-ess`` information (the inverse of ``corr * outer(stderr_ess, stderr_ess)``) per
    fit run. About 1 where the two mean the same."""
    from pipeline.design.campaign import fit_campaign
    from pipeline.design.next_info import candidate_information
    from pipeline.design.next_plan import next_problem
    from pipeline.fit_record import read_fit_record
    from pipeline.information import safe_inv

    rec = read_fit_record(params)
    pr = next_problem(rec)
    camp = fit_campaign(rec, runs, params)
    corr = np.array(rec.doc["correlation"]["matrix"])
    per_run = np.diag(safe_inv(corr * np.outer(pr.stderr_ess, pr.stderr_ess))) / len(camp.metas)
    infos = []
    for m in spread(list(camp.metas), points):
        p = {f: float(getattr(m, f)) for f in FACTOR_KEYS}
        r = candidate_information((p, camp.base(), params, tuple(pr.names), pr.values,
                                   pr.steps, pr.upper, pr.model, None, {}))
        infos.append(r["info"])
    ratio = np.diag(np.mean(infos, axis=0)) / per_run
    body = (f"{datetime.date.today().isoformat()}, commit {_commit()}; {params}, "
            f"{len(infos)} of its {len(camp.metas)} fit runs' operating points predicted:\n\n"
            "| parameter | predicted / campaign per run |\n|---|---|\n"
            + "".join(f"| {n} | {q:.3g} |\n" for n, q in zip(pr.names, ratio, strict=True))
            + f"\nmedian {np.median(ratio):.3g}\n")
    print(body)
    write_section("A predicted run's information against the campaign's (--scale)", body)
    return 0


def _commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                         capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--count", type=int, default=3)
    ap.add_argument("--config", default=str(ROOT / "params.yaml"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--time", default=None, metavar="PARAMS")
    ap.add_argument("--scale", default=None, metavar="PARAMS")
    ap.add_argument("--runs", default=str(ROOT / "data" / "runs"))
    a = ap.parse_args(argv)
    if a.time:
        return time_next(a.time, a.runs, a.workers, a.out)
    if a.scale:
        return scale_check(a.scale, a.runs)
    from known_rig import truth_values

    from pipeline.design.campaign import fit_campaign
    from pipeline.design.evaluate import point_id
    from pipeline.ingest import read_run

    commit = _commit()  # the code that runs (a resumed benchmark: the code of the resumption)
    tmp = None if a.out else tempfile.TemporaryDirectory(prefix="eer-next-bench-")
    work = Path(a.out or tmp.name)
    config = _config(a, work)
    rng = np.random.default_rng(20261225)  # the first campaign's sensor noise
    t0 = time.perf_counter()
    metas = spread([read_run(p).meta for p in sorted((ROOT / "raw_data").glob("*.mcap"))],
                   a.points)
    if not (work / "fit0" / "params.json").exists():
        generate(metas, work / "raw0", rng, "benchmarks/next.py: first campaign")
    before = fit(work / "raw0", work / "fit0", config, a.workers)
    targets = _targets(before)
    nxt_args = ["next", "--params", str(work / "fit0" / "params.json"), "--runs",
                str(work / "fit0" / "runs"), "--out", str(work / "next"), "--count",
                str(a.count), "--workers", str(a.workers)]
    if not (work / "next" / "next.json").exists():
        eer(*nxt_args, *(["--target", ",".join(targets)] if targets else []))
    nxt = json.loads((work / "next" / "next.json").read_text())
    base = fit_campaign(before, work / "fit0" / "runs").base()
    import pandas as pd

    cands = pd.read_csv(work / "next" / "next.csv")
    cands = cands[cands["status"] == "ok"]
    pick = np.random.default_rng(a.seed).choice(len(cands), a.count, replace=False)
    drawn = [dict(zip(FACTOR_KEYS, (float(cands.iloc[i][f]) for f in FACTOR_KEYS),
                      strict=True)) for i in sorted(pick)]
    results = {}
    for label, points in (("chosen", nxt["points"]), ("random", drawn)):
        raw = work / f"raw_{label}"
        raw.mkdir(parents=True, exist_ok=True)
        for f in (work / "raw0").glob("*.mcap"):
            shutil.copy(f, raw / f.name)
        generate(point_metas(points, base, label), raw, np.random.default_rng(len(label)),
                 f"benchmarks/next.py: {label}")
        results[label] = fit(raw, work / f"fit_{label}", config, a.workers)
    rows, holds = compare(before, nxt, results["chosen"], results["random"], truth_values())
    info = {
        "date": datetime.date.today().isoformat(), "commit": commit,
        "setup": (f"{len(metas)} generated runs, then {a.count} chosen by `eer next` "
                  f"({', '.join(c['point_id'] for c in nxt['chosen'])}) or drawn at random "
                  f"(seed {a.seed}: {', '.join(point_id(d) for d in drawn)}); fits "
                  f"{'--quick (QUICK)' if a.quick else 'with ' + Path(a.config).name}; "
                  f"{time.perf_counter() - t0:.0f} s in all"),
        "notes": ("Targets: " + ("eer next's defaults" if not targets else
                  "the fit flagged none; the three largest relative standard errors: "
                  + ", ".join(targets)) + "."),
    }
    stored = work / "benchmark.json"  # a resumed benchmark reports the first run's setup
    if stored.exists():
        info = {**info, **json.loads(stored.read_text())}
    else:
        stored.write_text(json.dumps(info))
    text = report(rows, holds, info)
    print(text)
    fits = "--quick" if a.quick else "fit settings of " + Path(a.config).name
    write_section(f"The loop on the structural rig ({fits}, {len(metas)} runs)", text)
    if tmp is not None:
        tmp.cleanup()
    return 0


def _config(a, work: Path) -> str:
    """``--config``, or with ``--quick`` a copy with :data:`QUICK` merged into fit:."""
    if not a.quick:
        return a.config
    import yaml

    from pipeline.config import deep_merge

    doc = yaml.safe_load(Path(a.config).read_text()) or {}
    doc["fit"] = deep_merge(doc.get("fit") or {}, QUICK)
    work.mkdir(parents=True, exist_ok=True)
    path = work / "params.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return str(path)


def _targets(doc: dict) -> list[str]:
    """[] when the fit flags a target for ``eer next``'s defaults, else the three free rig
    parameters with the largest relative standard error."""
    from pipeline.design.next_plan import next_problem
    from pipeline.errors import ParameterError
    from pipeline.fit_record import fit_record

    try:
        next_problem(fit_record(doc))
        return []
    except ParameterError:
        names = doc["correlation"]["names"]
        rel = {n: doc["parameters"][n]["stderr"] / abs(doc["parameters"][n]["value"] or 1.0)
               for n in names if doc["parameters"][n].get("stderr")}
        return sorted(rel, key=rel.get, reverse=True)[:3]


if __name__ == "__main__":
    sys.exit(main())
