"""Stall holds (pipeline.identify.stall_holds) and the trust stage's check of f_s against them.

On the sample campaign the recovery strokes of the p_b = 0.5 bar runs stall: the piston
stands still in mid-stroke for 0.15-0.3 s until the controller lets the exhaust go
(``ps5_pb0.5_vt2`` from 5.66 to 5.98 s at 182.8 mm, the stall tests/test_model_stick.py
replays). The model's own stick state is the second check: replayed with the stick
law, the model holds the piston until |F| reaches f_s, so the hold it shows must be
found, and never above f_s.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import RAW, SAMPLE_FIT

from pipeline.calibrate.trust.verdicts import Trust, Verdict, stall_hold_check
from pipeline.identify.end_stops import end_stop_gains
from pipeline.identify.stall_holds import HOLD_COLUMNS, bound, campaign_holds, stall_holds

#: The sliding friction the sample campaign's friction map measures at 0.05 m/s
#: (end-stop gains: 61.5 +- 2.6 N, docs/calibration.md) plus ten times that bin's
#: systematic uncertainty: a hold above this is static friction the sliding curve
#: does not carry [N].
SLIDING_PLUS_MARGIN_N = 61.5 + 10 * 2.6


def _run(name):
    from pipeline import read_run

    return read_run(RAW / f"{name}.mcap")


@pytest.fixture(scope="module")
def runs():
    return {n: _run(n) for n in ("ps5_pb0.5_vt2", "ps7_pb0.5_vt2", "ps6_pb1.0_vt4")}


def _gains(run):
    g = end_stop_gains(run)
    return {k: g[k] for k in ("g_pa", "g_pb", "se_g_pa", "se_g_pb")}


def test_the_benchs_stall_is_found_where_it_stands_still(runs):
    run = runs["ps5_pb0.5_vt2"]
    holds = stall_holds(run, **_gains(run))
    assert list(holds.columns) == list(HOLD_COLUMNS)
    assert len(holds) == 1, holds
    h = holds.iloc[0]
    # 5.66-5.98 s at 182.8 mm; the masks take the filter's half width plus 10 ms off
    # each end near a valve switch (the stall ends when Val1 switches)
    assert 5.6 < h["t_start_s"] < 5.7 and 5.85 < h["t_end_s"] < 5.99
    assert h["x_mm"] == pytest.approx(182.8, abs=0.1)
    assert h["push"] == "retract"  # chamber b drives the retraction
    # the seals hold far more standing still than they carry sliding slowly
    assert h["held_n"] > SLIDING_PLUS_MARGIN_N
    assert h["median_n"] <= h["held_n"]
    assert 0 < h["sys_n"] < 10.0  # end-stop gains: a few N, not the 42 N of raw readings


def test_every_stall_of_a_run_and_none_in_a_run_that_does_not_stall(runs):
    run = runs["ps7_pb0.5_vt2"]
    holds = stall_holds(run, **_gains(run))
    # its third cycle's recovery stroke stalls three times (breaks away twice)
    assert len(holds) == 3
    assert np.all(np.diff(holds["x_mm"].to_numpy()) < 0)  # each lower: retracting
    assert (holds["duration_s"] >= 0.1).all() and (holds["held_n"] > SLIDING_PLUS_MARGIN_N).all()
    assert stall_holds(runs["ps6_pb1.0_vt4"]).empty  # p_b = 1 bar: no stroke stalls
    b = bound(campaign_holds(list(runs.values()), _gains(run)))
    assert b["n_holds"] == 4 and b["lower_n"] == pytest.approx(
        b["held_n"] - 1.96 * b["sys_n"], rel=1e-3
    )
    assert bound(campaign_holds([runs["ps6_pb1.0_vt4"]])) is None


def test_the_models_own_stick_state_is_found_and_held_below_f_s(runs):
    """A stick-law replay of the stalling run: the model's balance, read back by the
    data analysis with the model's gains (its pressure outputs carry them)."""
    from pipeline.ingest.run import Run
    from pipeline.model import ParameterSet
    from pipeline.validate.core import simulate_run

    run = runs["ps5_pb0.5_vt2"]
    params = ParameterSet.load(SAMPLE_FIT).with_values({"u_tanh": 0.0})
    sim = simulate_run(run, params, "replay", {"rtol": 1e-7, "atol": 1e-9}, {})
    v = params.values()
    holds = stall_holds(Run(sim, run.meta, "simulated"), v["g_pa"], v["g_pb"], 0.0, 0.0)
    assert len(holds) >= 1
    h = holds.iloc[int(np.argmax(holds["duration_s"].to_numpy()))]
    assert min(h["t_end_s"], 5.98) - max(h["t_start_s"], 5.66) > 0.1  # the bench's stall
    # static friction holds |F| up to f_s, then lets go: never above it, and the hold's
    # peak is within the few N the pressures climb in the 25 ms the masks leave out
    assert h["held_n"] <= v["f_s"] + 1.5  # + the force sensor's 1.5 N of the balance
    assert h["held_n"] > v["f_s"] - 10.0


