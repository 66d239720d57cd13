"""Shared fixtures: the sample campaign in raw_data/, read once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

# before numpy: pin the floating-point paths of numpy and OpenBLAS (pipeline.fp_env),
# as the eer command does, so that the suite runs on the paths of every other machine
from pipeline import fp_env

fp_env.pin()

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw_data"
#: A run used by many tests: 6 bar supply, 1 bar critical pressure, 4 L tank.
REFERENCE_RUN = RAW / "ps6_pb1.0_vt4.mcap"
#: The committed parameter set of the model tests: a fit of the sample campaign.
SAMPLE_FIT = ROOT / "tests" / "data" / "sample_fit.json"
#: Accuracy targets of the kernel against a rtol 1e-10 reference: pressure
#: [kPa] and piston position [mm].
P_KPA = 0.05
X_MM = 0.01
#: Bound on predict mode's three-cycle time error [%] with SAMPLE_FIT, the accuracy
#: ``eer design`` rests on. Measured on 2026-12-25 (b1fe965): at most 0.70 % over the nine
#: held-out runs of the default split (ps5_pb1.0_vt3) and over the fit runs but
#: ps7_pb0.5_vt2 (-12.5 %, the stall docs/calibration.md describes); earlier default
#: fits reached 1.08 % and 1.2 % (docs/calibration.md), so a re-fitted fixture of the
#: same quality passes.
PREDICT_T3_ERR_PCT = 1.5
#: Fit settings for end-to-end tests of the pipeline (one free parameter, coarse
#: decimation, few evaluations): quick and deterministic, not a calibration.
FAST_FIT = {
    "free": {"h_t": {"min": 1.0, "max": 200.0, "log": True}},
    "decimate": 50,
    "fd": {"check": False},
    "multistart": {
        "n_starts": 1,
        "n_local": 1,
        "local_max_nfev": 2,
        "screen_runs": 1,
        "screen_cycles": 1,
    },
    "local": {"max_nfev": 30, "ftol": 1.0e-3, "xtol": 1.0e-3, "gtol": 1.0e-3, "subset_runs": 0},
    # the trust stage's refits (profiles, subset consistency, boundary noise) are the
    # calibration tests' business: off here, where the fit only has to run
    "uncertainty": {"bootstrap": 0, "boundary_noise": 0},
    "profile": {"enabled": False},
    "consistency": {"enabled": False},
    "holdout": "none",
    "workers": 1,
    "supply_stage": {"enabled": False},
}


def one_parameter_fit(max_nfev: int) -> dict:
    """``fit:`` overrides of a one-parameter fit (A_bo) without multi-start or supply
    stage: the smallest real fit, for tests of the fit's machinery, not its result."""
    return {
        "free": {"A_bo": {"min": 1e-6, "max": 3e-4, "log": True}},
        "decimate": 10,
        "multistart": {"n_starts": 0, "n_local": 0, "screen_runs": 2, "screen_cycles": 1},
        "local": {"max_nfev": max_nfev, "accept_nfev_limit": True},
        "uncertainty": {"bootstrap": 0},
        "workers": 1,
        "supply_stage": {"enabled": False},
    }


def two_signal_run(n: int, seed: int):
    """A stand-in run for the chain-selection tests of ``fitting``: ``n`` samples of x
    [m] (noise 1 mm) and p_b [Pa abs] (5 bar, noise 1 kPa). Returns ``(meas, item,
    residuals)``: the (n, 2) measurements, the run's ``RunFitData`` and a factory of
    fresh ``Residuals`` over it (accuracies 5 um and 10 kPa, weights 1)."""
    from types import SimpleNamespace

    import numpy as np

    from pipeline.calibrate.problem import Residuals, RunFitData

    rng = np.random.default_rng(seed)
    meas = np.column_stack([rng.normal(0.0, 1e-3, n), rng.normal(5e5, 1e3, n)])
    item = RunFitData("r", SimpleNamespace(), np.arange(n) * 1e-3, ("x", "p_b"), meas,
                      np.ones(n, bool), None)
    return meas, item, lambda: Residuals([item], ["x", "p_b"], [5e-6, 1e4], [1.0, 1.0])


def replays_of(run_ids, params, cycles: int = 2, **solver) -> list:
    """The model's replay of the first ``cycles`` cycles of sample-campaign runs (their
    logged valve events and time base), for synthetic recovery campaigns: a list of
    ``(meta, simulated run table)``; ``solver`` passes rtol/atol to the model."""
    from pipeline.cycles import find_cycles
    from pipeline.ingest import read_run
    from pipeline.model import OperatingPoint, ValveSchedule, simulate

    out = []
    for run_id in run_ids:
        real = read_run(RAW / f"{run_id}.mcap")
        cyc = find_cycles(real.data)
        data = real.data[real.data["t"] <= float(cyc["t_end"].iloc[cycles - 1])]
        sim = simulate(
            OperatingPoint.from_meta(real.meta),
            params,
            valves=ValveSchedule.from_table(data),
            t=data["t"].to_numpy(),
            solver=solver or None,
        )
        out.append((real.meta, sim))
    return out


def small_campaign(root: Path, run_ids, doc: dict) -> dict:
    """``run_ids`` of the sample campaign through ``eer ingest`` into ``root/runs``, and
    ``doc`` written as ``root/params.json``: ``{"root", "runs", "params"}``."""
    import json

    from pipeline.ingest import ingest

    runs = root / "runs"
    _, results = ingest([RAW / f"{r}.mcap" for r in run_ids], runs, workers=1, quiet=True)
    assert all(r.ok for r in results)
    params = root / "params.json"
    params.write_text(json.dumps(doc), encoding="utf-8")
    return {"root": root, "runs": runs, "params": params}


@pytest.fixture(scope="session")
def fitted():
    """:data:`SAMPLE_FIT` as a ParameterSet."""
    from pipeline.model import ParameterSet

    return ParameterSet.from_file_or_name(str(SAMPLE_FIT))


@pytest.fixture(scope="session")
def raw_dir() -> Path:
    """The committed sample campaign (36 MCAP files, csv/ with three exports)."""
    return RAW


@pytest.fixture(scope="session")
def reference_run():
    """``ps6_pb1.0_vt4`` read from its MCAP file."""
    from pipeline import read_run

    return read_run(REFERENCE_RUN)


@pytest.fixture(scope="session")
def ingested_campaign(tmp_path_factory):
    """The whole sample campaign through ``eer ingest`` (Parquet + runs.csv), once per session."""
    from pipeline.ingest import ingest

    out = tmp_path_factory.mktemp("runs")
    _runs, results = ingest([RAW], out, workers=2, quiet=True)
    assert all(r.ok for r in results), [r.error for r in results if not r.ok]
    return out
