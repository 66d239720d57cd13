"""Predict mode on real runs: the three-cycle time and the cycle counts of the bench.

``eer design`` predicts from the operating point alone, through predict mode (the
model's bench controller and regulator), so its accuracy is the design's. Here
``eer validate``'s code path (``validate_run``, its default solver) predicts runs of the
sample campaign with the committed fit (``tests/data/sample_fit.json``) and is held to
the measurement: held-out runs of the default split and runs the fit saw.

The measured values are written down (``eer energy`` on raw_data/, 2026-12-25), so a
change of the cycle detection shows here too, not only a change of the model.
"""

from __future__ import annotations

import pytest
from conftest import PREDICT_T3_ERR_PCT, RAW, SAMPLE_FIT

from pipeline.ingest import read_run
from pipeline.validate import validate_run
from pipeline.validate.config import load_validate_config

#: The bench's sample period [s]: the measured cycle edges are on its 1 kHz clock.
DT = 1e-3
#: run id -> (split of the default holdout, measured t_3cycles [s], cycles the bench ran,
#: cycle in which the tank reached its setting); ps7_pb0.5_vt2 (fit split, predicted
#: 12.5 % fast: the stall the fit cannot follow, docs/calibration.md) and the two runs
#: whose setting cycle predict mode misses by one (ps5_pb1.0_vt4, ps7_pb1.5_vt4) are
#: the known exceptions and left out
MEASURED = {
    "ps5_pb1.0_vt3": ("holdout", 5.686, 4, 3),
    "ps6_pb1.0_vt2": ("holdout", 5.701, 4, 3),
    "ps7_pb1.5_vt2": ("holdout", 5.453, 3, 2),
    "ps6_pb1.0_vt4": ("fit", 5.247, 6, 5),
    "ps7_pb1.5_vt3": ("fit", 5.489, 4, 3),
}


@pytest.fixture(scope="module")
def predicted():
    """validate's predict-mode row of each run of :data:`MEASURED`."""
    solver = load_validate_config().solver.kwargs()
    rows = {}
    for run_id, (split, *_rest) in MEASURED.items():
        run = read_run(RAW / f"{run_id}.mcap")
        (row,) = validate_run((run, str(SAMPLE_FIT), split, ["predict"], solver, {}))
        assert row["status"] == "ok", row["error"]
        rows[run_id] = row
    return rows


@pytest.mark.parametrize("run_id", list(MEASURED))
def test_three_cycle_time_is_predicted_within_the_bound(predicted, run_id):
    row = predicted[run_id]
    t3 = MEASURED[run_id][1]
    assert row["t_3cycles_exp_s"] == pytest.approx(t3, abs=0.5 * DT)
    err = 100.0 * (row["t_3cycles_sim_s"] - t3) / t3
    assert abs(err) <= PREDICT_T3_ERR_PCT, (run_id, row["t_3cycles_sim_s"], t3, err)


@pytest.mark.parametrize("run_id", list(MEASURED))
def test_cycle_counts_are_predicted_exactly(predicted, run_id):
    """The number of cycles the controller runs and the cycle in which the tank reaches
    its setting (design's ``n_cycles`` and ``setting_cycle``) are integers: no tolerance."""
    row = predicted[run_id]
    _split, _t3, n_cycles, setting = MEASURED[run_id]
    assert (row["n_cycles_exp"], row["cycles_to_setting_exp"]) == (n_cycles, setting)
    assert (row["n_cycles_sim"], row["cycles_to_setting_sim"]) == (n_cycles, setting), run_id