def _trust(value, lo, hi):
    return Trust({"f_s": Verdict("f_s", (lo, hi), "profile-likelihood", True,
                                 ("profile rises on both sides",))})


HOLD = {
    "lower_n": 97.5,
    "held_n": 109.0,
    "sys_n": 5.86,
    "run_id": "r",
    "x_mm": 147.9,
    "duration_s": 0.27,
    "n_holds": 13,
}


def test_a_break_away_force_below_the_benchs_hold_is_flagged_and_widened():
    t = _trust(88.8, 75.3, 102.3)
    stall_hold_check(t, ["f_s"], np.array([88.8]), HOLD)
    # z = (109 - 88.8) / hypot(5.86, (102.3 - 88.8) / 1.96) = 2.23 > 1.96
    assert t.stall_hold["z"] == pytest.approx(2.234, abs=0.005)
    assert t.stall_hold["contradicted"] and not t.identified["f_s"]
    assert t.ci95["f_s"] == (75.3, pytest.approx(109.0 + 1.96 * 5.86, rel=1e-3))
    assert t.ci_method["f_s"] == "profile-likelihood+stall-hold"
    assert "held 109.0 +- 5.9 N standing still" in t.reason["f_s"]
    assert t.record()["stall_hold"]["parameter"] == "f_s"


def test_a_break_away_force_the_hold_does_not_contradict_is_left_alone():
    t = _trust(104.0, 95.0, 113.0)
    stall_hold_check(t, ["f_s"], np.array([104.0]), HOLD)
    assert not t.stall_hold["contradicted"] and t.identified["f_s"]
    assert t.ci95["f_s"] == (95.0, 113.0) and t.ci_method["f_s"] == "profile-likelihood"
    t2 = _trust(88.8, 75.3, 102.3)
    stall_hold_check(t2, ["f_s"], np.array([88.8]), None)  # no stall in the campaign
    assert t2.stall_hold is None and t2.identified["f_s"]


def test_the_friction_figure_draws_the_holds_and_f_s_at_rest(runs):
    import matplotlib

    matplotlib.use("Agg")
    from pipeline.friction_figure import plot_friction_map
    from pipeline.identify.friction_map import friction_map

    run = runs["ps7_pb0.5_vt2"]
    fmap = friction_map([run], {"raw": {}})
    holds = stall_holds(run).to_dict("records")
    ax = plot_friction_map(fmap, None, "raw", holds=holds, f_s=(88.8, 75.3, 102.3))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "held standing still (3 stall holds), +- 95 %" in labels
    assert "fitted break-away force f_s, 95 %" in labels
    assert ax.get_xlim()[0] < 0.0  # the forces at u = 0 are inside the axes
    drawn = [ln for ln in ax.lines if ln.get_marker() == "v"]
    assert np.allclose(drawn[0].get_ydata(), [h["held_n"] for h in holds])
    assert np.allclose(drawn[0].get_xdata(), 0.0)


def test_the_friction_laws_break_away_force_is_bounded_by_the_benchs_holds(runs):
    from pipeline.identify.friction_law import LAW_PARAMETERS, fit_law
    from pipeline.identify.identification import _pooled_bins
    from pipeline.identify.run_identify import identify_campaign
    from pipeline.model import ParameterSet

    stalling = [runs["ps5_pb0.5_vt2"], runs["ps7_pb0.5_vt2"]]
    doc = identify_campaign(stalling, ParameterSet.named())
    b = doc["friction"]["stall_hold_bound"]
    law = doc["friction"]["law"]
    assert b is not None and b["n_holds"] >= 1
    assert law["values"]["f_s"] >= b["lower_n"] - 1e-6  # the seals held that much standing still
    # without the bound the map's lowest bins alone would put f_s elsewhere: the bound binds
    bins = _pooled_bins([doc["per_run"][k] for k in doc["run_ids"]])
    free = fit_law(bins, doc["model"]["law_fixed"], {n: law["values"][n] for n in LAW_PARAMETERS})
    assert free is not None
    if free["values"]["f_s"] < b["lower_n"]:
        assert "f_s" in law["at_bound"]

