"""Whole-run checks of the rig model: conservation, the bench controller, trends, API.

Tolerances (top of module, justified):
- MASS_RTOL: the bookkeeping integrals ride on the same adaptive steps as the
  states (rtol 1e-6), so the mass balance closes to a few 1e-6 of the air
  supplied; 1e-4 leaves margin for error accumulation over ~50000 steps.
- ENERGY_RTOL: the same for the energy balance, relative to the enthalpy
  supplied (1e-4).
- REPLAY_ATOL_*: replaying the valve events of a predicted run must give the
  same run; both take identical steps, so agreement is to round-off
  (1e-6 Pa, 1e-9 m).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.errors import ModelError, ParameterError
from pipeline.ingest.run import COLUMNS as RUN_COLUMNS  # the ingest's run-table contract
from pipeline.model import (
    NAMED_SETS,
    ControllerSettings,
    Experiment,
    OperatingPoint,
    ParameterSet,
    Simulator,
    SolverOptions,
    ValveSchedule,
    simulate,
)
from pipeline.model.layout import SIGNAL_NAMES

MASS_RTOL = 1e-4
ENERGY_RTOL = 1e-4
#: lagged flow readings' rectangle sum against the air mass (test_flow_sensors_lag_...)
LAG_MASS_REL = 1e-4
REPLAY_ATOL_P = 1e-6
REPLAY_ATOL_X = 1e-9
BAR = 1e5


@pytest.fixture(scope="module")
def table1():
    return ParameterSet.named("yu2021-table1")


@pytest.fixture(scope="module")
def run_6_1_4(table1):
    """Full recovery run at 6 bar / 1 bar / 4 L with states recorded."""
    sim = Simulator(OperatingPoint(6.0, 1.0, 4.0), table1, record_states=True)
    res = sim.run_result()
    assert res.status == 0
    return sim, res


@pytest.fixture(scope="module")
def cycles_by_volume(table1):
    from pipeline.cycles import find_cycles

    out = {}
    for vt in (2.0, 3.0, 4.0, 5.0):
        df = simulate(OperatingPoint(6.0, 1.0, vt), table1)
        out[vt] = (df, find_cycles(df))
    return out


def _gas_masses(states, sim, P):
    """Air mass in every volume [kg] at each output time."""
    s = states
    g = sim.op
    r = P["R"]
    va = P["V0_a"] + g.area_a * s[:, 0]
    vb = P["V0_b"] + g.area_b * (g.stroke_mm * 1e-3 - s[:, 0])
    vols = [va, vb, g.tank_volume_l * 1e-3, P["V_e"], P["V_s"]]
    return [s[:, 2 + 2 * i] * vols[i] / (r * s[:, 3 + 2 * i]) for i in range(5)]


def test_run_table_columns_and_grid(run_6_1_4):
    _, res = run_6_1_4
    df = res.frame()
    assert tuple(df.columns) == tuple(RUN_COLUMNS)
    assert np.allclose(np.diff(df["t"]), 1e-3)
    assert df[["val1", "val2", "val3"]].dtypes.eq(bool).all()
    assert np.isfinite(df.drop(columns=["val1", "val2", "val3"]).to_numpy()).all()
    assert df["x"].between(0.0, 0.2).all()


def test_mass_conservation_over_a_run(run_6_1_4, table1):
    sim, res = run_6_1_4
    st = res.states
    P = table1.values()
    m = np.sum(_gas_masses(st, sim, P), axis=0)
    supplied = st[-1, 12] - st[0, 12]
    vented = st[-1, 13] - st[0, 13]
    assert supplied > 0.01  # several grams of air over the run
    assert m[-1] - m[0] == pytest.approx(supplied - vented, abs=MASS_RTOL * supplied)
    # the air that entered the tank is in the tank
    m_t = _gas_masses(st, sim, P)[2]
    assert m_t[-1] - m_t[0] == pytest.approx(st[-1, 19], abs=MASS_RTOL * st[-1, 19])


def test_energy_bookkeeping_over_a_run(run_6_1_4, table1):
    sim, res = run_6_1_4
    st = res.states
    P = table1.values()
    c_v = P["R"] / (P["kappa"] - 1)
    masses = _gas_masses(st, sim, P)
    u = sum(c_v * masses[i] * st[:, 3 + 2 * i] for i in range(5))
    h_in = st[-1, 14]
    balance = h_in - st[-1, 15] + st[-1, 16] - st[-1, 17]
    assert u[-1] - u[0] == pytest.approx(balance, abs=ENERGY_RTOL * h_in)
    # friction dissipates: its integral only grows (to round-off of the RK stage sums)
    assert np.all(np.diff(st[:, 18]) >= -1e-9 * st[-1, 18])


def _check_mechanical_energy(sim, st):
    # (M + m_p) u du/dt = (p_a A_a - p_b A_b) u - p_amb A_r u - F_f u; impacts dissipate
    # 1/2 (M + m_p) u^2
    w_gas = st[-1, 17]
    w_amb = 101000.0 * sim.op.area_r * (st[-1, 0] - st[0, 0])
    e_kin = 0.5 * (sim.op.load_mass_kg + sim.params.values()["m_p"]) * st[-1, 1] ** 2
    assert st[-1, 20] > 0  # the stops took energy
    assert np.all(np.diff(st[:, 20]) >= 0)  # and never gave any back
    assert w_gas - w_amb - st[-1, 18] - st[-1, 20] - e_kin == pytest.approx(
        0.0, abs=ENERGY_RTOL * abs(w_gas) + 1e-3
    )


def test_mechanical_energy_bookkeeping(run_6_1_4):
    sim, res = run_6_1_4
    _check_mechanical_energy(sim, res.states)


def test_mechanical_energy_with_a_piston_mass(table1):
    # the piston and rod's m_p is accelerated and stopped like the load
    sim = Simulator(
        OperatingPoint(6.0, 1.0, 4.0),
        table1.with_values({"m_p": 1.4}),
        cycles=2,
        record_states=True,
    )
    res = sim.run_result()
    assert res.status == 0
    _check_mechanical_energy(sim, res.states)


def test_flow_sensors_lag_but_keep_the_mass(run_6_1_4, table1):
    # the lagged readings integrate to the same air mass as the flows themselves
    # (the run ends at rest 0.2 s = 10 tau after the last flow); with tau = 0 they are the flows.
    # LAG_MASS_REL: the 1 ms rectangle sum of a reading lagged by tau = 20 ms is off by
    # about dt^2/12 |jump of dq/dt| / tau per valve switch, some 5e-6 of the mass each;
    # measured 1.05e-5 (supply) and 3.2e-6 (tank) on 2026-12-25, the bound ten times that
    sim, res = run_6_1_4
    st = res.states
    dt = 1e-3
    assert res.signals[:, 6].sum() * dt == pytest.approx(st[-1, 12], rel=LAG_MASS_REL)
    assert res.signals[:, 7].sum() * dt == pytest.approx(st[-1, 19], rel=LAG_MASS_REL)
    ideal = Simulator(
        sim.op, table1.with_values({"tau_qs": 0.0, "tau_qt": 0.0}), record_states=True
    )
    r0 = ideal.run_result()
    q_reg = np.gradient(r0.states[:, 12], r0.t)
    assert np.corrcoef(q_reg, r0.signals[:, 6])[0, 1] > 0.99
    # the lag delays the reading: the lagged supply flow peaks later than the ideal one
    assert np.argmax(res.signals[:, 6]) > np.argmax(r0.signals[:, 6])


def test_force_sensor_at_rest_reads_rod_side_pressure_force(run_6_1_4):
    # held retracted: force = -(p_b - p_amb) A_b (the stop carries the pneumatic force)
    sim, res = run_6_1_4
    df = res.frame()
    row = df.iloc[100]
    expect = (row.p_a - 101000.0) * sim.op.area_a - (row.p_b - 101000.0) * sim.op.area_b
    assert row.force == pytest.approx(expect, rel=1e-9)
    assert row.force == pytest.approx(-6e5 * sim.op.area_b, rel=1e-3)


def test_controller_sequence(run_6_1_4):
    _, res = run_6_1_4
    df = res.frame()
    # 0.4 s idle with val3 on, then extension
    idle = df[df.t < 0.4 - 1e-9]
    assert idle.val3.all() and not idle.val2.any() and not idle.val1.any()
    assert df.loc[df.t.sub(0.4).abs().idxmin(), "val2"]
    # the last 0.2 s: all valves off
    tail = df[df.t > df.t.iloc[-1] - 0.2 + 1e-9]
    assert not tail[["val1", "val2", "val3"]].to_numpy().any()
    # Val2 and Val3 never both on; Val1 only on while retracting (Val3 on)
    assert not (df.val2 & df.val3).any()
    assert not (df.val1 & df.val2).any()


def test_cycles_to_setting_grow_with_tank_volume(cycles_by_volume):
    n = [len(cycles_by_volume[vt][1]) for vt in (2.0, 3.0, 4.0, 5.0)]
    assert np.all(np.diff(n) > 0), n


def test_tank_rises_every_recovery_cycle_and_stays_below_supply(cycles_by_volume):
    for vt, (df, cyc) in cycles_by_volume.items():
        p_start = df.p_t.iloc[0]
        for _, c in cyc.iterrows():
            if c.exhaust == "tank":
                assert c.p_t_end > p_start, (vt, c.cycle)
            p_start = c.p_t_end
        # never above the supply setting (the supply line itself may sag below p_t
        # during an extension: the check valve isolates the tank)
        assert df.p_t.max() < 6.0 * BAR + 101000.0


def test_recovery_slower_than_conventional(table1, cycles_by_volume):
    from pipeline.cycles import find_cycles

    conv = find_cycles(simulate(OperatingPoint(6.0, 1.0, 4.0, recovery=False), table1))
    rec = cycles_by_volume[4.0][1]
    assert len(conv) == 4  # recovery=false always runs 4 cycles
    assert (conv.exhaust == "ambient").all()
    three = lambda c: c.t_end.iloc[2] - c.t_start.iloc[0]  # noqa: E731
    assert three(rec) > three(conv)
    assert (rec.retract_s[rec.exhaust == "tank"] > conv.retract_s.max()).all()


def _reached_cycle(df, cyc):
    """First cycle whose retraction released Val1 (setting or watchdog), or the cycle
    before one whose retraction did not open Val1 at all (tank already at its setting)."""
    for _, c in cyc.iterrows():
        seg = df[(df.t >= c.t_start) & (df.t < c.t_end)]
        ret = seg[seg.val3 & ~seg.val2]
        if not ret.val1.any():
            return int(c.cycle) - 1
        if (ret.val1.shift(fill_value=False) & ~ret.val1).any():
            return int(c.cycle)
    return None


def test_stop_rule_one_more_cycle_after_setting(cycles_by_volume):
    for vt, (df, cyc) in cycles_by_volume.items():
        reached = _reached_cycle(df, cyc)
        assert reached is not None, vt
        assert len(cyc) == reached + 1, (vt, reached, len(cyc))


def test_fixed_cycle_count(table1):
    from pipeline.cycles import find_cycles

    df = simulate(OperatingPoint(5.0, 0.5, 5.0), table1, cycles=2)
    assert len(find_cycles(df)) == 2


def test_replay_of_predicted_valves_reproduces_the_run(run_6_1_4, table1):
    sim, _ = run_6_1_4
    # at the default rtol 1e-6 REPLAY settles the cut-off exhaust line as PREDICT does
    # (docs/model.md): the same numerics
    res = Simulator(sim.op, table1).run_result()
    df = res.frame()
    sched = ValveSchedule.from_table(df)
    # on the predicted run's own grid (up to max_duration_s): the steps span ticks, and
    # where the grid ends bounds the last step, so the same grid gives the same steps
    rep = Simulator(sim.op, table1, valves=sched, t=sim.t).run()[: len(df)]
    assert np.nanmax(np.abs(rep[:, :4] - res.signals[:, :4])) < REPLAY_ATOL_P
    assert np.nanmax(np.abs(rep[:, 4] - res.signals[:, 4])) < REPLAY_ATOL_X
    assert (rep[:, 8:] == res.signals[:, 8:]).all()


def test_isothermal_and_iso6358_sets_run(run_6_1_4):
    sim, _ = run_6_1_4
    iso = Simulator(
        sim.op, ParameterSet.named("yu2021-table1-isothermal"), cycles=1, record_states=True
    )
    r = iso.run_result()
    assert r.status == 0
    assert np.allclose(r.states[:, [3, 5, 7, 9, 11]], 293.0)
    r2 = Simulator(sim.op, ParameterSet.named("yu2021-table1-iso6358"), cycles=1).run_result()
    assert r2.status == 0 and r2.signals[:, 4].max() == pytest.approx(0.2)


def test_simulator_vector_and_dict(table1):
    op = OperatingPoint(6.0, 1.0, 4.0)
    sched = ValveSchedule(np.array([0.0, 0.1]), np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]))
    t = np.arange(220) * 1e-3
    sim = Simulator(op, table1, valves=sched, t=t, names=["A_sa", "f_c"])
    assert sim.param_names == ("A_sa", "f_c")
    a = sim.run([1e-4, 80.0])
    b = sim.run({"A_sa": 1e-4})
    assert a.shape == (220, len(SIGNAL_NAMES))
    assert np.array_equal(a, b)
    slow = sim.run([2e-5, 80.0])
    # a smaller supply port extends more slowly
    assert slow[-1, 4] < a[-1, 4]
    with pytest.raises(ParameterError):
        sim.run([1.0])
    with pytest.raises(ParameterError):
        Simulator(op, table1, names=["nope"])


def test_max_duration_raises_model_error(table1):
    # supply port closed: the piston never extends, the controller never finishes
    p = table1.with_values({"A_sa": 0.0})
    with pytest.raises(ModelError, match="did not end"):
        simulate(
            OperatingPoint(6.0, 1.0, 4.0), p, controller=ControllerSettings(max_duration_s=1.5)
        )


def test_parameter_set_named_and_errors(table1):
    assert "yu2021-table1" in NAMED_SETS
    with pytest.raises(ParameterError, match="valid names: yu2021-table1"):
        ParameterSet.named("table2")
    for n in table1.names:
        par = table1[n]
        assert par.unit and par.provenance and par.description
    assert table1["h_a"].value == 30.0 and table1["h_a"].provenance.startswith("Yu 2021 Table 1")
    assert table1["u_s"].provenance.startswith("engineering default")
    assert "A_ae" in table1.vary_names and "R" not in table1.vary_names
    with pytest.raises(ParameterError, match="outside its bounds"):
        table1.with_values({"h_a": -1.0})
    new = table1.with_values({"h_a": 40.0})
    assert new["h_a"].value == 40.0 and table1["h_a"].value == 30.0
    assert np.array_equal(new.vector(["h_a", "h_b"]), [40.0, 20.0])


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_parameter_set_roundtrip(tmp_path, table1, suffix):
    path = tmp_path / f"p{suffix}"
    table1.with_values({"f_c": 55.0}).save(path)
    back = ParameterSet.load(path)
    assert back.values() == table1.with_values({"f_c": 55.0}).values()
    assert back["f_c"].unit == "N"


def test_parameter_file_like_fit_output_loads(tmp_path, table1):
    # eer fit's params.json: more top-level and per-parameter keys, only some parameters
    doc = {
        "schema": "eer-params/1",
        "name": "fit-campaign",
        "fit": {"chisqr": 1.0},
        "correlation": {},
        "parameters": {
            "A_ae": {
                "value": 2e-5,
                "unit": "m^2",
                "provenance": "eer fit",
                "stderr": 1e-7,
                "at_bound": False,
            },
            "f_c": {
                "value": 60.0,
                "unit": "N",
                "provenance": "eer fit",
                "stderr_method": "hessian",
            },
        },
    }
    path = tmp_path / "params.json"
    path.write_text(json.dumps(doc))
    p = ParameterSet.load(path)
    assert p.name == "fit-campaign"
    assert p["A_ae"].value == 2e-5 and p["A_ae"].stderr == 1e-7
    assert p["h_a"].value == 30.0 and "not in params.json" in p["h_a"].provenance
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"parameters": {"f_c": {"value": "x"}}}))
    with pytest.raises(ParameterError, match=r"bad\.json"):
        ParameterSet.load(bad)


def test_operating_point_from_real_run_meta():
    from pipeline import read_run

    run = read_run("raw_data/csv/ps6_pb1.0_vt4.csv")
    op = OperatingPoint.from_meta(run.meta)
    assert (op.supply_pressure_bar, op.critical_pressure_bar, op.tank_volume_l) == (6.0, 1.0, 4.0)
    assert op.recovery and op.ambient_pressure_pa == 101000.0
    assert op.area_a == pytest.approx(3.1173e-3, rel=1e-4)  # pi/4 * 63 mm^2


def test_replay_of_a_recorded_run(table1):
    """The logged valves of a real run drive the model through every stroke."""
    from pipeline import read_run
    from pipeline.cycles import find_cycles

    run = read_run("raw_data/csv/ps6_pb1.0_vt4.csv")
    op = OperatingPoint.from_meta(run.meta)
    df = simulate(op, table1, valves=ValveSchedule.from_table(run.data), t=run.data.t.to_numpy())
    assert len(df) == len(run.data)
    sim_c, real_c = find_cycles(df), find_cycles(run.data)
    assert len(sim_c) == len(real_c)
    assert (sim_c.x_max > 0.199).all()
    # the tank is charged in the cycles the bench charged it
    assert df.p_t.iloc[-1] > 3.0 * BAR


def test_simulator_for_run_replay_and_predict(table1):
    """``Simulator.for_run`` builds what a caller would build by hand for each mode."""
    from pipeline import read_run

    run = read_run("raw_data/csv/ps6_pb1.0_vt4.csv")
    cols = ["t", "val1", "val2", "val3", "p_s"]
    sim = Simulator.for_run(run.meta, run.data[cols], "replay", params=table1)
    t = run.data.t.to_numpy()
    assert np.array_equal(sim.t, t)  # replay defaults to the table's own time base
    hand = Simulator(
        OperatingPoint.from_meta(run.meta),
        table1,
        valves=ValveSchedule.from_table(run.data),
        t=t,
        supply=run.data.p_s.to_numpy(),
    )
    y = sim.run(signals=["x", "p_s"])
    assert np.array_equal(y, hand.run()[:, [SIGNAL_NAMES.index("x"), SIGNAL_NAMES.index("p_s")]])
    # the same from its experiment, parameters and solver options kept apart
    exp = Experiment.for_run(run.meta, run.data[cols], "replay")
    assert exp.mode == sim.experiment.mode == "replay" and exp.cycles is None
    again = Simulator.of(exp, table1, solver=SolverOptions(rtol=1e-7, atol=1e-9))
    assert np.array_equal(again.run(signals=["x", "p_s"]), y)
    # the logged p_s is the supply boundary: the model's p_s reads it back (round-off)
    ps = run.data.p_s.to_numpy()
    ok = np.isfinite(ps)
    assert np.nanmax(np.abs(y[ok, 1] - ps[ok])) < 1e-6
    # without a p_s column the regulator model runs instead: the supply sags differently
    free = Simulator.for_run(run.meta, run.data[cols[:4]], "replay", params=table1)
    assert np.nanmax(np.abs(free.run(signals=["p_s"])[ok, 0] - ps[ok])) > 1e3
    # predict: controller overrides by name, or settings; the table is not needed
    pred = Simulator.for_run(run.meta, None, "predict", controller={"max_duration_s": 1.5})
    assert pred.controller == ControllerSettings(max_duration_s=1.5) and pred.valves is None
    same = ControllerSettings(dwell_s=0.2)
    assert Simulator.for_run(run.meta, None, "predict", controller=same).controller is same
    with pytest.raises(ModelError, match="did not end"):
        pred.frame()
    with pytest.raises(ModelError, match="expected 'replay' or 'predict'"):
        Simulator.for_run(run.meta, run.data, "replya")
    with pytest.raises(ModelError, match="replay mode needs"):
        Simulator.for_run(run.meta, None, "replay")
    with pytest.raises(ParameterError, match="dwell"):
        Simulator.for_run(run.meta, None, "predict", controller={"dwel_s": 0.2})
    with pytest.raises(ModelError, match="unknown signals"):
        sim.run(signals=["q"])


def test_predict_on_a_given_grid_fills_it(table1):
    # the calibration's PREDICT mode compares on the measured grid: every row is filled,
    # with the valves off once the bench's run has ended
    t = np.arange(6000) * 1e-3
    sim = Simulator(OperatingPoint(6.0, 1.0, 2.0), table1, t=t)
    y = sim.run()
    assert y.shape == (6000, len(SIGNAL_NAMES))
    assert np.isfinite(y).all()
    assert not y[-100:, 8:].any()


#: the logged pressures are rounded to 0.001 bar (100 Pa), so a threshold crossing of
#: the low-passed p_s - p_t can fall one or two ticks from the bench's own decision
CONTROLLER_MAX_MISMATCH = 3  # samples per run


def test_controller_reproduces_the_bench_valve_logs():
    """The model's controller, fed the recorded signals, commands what the bench logged."""
    import glob

    from pipeline import read_run
    from pipeline.model import controller_commands

    files = sorted(glob.glob("raw_data/*.mcap"))
    assert len(files) == 36
    for f in files:
        run = read_run(f)
        cmd, n_end = controller_commands(run.data, OperatingPoint.from_meta(run.meta))
        logged = run.data[["val1", "val2", "val3"]].to_numpy()
        assert n_end == len(run.data), f  # the run ends on the same sample
        mismatch = int((cmd != logged).any(axis=1).sum())
        assert mismatch <= CONTROLLER_MAX_MISMATCH, (f, mismatch)
