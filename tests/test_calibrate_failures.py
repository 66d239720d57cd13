"""A run the model cannot simulate is left out of the fit and named; the others are fitted.

The broken run is a real run of the sample campaign whose metadata say the load is
0 kg: the ingest accepts that (a bench may run without a load), the model refuses it
(no piston mass), so it is exactly the kind of run that must not stop a campaign fit.
"""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import pytest
from conftest import one_parameter_fit

from pipeline.calibrate.config import load_fit_config
from pipeline.calibrate.fitting import fit_campaign
from pipeline.calibrate.params_file import write_params
from pipeline.errors import FitError

RUNS = ("ps5_pb1.5_vt2", "ps7_pb0.5_vt2")


def _short(run):
    """The first cycle and a half of a run (enough to move A_bo; keeps the test quick)."""
    return SimpleNamespace(
        meta=run.meta, data=run.data[run.data["t"] <= 2.0].reset_index(drop=True)
    )


@pytest.fixture(scope="module")
def runs(raw_dir):
    from pipeline import read_run

    good = [_short(read_run(raw_dir / f"{r}.mcap")) for r in RUNS]
    broken = SimpleNamespace(
        meta=replace(good[0].meta, run_id="no_load", load_mass_kg=0.0), data=good[0].data
    )
    return good, broken


def _cfg():
    return load_fit_config(overrides=one_parameter_fit(4))


def test_unsimulatable_run_is_left_out_and_named(runs, tmp_path):
    good, broken = runs
    cfg = _cfg()
    result = fit_campaign([good[0], broken, good[1]], cfg)
    assert result.runs_fit == list(RUNS)
    # every evaluation of the all-runs phase is recorded; the fit keeps the lowest
    costs = result.stats["cost_history"]
    assert len(costs) >= result.stats["nfev"] and None not in costs  # lmfit stops on call nfev+1
    assert min(costs) == pytest.approx(result.stats["chisqr"], rel=1e-12)
    assert [f["run_id"] for f in result.failed_runs] == ["no_load"]
    assert "load_mass_kg = 0 must be positive" in result.failed_runs[0]["reason"]
    out = tmp_path / "params.json"
    write_params(out, result, cfg)
    doc = json.loads(out.read_text())
    assert doc["failed_runs"][0]["run_id"] == "no_load"
    assert doc["runs"]["failed"] == doc["failed_runs"]
    assert "no_load" not in doc["runs"]["fit"]
    # fit.residual_model: the residuals' scales, decimation and autocorrelation times,
    # read back through the record; a file without the key gets the same from older keys
    from pipeline.fit_record import fit_record

    model = doc["fit"]["residual_model"]
    assert model["decimate"] == cfg.decimate
    assert model["s2"] == pytest.approx(doc["fit"]["redchi"], rel=1e-12)
    assert {k: v["scale"] for k, v in model["signals"].items()} == doc["fit"]["signal_scale"]
    taus = [v for k, v in doc["fit"]["autocorr_time"].items() if k.endswith(":p_a")]
    assert min(taus) <= model["tau"]["p_a"] <= max(taus)
    assert fit_record(doc).residual_model == model
    del doc["fit"]["residual_model"]
    old = fit_record(doc).residual_model
    for key in ("decimate", "tau", "s2", "steps"):
        assert old[key] == pytest.approx(model[key], rel=1e-12), key


def test_a_screen_run_that_fails_leaves_the_screen_and_the_fit(runs):
    """With every run on the screen, the broken one fails at the start values: the
    screen goes on with the others, and the run is left out of the fit and named."""
    good, broken = runs
    over = one_parameter_fit(4)
    over["multistart"] = {**over["multistart"], "screen_runs": 3}
    lines = []
    result = fit_campaign(
        [good[0], broken, good[1]], load_fit_config(overrides=over), log=lines.append
    )
    assert any("screen runs the model cannot simulate" in m and "no_load" in m for m in lines)
    assert result.jacobian_check["runs"] == list(RUNS)  # checked on the screen that is left
    assert result.runs_fit == list(RUNS)
    assert [f["run_id"] for f in result.failed_runs] == ["no_load"]
    assert "load_mass_kg = 0 must be positive" in result.failed_runs[0]["reason"]


def test_no_simulatable_run_is_a_fit_error(runs):
    _good, broken = runs
    with pytest.raises(FitError, match="no fit run can be simulated"):
        fit_campaign([broken], _cfg())
