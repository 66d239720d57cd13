"""The supply line: the measured p_s as replay boundary, and the regulator model.

Tolerances (justified):
- BOUNDARY_*: replaying a simulated run with its own p_s (1 kHz samples, linear within
  a tick) as the boundary must give that run again. The only difference is the
  interpolation of p_s inside a tick, where the modelled line has valve-switching dips
  of a few ms; measured on ps6_pb1.0_vt4: 0.006 mm in x, 26 Pa RMS in p_b, 0.5 kPa at
  worst (at a switch). The limits leave a factor 5-8.
- The supply-stage fit on two real runs (12 evaluations, every 20th sample) must at
  least halve the p_s RMS of the Table-1 ideal regulator (0.14-0.23 bar) and reach
  under P_S_RMS_MAX = 0.07 bar; measured 0.057 bar. The campaign fit (20 evaluations,
  6 runs) reaches 0.045 bar (docs/calibration.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ModelError
from pipeline.model import (
    OperatingPoint,
    ParameterSet,
    Simulator,
    SolverOptions,
    ValveSchedule,
    simulate,
)
from pipeline.model.layout import PARAM_NAMES, SIGNAL_NAMES

#: the fit's and validate's tolerances
TIGHT = SolverOptions(rtol=1e-7, atol=1e-9)

BOUNDARY_X_MAX = 0.05e-3  # m
BOUNDARY_P_RMS = 200.0  # Pa
BOUNDARY_P_MAX = 3000.0  # Pa
P_S_RMS_MAX = 0.07e5  # Pa
P_S = SIGNAL_NAMES.index("p_s")
#: rig-like flow areas (rounded from a calibration of the sample campaign; Table 1's 1e-4
#: m^2 would move the piston several times faster than the bench and draw other flows).
#: The supply stage is tested here, with the rig held at these values.
RIG = ParameterSet.named().with_values(
    {
        "A_sa": 1e-5,
        "A_sb": 1e-5,
        "A_ae": 7e-6,
        "A_et": 4.3e-6,
        "A_eo": 4.3e-6,
        "A_bo": 6.5e-6,
        "V0_a": 1.7e-5,
        "V0_b": 2.5e-5,
        "V_e": 7e-6,
    }
)


@pytest.fixture(scope="module")
def replay_case(reference_run):
    d = reference_run.data
    op = OperatingPoint.from_meta(reference_run.meta)
    return op, ValveSchedule.from_table(d), d["t"].to_numpy(), d


def test_own_supply_pressure_as_boundary_gives_the_run_again(replay_case):
    op, valves, t, _ = replay_case
    pset = ParameterSet.named()
    modelled = Simulator(op, pset, valves=valves, t=t, solver=TIGHT).run()
    bound = Simulator(
        op, pset, valves=valves, t=t, solver=TIGHT, supply=modelled[:, P_S]
    ).run()
    assert np.array_equal(bound[:, P_S], modelled[:, P_S])  # the boundary is followed exactly
    x = SIGNAL_NAMES.index("x")
    assert np.max(np.abs(bound[:, x] - modelled[:, x])) < BOUNDARY_X_MAX
    for s in ("p_a", "p_b", "p_t"):
        i = SIGNAL_NAMES.index(s)
        d = bound[:, i] - modelled[:, i]
        assert np.sqrt(np.mean(d**2)) < BOUNDARY_P_RMS, s
        assert np.max(np.abs(d)) < BOUNDARY_P_MAX, s


def test_measured_supply_boundary_on_a_real_run(replay_case):
    op, valves, t, d = replay_case
    ps = d["p_s"].to_numpy().copy()
    ps[1000:1010] = np.nan  # a logger gap is bridged linearly
    sim = simulate(op, valves=valves, t=t, supply=ps)
    assert np.isfinite(sim[["x", "p_a", "p_b", "p_t"]].to_numpy()).all()
    ok = np.isfinite(ps)
    assert np.array_equal(sim["p_s"].to_numpy()[ok], ps[ok])
    # the line still delivers the air the chambers take: the flow sensor reads it
    assert sim["q_supply"].max() > 5e-3  # kg/s, ~10 g/s during an extension


def test_supply_boundary_errors(replay_case):
    op, valves, t, _ = replay_case
    with pytest.raises(ModelError, match="samples"):
        Simulator(op, valves=valves, t=t, supply=np.ones(5))
    with pytest.raises(ModelError, match="fewer than two finite"):
        Simulator(op, valves=valves, t=t, supply=np.full(t.size, np.nan))
    with pytest.raises(ModelError, match="valve events"):
        Simulator(op, t=t, supply=np.full(t.size, 7e5))


def test_regulator_flows_droop_and_receiver():
    from pipeline.model.physics import nozzle_constants, regulator_flows

    pset = ParameterSet.named().with_values({"regulator": 1.0, "p_band": 0.5e5})
    P = pset.vector()
    G = OperatingPoint(6.0, 1.0, 4.0).vector()
    p_sp = G[0]
    t = 293.0
    nz = nozzle_constants(
        P[PARAM_NAMES.index("kappa")], P[PARAM_NAMES.index("R")], P[PARAM_NAMES.index("r_lam")]
    )
    assert regulator_flows(9e5 + 1e5, p_sp, t, p_sp, P, G, nz)[0] == 0.0  # at the set point
    q = [regulator_flows(10e5, p_sp - d, t, p_sp, P, G, nz)[0] for d in (1e4, 2e4, 4e4, 8e4)]
    assert all(np.diff(q) > 0)  # more droop, more flow
    assert q[3] == pytest.approx(regulator_flows(10e5, p_sp - 2e5, t, p_sp, P, G, nz)[0], rel=0.3)
    # the same droop passes less air from a drawn-down receiver
    full = regulator_flows(10e5, p_sp - 2e4, t, p_sp, P, G, nz)[0]
    low = regulator_flows(p_sp + 0.3e5, p_sp - 2e4, t, p_sp, P, G, nz)[0]
    assert 0 < low < full
    assert regulator_flows(p_sp - 3e4, p_sp - 2e4, t, p_sp, P, G, nz)[0] == 0.0  # no backflow
    assert regulator_flows(10e5, p_sp + 2e4, t, p_sp, P, G, nz)[0] < 0  # relieving
    # the main refills the receiver until it is full
    assert regulator_flows(8e5, p_sp, t, p_sp, P, G, nz)[1] > 0
    assert regulator_flows(P[PARAM_NAMES.index("p_main")] + G[4], p_sp, t, p_sp, P, G, nz)[1] == 0


def test_regulator_model_keeps_mass_and_draws_the_receiver_down():
    pset = ParameterSet.named().with_values(
        {"regulator": 1.0, "V_u": 2e-3, "A_main": 2e-6, "p_main": 8e5}
    )
    sim = Simulator(OperatingPoint(7.0, 1.0, 4.0), pset, record_states=True)
    res = sim.run_result()
    assert res.status == 0
    st = res.state_frame()
    p = pset.values()
    g = sim.op
    va = p["V0_a"] + g.area_a * st["x"]
    vb = p["V0_b"] + g.area_b * (g.stroke_mm * 1e-3 - st["x"])
    vols = [va, vb, g.tank_volume_l * 1e-3, p["V_e"], p["V_s"]]
    m = sum(
        st[f"p_{k}"] * v / (p["R"] * st[f"T_{k}"])
        for k, v in zip(("a", "b", "t", "e", "s"), vols, strict=True)
    )
    supplied = st["m_supply"].iloc[-1]
    vented = st["m_vent"].iloc[-1]
    assert m.iloc[-1] - m.iloc[0] == pytest.approx(supplied - vented, abs=1e-4 * supplied)
    # a small receiver fed through a small area is drawn down by the strokes
    assert st["p_u"].min() < 9e5 - 0.3e5
    # and the supply line sags more than with the ideal source
    ideal = simulate(OperatingPoint(7.0, 1.0, 4.0), ParameterSet.named())
    assert res.frame()["p_s"].min() < ideal["p_s"].min()


def test_supply_stage_fits_the_measured_supply_pressure(ingested_campaign):
    from pipeline.calibrate.config import load_fit_config
    from pipeline.calibrate.supply import fit_supply
    from pipeline.ingest import load_table

    runs = [
        load_table(ingested_campaign / f"{r}.parquet") for r in ("ps7_pb1.0_vt3", "ps5_pb1.5_vt2")
    ]
    cfg = load_fit_config(
        overrides={
            "supply_stage": {"runs": 0, "decimate": 20, "local": {"max_nfev": 12}},
            "workers": 1,
        }
    )
    out = fit_supply(runs, RIG, cfg.supply_stage)
    rec = out.record
    assert rec["set"] == {"regulator": 1.0}
    assert rec["runs"] == ["ps7_pb1.0_vt3", "ps5_pb1.5_vt2"]
    start, end = rec["residual_rms_start"]["p_s"], rec["residual_rms"]["p_s"]
    assert end < 0.5 * start
    assert end < P_S_RMS_MAX
    assert np.all(np.isfinite(out.stderr)) and np.all(out.stderr > 0)
    # the model of the fitted set follows the measured supply pressure it never replayed
    fitted = RIG.with_values(
        {**out.fixed, **dict(zip(out.names, map(float, out.values), strict=True))}
    )
    d = runs[0].data
    sim = simulate(
        OperatingPoint.from_meta(runs[0].meta),
        fitted,
        valves=ValveSchedule.from_table(d),
        t=d["t"].to_numpy(),
    )
    assert np.sqrt(np.mean((sim["p_s"] - d["p_s"]) ** 2)) < P_S_RMS_MAX


def test_sensor_gain_columns_are_exact(reference_run):
    """The Jacobian column of a sensor gain (no simulation) equals its finite difference."""
    from types import SimpleNamespace

    from pipeline.calibrate.evaluators import Evaluator
    from pipeline.calibrate.objective import Objective
    from pipeline.calibrate.problem import Residuals, prepare_run

    d = reference_run.data
    run = SimpleNamespace(meta=reference_run.meta, data=d[d["t"] <= 2.0])
    sig = ("x", "p_a", "p_b", "p_t")
    items = [prepare_run(run, sig, 10, supply=True)]
    names = ["g_pa", "A_bo", "g_pt"]
    v = np.array([0.01, 6.5e-6, -0.005])
    with Evaluator(items, RIG, names, {"rtol": 1e-7, "atol": 1e-9}, 1) as ev:
        res = Residuals(items, list(sig), [5e-6, 1e4, 1e4, 1e4], [1.0] * 4)
        obj = Objective(
            ev, res, [0], names, [1e-4, 6.5e-9, 1e-4], [-0.03, 1e-6, -0.03], [0.03, 1e-4, 0.03]
        )
        assert obj.gain_signal == {0: "p_a", 2: "p_t"}
        jac = obj.jacobian_at(v)
        n_sim = ev.n_sim
        for i, h in ((0, 1e-4), (2, 1e-4)):
            w = v.copy()
            w[i] += h
            fd = (obj.uncached_residuals([w])[0] - obj.residual_at(v)) / h
            assert np.allclose(jac[:, i], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
    assert n_sim == 2  # the point itself and the A_bo step: the gains cost no simulation
    nv = int(items[0].valid.sum())  # rows: x, p_a, p_b, p_t blocks of nv samples each
    assert not jac[:nv, 0].any() and not jac[2 * nv :, 0].any()  # g_pa acts on p_a only
    assert np.count_nonzero(jac[nv : 2 * nv, 0]) > nv // 2


def test_sensor_offset_columns_are_exact_and_the_gains_see_the_offsets(reference_run):
    """A zero offset's Jacobian column (no simulation) and a gain's beside a free or a
    held offset equal their finite differences; a logged p_s read with an offset o_ps is
    taken back to the same boundary (the same p_a as without both)."""
    from types import SimpleNamespace

    from pipeline.calibrate.evaluators import Evaluator
    from pipeline.calibrate.objective import Objective
    from pipeline.calibrate.problem import Residuals, prepare_run

    d = reference_run.data
    run = SimpleNamespace(meta=reference_run.meta, data=d[d["t"] <= 2.0])
    sig = ("x", "p_a", "p_b", "p_t")
    items = [prepare_run(run, sig, 10, supply=True)]
    names = ["g_pa", "o_pa", "g_pt"]
    v = np.array([0.01, 4.0e3, -0.005])
    rig = RIG.with_values({"o_pt": -3.0e3})  # held, not free
    with Evaluator(items, rig, names, {"rtol": 1e-7, "atol": 1e-9}, 1) as ev:
        res = Residuals(items, list(sig), [5e-6, 1e4, 1e4, 1e4], [1.0] * 4)
        obj = Objective(
            ev, res, [0], names, [1e-4, 10.0, 1e-4], [-0.03, -2e4, -0.03], [0.03, 2e4, 0.03]
        )
        assert obj.gain_signal == {0: "p_a", 2: "p_t"} and obj.offset_signal == {1: "p_a"}
        jac = obj.jacobian_at(v)
        assert ev.n_sim == 1  # the point itself: gains and offsets cost no simulation
        for i, h in ((0, 1e-4), (1, 10.0), (2, 1e-4)):
            w = v.copy()
            w[i] += h
            fd = (obj.uncached_residuals([w])[0] - obj.residual_at(v)) / h
            assert np.allclose(jac[:, i], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
    nv = int(items[0].valid.sum())
    assert not jac[:nv, 1].any() and not jac[2 * nv :, 1].any()  # o_pa acts on p_a only
    assert np.all(jac[nv : 2 * nv, 1] == jac[nv, 1]) and jac[nv, 1] > 0  # 1 / scale

    # the boundary: p_s logged 5 kPa high with o_ps = 5 kPa is the same true supply
    op, valves, t = OperatingPoint.from_meta(run.meta), ValveSchedule.from_table(run.data), (
        run.data["t"].to_numpy())
    ps = run.data["p_s"].to_numpy()
    a = simulate(op, RIG, valves=valves, t=t, supply=ps)
    b = simulate(op, RIG.with_values({"o_ps": 5.0e3}), valves=valves, t=t, supply=ps + 5.0e3)
    assert np.allclose(a["p_a"], b["p_a"], rtol=0, atol=1e-3)  # [Pa]


def test_report_lists_the_supply_stage_among_the_fitted_parameters():
    from pipeline.report.sections import fitted_parameter_names

    doc = {
        "parameters": {"f_s": {"vary": True}, "A_reg": {"vary": True}},
        "fit": {"free": ["f_s"], "supply_stage": {"free": ["A_reg", "p_band"]}},
    }
    assert fitted_parameter_names(doc) == ["f_s", "A_reg", "p_band"]
