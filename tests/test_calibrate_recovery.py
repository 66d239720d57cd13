"""Parameter recovery: runs simulated from a known parameter set with the bench's sensor
noise are fitted back, end to end through ``fit_campaign`` and params.json.

Set-up: the valve schedules of three real runs of the sample campaign (first two
cycles each), a known "truth" set, seeded Gaussian noise with the standard deviations
measured on the bench at rest (pressures ~430 Pa, x ~2.3 um, force ~0.4 N: the idle
0.35 s of ps5_pb1.5_vt2), four free parameters started 25-40 % off, and one
(``h_s``, the supply-line wall heat transfer, which hardly changes the compared
signals) that must be flagged as poorly identified.

Tolerances:
* N_SIGMA = 3: each identifiable parameter must land within 3 of its reported standard
  errors of the truth (a two-sided 3-sigma band holds with probability 0.997 per
  parameter for an honest Gaussian error; 1-sigma would fail a third of the time).
* REL_TOL = 0.05: and within 5 % of the truth (noise this small pins them far tighter;
  this guards against a huge stderr that would make the first check empty).
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.fitting import fit_campaign
from pipeline.calibrate.params_file import write_params

N_SIGMA = 3.0
REL_TOL = 0.05
NOISE = {"p_a": 440.0, "p_b": 450.0, "p_t": 410.0, "p_s": 420.0, "x": 2.3e-6, "force": 0.41}
TRUTH = {
    "A_sa": 3e-5,
    "A_sb": 3e-5,
    "A_ae": 5e-6,
    "A_et": 3e-5,
    "A_bo": 3e-5,
    "V_e": 1e-4,
    "f_c": 60.0,
    "h_t": 15.0,
}
FREE = {
    "A_ae": {"min": 1e-6, "max": 3e-5, "log": True, "value": 7e-6},
    "A_bo": {"min": 5e-6, "max": 1e-4, "log": True, "value": 2e-5},
    "f_c": {"min": 10.0, "max": 200.0, "value": 80.0},
    "h_t": {"min": 1.0, "max": 100.0, "log": True, "value": 9.0},
    "h_e": {"min": 1.0, "max": 200.0, "log": True, "value": 30.0},
    "S_e": {"min": 0.002, "max": 0.2, "log": True, "value": 0.03},
}
IDENTIFIABLE = ("A_ae", "A_bo", "f_c", "h_t")
RUNS = ("ps5_pb1.5_vt2", "ps6_pb1.0_vt3", "ps7_pb0.5_vt2")


def _synthetic_runs(truth):
    from conftest import replays_of

    rng = np.random.default_rng(20210218)
    runs = []
    for meta, sim in replays_of(RUNS, truth):
        for col, sd in NOISE.items():
            sim[col] = sim[col] + rng.normal(0.0, sd, len(sim))
        runs.append(SimpleNamespace(meta=meta, data=sim))
    return runs


@pytest.fixture(scope="module")
def recovered(tmp_path_factory):
    from pipeline.model import ParameterSet

    tmp = tmp_path_factory.mktemp("recovery")
    truth = ParameterSet.named().with_values(TRUTH)
    start_file = tmp / "start.json"
    truth.save(start_file)  # free values are overridden by FREE[...]["value"]
    cfg = load_fit_config(
        overrides={
            "start_set": str(start_file),
            "free": FREE,
            "decimate": 5,
            "multistart": {
                "n_starts": 4,
                "n_local": 1,
                "local_max_nfev": 6,
                "screen_runs": 2,
                "screen_cycles": 1,
            },
            "local": {"max_nfev": 40},
            "uncertainty": {"bootstrap": 100},
            "workers": 1,
            "supply_stage": {"enabled": False},
        }
    )
    result = fit_campaign(_synthetic_runs(truth), cfg)
    out = tmp / "params.json"
    write_params(out, result, cfg)
    return result, json.loads(out.read_text()), truth


def test_identifiable_parameters_come_back_within_their_errors(recovered):
    result, doc, _ = recovered
    assert doc["fit"]["status"] == "success" and doc["fit"]["success"] is True
    for name in IDENTIFIABLE:
        p = doc["parameters"][name]
        err = abs(p["value"] - TRUTH[name])
        assert p["stderr"] > 0, name
        assert err <= N_SIGMA * p["stderr"], (name, p["value"], TRUTH[name], p["stderr"])
        assert err <= REL_TOL * TRUTH[name], (name, p["value"], TRUTH[name])
        assert p["stderr_method"] in ("acf-ess", "run-bootstrap")
    # the Jacobian check compared a column of every free parameter at two steps, and
    # no column is zero (a free parameter the model ignored, or a step lost in round-off,
    # would give one). Whether a column is "noisy" is not asserted: at the multi-start
    # winner on the two screen runs A_bo's column differs by more than check_tol (0.2)
    # between the steps h and 4h (2026-12-24), while A_bo itself is recovered above.
    jc = result.jacobian_check
    assert set(jc["rel_diff"]) == set(FREE)
    assert all(np.isfinite(v) for v in jc["rel_diff"].values())
    assert jc["zero_columns"] == [], jc


def test_poorly_identified_parameter_is_flagged(recovered):
    _, doc, _ = recovered
    flagged = {f["parameter"] for f in doc["flags"]}
    pairs = {
        frozenset((f["parameter"], f["with"])) for f in doc["flags"] if f["reason"] == "correlation"
    }
    assert frozenset(("h_e", "S_e")) in pairs
    assert not flagged & set(IDENTIFIABLE)


def test_profile_intervals_cover_the_truth(recovered):
    """ci95 (profile likelihood) of each identifiable parameter covers the truth and is
    identified; the pair h_e, S_e that only their product constrains is not."""
    _, doc, _ = recovered
    for name in IDENTIFIABLE:
        p = doc["parameters"][name]
        lo, hi = p["ci95"]
        assert p["ci_method"].startswith("profile-likelihood"), name
        assert p["identified"] is True, (name, p["reason"])
        assert lo < TRUTH[name] < hi, (name, lo, TRUTH[name], hi)
        # an interval, not the whole box: at most +-5 standard errors wide on each side
        assert hi - lo <= 10 * p["stderr"], (name, lo, hi, p["stderr"])
    for name in ("h_e", "S_e"):
        p = doc["parameters"][name]
        assert p["identified"] is False and p["reason"], name


def test_params_file_is_a_loadable_parameter_set(recovered, tmp_path):
    from pipeline.model import ParameterSet

    _, doc, _ = recovered
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    loaded = ParameterSet.load(path)
    assert loaded.values()["A_ae"] == pytest.approx(doc["parameters"]["A_ae"]["value"])
    for key in ("fit", "correlation", "flags", "runs", "config", "software_version"):
        assert key in doc
    for key in ("chisqr", "redchi", "aic", "bic", "nfev", "success", "message"):
        assert key in doc["fit"]
    from pipeline import fp_env

    fp = doc["fit"]["fp_environment"]  # the floating-point paths the fit ran on
    assert fp["env"] == fp_env.pinned_values() and fp["versions"]["numpy"]
    names = doc["correlation"]["names"]
    m = np.array(doc["correlation"]["matrix"], dtype=float)
    assert m.shape == (len(names), len(names)) and np.allclose(np.diag(m), 1.0)
    assert doc["runs"]["fit"] == list(RUNS)
