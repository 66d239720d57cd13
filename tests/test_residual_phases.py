"""The phase classifier of the residual-by-phase table (pipeline.validate.phases).

On ``ps5_pb0.5_vt2`` of the sample campaign: three cycles, and a recovery stroke that
stalls at 182.8 mm from 5.66 to 5.98 s (tests/test_stall_holds.py), so every phase
but idle/other occurs.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import RAW

from pipeline.identify.kinematics import valve_switches
from pipeline.identify.stall_holds import stall_holds
from pipeline.validate.phases import PHASES, SWITCH_TRANSIENT_S, classify


@pytest.fixture(scope="module")
def run_and_masks():
    from pipeline import read_run

    run = read_run(RAW / "ps5_pb0.5_vt2.mcap")
    d = run.data
    masks = classify(
        d["t"].to_numpy(),
        d["x"].to_numpy(),
        d["val1"].to_numpy(),
        d["val2"].to_numpy(),
        d["val3"].to_numpy(),
        float(run.meta.stroke_m),
    )
    return run, masks


def test_every_sample_gets_exactly_one_phase(run_and_masks):
    run, masks = run_and_masks
    assert tuple(masks) == PHASES
    count = np.sum([m.astype(int) for m in masks.values()], axis=0)
    assert count.shape == (run.n_samples,) and (count == 1).all()
    shares = [m.sum() / run.n_samples for m in masks.values()]
    assert sum(shares) == pytest.approx(1.0, abs=1e-12)
    # every phase of a bench cycle is there (idle/other may be empty)
    for name in PHASES[:-1]:
        assert masks[name].sum() > 0, name


def test_strokes_follow_their_valves_and_move_their_way(run_and_masks):
    run, masks = run_and_masks
    d = run.data
    v1, v2, v3 = (d[c].to_numpy(dtype=bool) for c in ("val1", "val2", "val3"))
    assert v2[masks["extension"]].all()
    assert (v3 & v1)[masks["recovery"]].all()
    assert (v3 & ~v1)[masks["retraction"]].all()
    # the logged displacement itself (not the filter the classifier used): extension
    # moves out, both retractions move in, on nearly every sample (1 kHz, ~2.4 um of
    # noise against >= 1 um per sample at the 1 mm/s floor, so a few flips are allowed)
    dx = np.gradient(d["x"].to_numpy(dtype=float))
    assert np.mean(dx[masks["extension"]] > 0) > 0.9
    assert np.mean(dx[masks["recovery"]] < 0) > 0.9
    assert np.mean(dx[masks["retraction"]] < 0) > 0.9


def test_transients_follow_each_switch_and_stops_take_the_rest(run_and_masks):
    run, masks = run_and_masks
    d = run.data
    edges = np.flatnonzero(valve_switches(d))
    n_tick = round(SWITCH_TRANSIENT_S / 1e-3)  # 30 samples at 1 kHz
    assert len(edges) >= 6  # three cycles, at least two switches each
    for i in edges:
        assert masks["valve_switch"][i : i + n_tick].all()
    gaps = np.diff(np.append(edges, run.n_samples))
    assert masks["valve_switch"].sum() == np.minimum(gaps, n_tick).sum()
    x = d["x"].to_numpy(dtype=float)
    at_stop = (x <= 1e-4) | (x >= run.meta.stroke_m - 1e-4)
    assert (masks["end_stop"] == (at_stop & ~masks["valve_switch"])).all()


def test_the_stall_is_the_stall_hold(run_and_masks):
    run, masks = run_and_masks
    t = run.data["t"].to_numpy()
    holds = stall_holds(run)
    assert len(holds) == 1
    h = holds.iloc[0]
    inside = (t >= h["t_start_s"]) & (t <= h["t_end_s"])
    assert (masks["stall"] == inside).all()
    assert 0.2 < masks["stall"].sum() * 1e-3 < 0.35  # the 0.3 s hold less the switch margin
