"""Bit-level fingerprint of the pipeline's outputs at a fixed parameter set.

A refactoring that does not change the physics must leave these numbers identical to
the bit on the same machine. Run it before and after and compare:

* the chi-square of all 36 sample-campaign runs at the committed parameter set
  ``tests/data/sample_fit.json``, with the fit configuration of ``params.yaml``
  (sensor-accuracy scales, replay mode), printed with 17 significant digits;
* SHA-256 of ``runs.csv``, the energy tables, ``metrics.csv`` of ``eer validate`` at
  that set, and ``reports/index.html`` and ``reports/report.pdf`` of ``eer report``.

Run: ``.venv/bin/python benchmarks/fingerprint.py [--keep DIR]``. It takes about two
minutes on 2 cores (ingest, energy, validate of 36 runs in two modes, report).
Checksums are machine-specific (floating point differs between CPUs): compare runs of
this script on one machine only.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "tests" / "data" / "sample_fit.json"


def _eer(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "pipeline", *args, "--quiet"], check=True, cwd=ROOT)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def chi_square(runs_dir: Path) -> tuple[float, int]:
    """Chi-square and residual count of every run at ``PARAMS`` [-]."""
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.evaluators import Evaluator
    from pipeline.calibrate.problem import Residuals, prepare_run
    from pipeline.ingest.reader import load_runs
    from pipeline.model import ParameterSet

    cfg = load_fit_config(ROOT / "params.yaml", {"workers": 2})
    base = ParameterSet.from_file_or_name(str(PARAMS))
    vals = dict(base.values())
    v = np.array([vals[p.name] for p in cfg.free])
    sig = tuple(s.name for s in cfg.signals)
    items = [
        prepare_run(r, sig, cfg.decimate, supply=cfg.supply == "measured")
        for r in load_runs(runs_dir)
    ]
    with Evaluator(items, base, cfg.names, cfg.solver, 2) as ev:
        sims = ev.simulate([v])[0]
    res = Residuals(items, sig, [s.sigma for s in cfg.signals], [s.weight for s in cfg.signals])
    r = res.vector(sims)
    return float(r @ r), int(r.size)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", default=None, help="folder to keep the outputs in")
    args = ap.parse_args(argv)
    tmp = None
    if args.keep:
        out = Path(args.keep)
        out.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory()
        out = Path(tmp.name)
    t0 = time.perf_counter()
    runs, energy, val, rep = out / "runs", out / "energy", out / "validate", out / "reports"
    _eer("ingest", "raw_data", "--out", str(runs))  # relative: runs.csv must not hold the checkout path
    _eer("energy", "--runs", str(runs), "--out", str(energy))
    _eer(
        "validate", "--runs", str(runs), "--params", str(PARAMS), "--config",
        str(ROOT / "params.yaml"), "--out", str(val / "metrics.csv"),
    )
    _eer(
        "report", "--runs", str(runs), "--energy", str(energy), "--params", str(PARAMS),
        "--metrics", str(val / "metrics.csv"), "--design", str(out / "no-design"),
        "--out", str(rep),
    )
    chi2, n = chi_square(runs)
    print(f"chi-square of 36 runs at {PARAMS.name}: {chi2:.17g} over {n} residuals")
    for name, path in [
        ("runs.csv", runs / "runs.csv"),
        ("energy_runs.csv", energy / "energy_runs.csv"),
        ("energy_cycles.csv", energy / "energy_cycles.csv"),
        ("metrics.csv", val / "metrics.csv"),
        ("index.html", rep / "index.html"),
        ("report.pdf", rep / "report.pdf"),
    ]:
        print(f"sha256 {name:18s} {_sha(path) if path.exists() else 'missing'}")
    print(f"elapsed {time.perf_counter() - t0:.0f} s")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
