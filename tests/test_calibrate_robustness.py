"""The same optimum on any machine: a perturbed fit lands within the stated intervals.

Floating point differs between CPUs, and a fit whose result depends on the last bits of
its arithmetic states intervals that do not hold on another machine. Here one fit of
real runs of the sample campaign is repeated with everything that may differ between
machines and runs perturbed at once: another worker count (another order of the
simulations), solver tolerances jittered by a few percent (another sequence of solver
steps: the size of the floating-point differences between CPUs, and larger), and
another multistart seed. Every parameter of the perturbed fit must lie inside the first
fit's ``ci95``, unless the first fit reports it ``identified: false``.

The parameters that are not free are those of a real fit of the sample campaign
(``tests/data/sample_fit.json``), so that the problem is the real one: with Table 1's
values for them the model missed these runs by 7.5 cm RMS in x, and the two fits
compared end points of a model that could not follow the data.

The full-campaign version of this check is ``benchmarks/fit_robustness.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.fitting import fit_campaign
from pipeline.calibrate.params_file import params_document
from pipeline.ingest import read_run

RAW = Path(__file__).resolve().parents[1] / "raw_data"
#: the start set: the default 27-run fit of version 0.5 (its fixed parameters stay)
START = Path(__file__).resolve().parent / "data" / "sample_fit.json"
RUNS = ("ps5_pb0.5_vt3", "ps6_pb1.5_vt2", "ps7_pb1.0_vt5")
FREE = {
    "h_a": {"min": 1.0, "max": 300.0, "log": True},
    "h_t": {"min": 1.0, "max": 200.0, "log": True},
    "f_c": {"min": 5.0, "max": 400.0},
    "A_sa": {"min": 2e-6, "max": 3e-4, "log": True},
    "A_bo": {"min": 1e-6, "max": 3e-4, "log": True},
    "g_pb": {"min": -0.03, "max": 0.03},
}
#: solver tolerance jitter of the perturbed fit [-]
JITTER = (1.04, 0.97)


class _Cut:
    """A run cut after its second cycle (cheaper fits, the same physics)."""

    def __init__(self, run):
        from pipeline.cycles import find_cycles

        cyc = find_cycles(run.data)
        self.meta = run.meta
        self.data = run.data[run.data["t"] <= float(cyc["t_end"].iloc[1])]


def _fit(runs, workers: int, seed: int, rtol: float, atol: float) -> dict:
    cfg = load_fit_config(
        overrides={
            "start_set": str(START),
            "free": FREE,
            "multistart": {"n_starts": 6, "n_local": 2, "local_max_nfev": 6, "seed": seed,
                           "screen_runs": 3, "screen_cycles": 1},
            "local": {"subset_runs": 0, "max_nfev": 30},
            "solver": {"rtol": rtol, "atol": atol},
            "uncertainty": {"bootstrap": 100},
            "profile": {"runs": 3},
            "workers": workers,
            "supply_stage": {"enabled": False},
        }
    )
    return params_document(fit_campaign(runs, cfg), cfg)


@pytest.fixture(scope="module")
def two_fits():
    runs = [_Cut(read_run(RAW / f"{r}.mcap")) for r in RUNS]
    base = load_fit_config().solver
    a = _fit(runs, 1, 20210218, base.rtol, base.atol)
    b = _fit(runs, 2, 7, base.rtol * JITTER[0], base.atol * JITTER[1])
    return a, b


def test_perturbed_fit_lands_within_the_stated_intervals(two_fits):
    a, b = two_fits
    outside = []
    for name in FREE:
        pa, pb = a["parameters"][name], b["parameters"][name]
        lo, hi = pa["ci95"]
        inside = lo <= pb["value"] <= hi
        if pa["identified"] and not inside:
            outside.append((name, pa["value"], (lo, hi), pb["value"]))
    assert not outside, outside
    # identified or not, every interval of the reference fit holds the perturbed fit's
    # value (measured 2026-12-25: 6 of 6; a trust stage that states too narrow intervals
    # fails here, one that flags everything fails the structural test's floor)
    missed = [n for n in FREE
              if not a["parameters"][n]["ci95"][0] <= b["parameters"][n]["value"]
              <= a["parameters"][n]["ci95"][1]]
    assert not missed, missed


def test_both_fits_state_every_interval(two_fits):
    for doc in two_fits:
        for name in FREE:
            p = doc["parameters"][name]
            lo, hi = p["ci95"]
            assert lo <= p["value"] <= hi and lo < hi, (name, p)
            assert isinstance(p["identified"], bool) and p["reason"], name
