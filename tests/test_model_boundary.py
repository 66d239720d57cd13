"""The knotted supply boundary (``supply_spacing``): the sags kept, the noise dropped.

The measured p_s of the sample bench carries about 400 Pa of sensor noise at 1 kHz and
sags by 10-40 kPa for 20-40 ms after a valve switch. :func:`knotted_supply` must keep
the sags sample by sample and replace the noise by a line with sparse knots; the
kernel must follow that line exactly and let its steps span the ticks between knots.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.model import Simulator
from pipeline.model.boundary import knotted_supply

TICK = 1e-3
NOISE_PA = 400.0


def _synthetic_supply(seed: int = 3):
    """3 s of a 6 bar supply at 1 kHz: a slow 2 kPa swing, two sags (30 kPa, 5 ms down,
    15 ms back) and white sensor noise of NOISE_PA [Pa abs]; returns t, measured, true."""
    t = np.arange(3001) * TICK
    true = 7.0e5 + 2.0e3 * np.sin(2 * np.pi * 0.5 * t)
    for t0 in (1.0, 2.2):
        s = t - t0
        true -= np.where(s >= 0, 3.0e4 * (1 - np.exp(-s / 0.005)) * np.exp(-s / 0.015), 0.0)
    rng = np.random.default_rng(seed)
    return t, true + rng.normal(0.0, NOISE_PA, t.size), true


def test_the_sags_keep_every_sample_and_the_noise_becomes_a_line():
    t, ps, true = _synthetic_supply()
    fit, knot_next = knotted_supply(t, ps, spacing=10)
    knot = knot_next == np.arange(t.size)
    assert knot[0] and knot[-1]
    assert np.all(knot_next >= np.arange(t.size)) and np.all(np.diff(knot_next) >= 0)
    assert knot[knot_next].all()  # every tick points at a knot
    sag = ((t >= 1.0) & (t < 1.03)) | ((t >= 2.2) & (t < 2.23))
    assert knot[sag].all()  # a knot at every tick of the sags
    calm = ~(((t > 0.95) & (t < 1.1)) | ((t > 2.15) & (t < 2.3)))
    assert knot[calm].mean() < 0.15  # about one tick in ten elsewhere
    # the line is closer to the true pressure than the samples are (the noise averaged)
    assert np.sqrt(np.mean((fit - true)[calm] ** 2)) < 0.5 * NOISE_PA
    # and follows the sags within the noise, which a line with a knot every 10 ticks
    # only does not (4.2 kPa off: the check can fail)
    assert np.abs(fit - true)[sag].max() < 5 * NOISE_PA
    sparse, _ = knotted_supply(t, ps, spacing=10, threshold=np.inf)
    assert np.abs(sparse - true)[sag].max() > 2 * 5 * NOISE_PA


def test_spacing_one_is_the_samples_themselves():
    t, ps, _ = _synthetic_supply()
    fit, knot_next = knotted_supply(t, ps, spacing=1)
    assert np.array_equal(fit, ps)
    assert np.array_equal(knot_next, np.arange(t.size))


@pytest.fixture(scope="module")
def replays(reference_run, fitted):
    """The reference run replayed with its logged p_s, as samples and knotted (10 ticks)."""
    out = {}
    for spacing in (1, 10):
        solver = {"rtol": 1e-7, "atol": 1e-9, "supply_spacing": spacing}
        sim = Simulator.for_run(reference_run.meta, reference_run.data, "replay",
                                params=fitted, solver=solver)
        out[spacing] = (sim, sim.run_result())
    return out


def test_the_kernel_follows_the_knotted_line_with_steps_spanning_ticks(replays):
    sim, res = replays[10]
    assert res.status == 0
    # the simulated supply reading is the knotted line (the sensor's gain and offset
    # applied both ways) to round-off
    assert np.abs(res.signals[:, 3] - sim._ps).max() < 1e-3  # Pa
    # steps span ticks: fewer accepted steps than ticks; the samples end one at each
    _, res1 = replays[1]
    assert res1.stats[0] >= len(res1.t) - 1
    assert res.stats[0] < 0.8 * res1.stats[0]


def test_the_knotted_replay_is_the_measured_one_within_the_noise(replays):
    """Dropping the sensor noise of the boundary moves the simulated signals by its own
    response only: 0.1 kPa RMS in the chambers (sensor accuracy 10 kPa), 8 um in x
    (2026-12-25, at the fitted values)."""
    (_, a), (_, b) = replays[1], replays[10]
    d = b.signals[:, :5] - a.signals[:, :5]
    rms = np.sqrt(np.mean(d**2, axis=0))
    assert rms[0] < 400.0 and rms[1] < 400.0  # p_a, p_b [Pa]
    assert rms[2] < 100.0  # p_t [Pa]
    assert rms[4] < 3e-5  # x [m]
    assert rms[3] > 50.0  # the supply reading itself lost its noise (so it did change)


def test_the_fit_and_validate_configs_pass_the_spacing_to_the_replay(reference_run):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.evaluators.worker import WorkerState
    from pipeline.calibrate.problem import prepare_run
    from pipeline.config import ConfigError
    from pipeline.model import ParameterSet

    assert "supply_spacing" not in load_fit_config(None).solver.kwargs()  # the samples
    cfg = load_fit_config(None, {"solver": {"supply_spacing": 10}})
    assert cfg.solver.kwargs()["supply_spacing"] == 10
    item = prepare_run(reference_run, ("x", "p_a"), 5, supply=True)
    ws = WorkerState({"runs": [item]}, ParameterSet.named(), cfg.names, cfg.solver.kwargs())
    start = np.array([p.value if p.value is not None else ws.base.values()[p.name]
                      for p in cfg.free])
    assert not isinstance(ws.simulate(0, start), str)
    sim = ws.sims[("runs", 0)]
    assert sim._knot.size == sim.t.size and (sim._knot == np.arange(sim.t.size)).mean() < 0.3
    with pytest.raises(ConfigError, match="supply_spacing"):
        load_fit_config(None, {"solver": {"supply_spacin": 10}})
    with pytest.raises(ConfigError):
        load_fit_config(None, {"solver": {"supply_spacing": 0}})
