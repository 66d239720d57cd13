"""The same optimum on any machine: the default fit, perturbed, against its own intervals.

The full-campaign version of ``tests/test_calibrate_robustness.py``. Runs the
default ``eer fit`` configuration on the sample campaign (default holdout) twice in one
process:

* the baseline: the project's configuration as ``eer fit`` runs it;
* perturbed: another worker count, solver tolerances jittered by a few percent, another
  multistart seed.

Prints each free parameter of both fits, the baseline's ``ci95``, whether the perturbed
value lies inside it (or the baseline says ``identified: false``), the chi-square of
both, and the time of each fit with their ratio. The exit status is 1 when an
identified parameter of the perturbed fit lies outside the baseline's interval.

Run: ``.venv/bin/python benchmarks/fit_robustness.py [--runs DIR] [--workers 2]
[--config params.yaml]`` (about twice the time of ``eer fit``). ``--config`` takes
another ``params.yaml``, e.g. one with the basin check (``fit.local: {max_nfev: 48,
finish_chains: 2}``, about 17 min in all; docs/calibration.md, "The basin check").
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JITTER = (1.04, 0.97)  # rtol, atol factors of the perturbed fit


def _fit(runs, holdout, overrides, config: Path = ROOT / "params.yaml"):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.fitting import fit_campaign
    from pipeline.calibrate.params_file import params_document

    cfg = load_fit_config(config if config.exists() else None, overrides)
    t0 = time.perf_counter()
    # fit.direct and the cylinder's bounds, as eer fit applies them
    from pipeline.calibrate.direct import prepare_config

    cfg, _ = prepare_config(cfg, runs, holdout)
    result = fit_campaign(runs, cfg, holdout=holdout)
    return params_document(result, cfg), time.perf_counter() - t0


def common_cost(doc: dict, ref: dict, weights: dict) -> float:
    """The chi-square of ``doc``'s optimum on ``ref``'s signal scales, signal ``weights``.

    Each fit with ``discrepancy: rms`` scales its signals by its own residuals, so
    their printed chi-squares are not comparable; the per-signal RMS residuals [SI]
    are. Every signal counts ``ndata / n_signals`` residuals (the same runs and
    decimation in both fits).
    """
    fit, rfit = doc["fit"], ref["fit"]
    scales, rms = rfit["signal_scale"], fit["residual_rms"]
    n = rfit["ndata"] / len(scales)
    return float(sum(n * weights.get(s, 1.0) * (rms[s] / scales[s]) ** 2
                     for s in scales if weights.get(s, 1.0) > 0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=None, help="folder of ingested runs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default=str(ROOT / "params.yaml"),
                    help="params.yaml whose fit section both fits use (default: the project's)")
    ap.add_argument("--out", default=None,
                    help="folder to write both fits' params.json to (baseline.json, perturbed.json)")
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
            [sys.executable, "-m", "pipeline", "ingest", str(ROOT / "raw_data"),
             "--out", runs_dir, "--quiet"],
            check=True,
        )
    runs = load_runs(runs_dir)
    holdout = select_holdout([r.meta for r in runs], "default")
    config = Path(args.config)
    base = load_fit_config(config)
    a, t_a = _fit(runs, holdout, {"workers": args.workers}, config)
    b, t_b = _fit(
        runs,
        holdout,
        {
            "workers": max(1, args.workers - 1) if args.workers > 1 else 2,
            "solver": {"rtol": base.solver.rtol * JITTER[0],
                       "atol": base.solver.atol * JITTER[1]},
            "multistart": {"seed": base.multistart.seed + 1},
        },
        config,
    )
    if args.out:
        import json

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for name, doc in (("baseline", a), ("perturbed", b)):
            (out / f"{name}.json").write_text(json.dumps(doc, indent=1, default=str))
    print(f"baseline fit {t_a:.1f} s (chi-square {a['fit']['chisqr']:.6g}); perturbed fit "
          f"{t_b:.1f} s (chi-square {b['fit']['chisqr']:.6g}); time ratio {t_b / t_a:.2f}")
    weights = {sig.name: sig.weight for sig in base.signals}
    ca, cb = common_cost(a, a, weights), common_cost(b, a, weights)
    print(f"both on the baseline's signal scales: chi-square {ca:.6g} (baseline) and "
          f"{cb:.6g} (perturbed), ratio {cb / ca:.3f}")
    print(f"{'parameter':>10s} {'baseline':>12s} {'ci95 lo':>12s} {'ci95 hi':>12s} "
          f"{'perturbed':>12s}  verdict")
    bad = 0
    for name in a["fit"]["free"]:
        pa, pb = a["parameters"][name], b["parameters"][name]
        lo, hi = pa["ci95"]
        inside = lo <= pb["value"] <= hi
        verdict = "inside" if inside else ("outside, not identified" if not pa["identified"]
                                           else "OUTSIDE")
        bad += verdict == "OUTSIDE"
        print(f"{name:>10s} {pa['value']:12.5g} {lo:12.5g} {hi:12.5g} {pb['value']:12.5g}  "
              f"{verdict}")
    print(f"identified parameters outside the baseline's interval: {bad}")
    if tmp is not None:
        tmp.cleanup()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
