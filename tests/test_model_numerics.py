"""The kernel's numerics: the quasi-steady exhaust junction and the implicit step at the stops.

Tolerances:

- JUNCTION_RTOL 1e-9: the junction's root find stops at 1e-13 of the through-flow
  (physics.JUNCTION_RTOL); the flows here are recomputed independently with
  ``path_flow`` from the pressure it returned, so they agree to that plus the
  round-off of two nozzle formulas (1e-15), far inside 1e-9 of the flow.
- X_MM 0.01 mm and P_KPA 0.05 kPa (conftest): the kernel's accuracy targets for the
  default tolerances against a reference at rtol = atol = 1e-10.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import P_KPA, X_MM

from pipeline.model import (
    OperatingPoint,
    ParameterSet,
    Simulator,
    SolverOptions,
    ValveSchedule,
    simulate,
)
from pipeline.model.layout import (
    G_NZ_B,
    G_NZ_CHOKED,
    G_NZ_LAMINAR,
    G_NZ_SUBSONIC,
    I_KAPPA,
    I_R,
    I_R_LAM,
    PATH_AE,
    PATH_EA,
    PATH_EO,
    PATH_ET,
    Y_PA,
    Y_PT,
    Y_TA,
)
from pipeline.model.options import LOOSE_METHODS
from pipeline.model.physics import exhaust_junction, nozzle_constants, path_flow

JUNCTION_RTOL = 1e-9


@pytest.fixture(scope="module")
def table1():
    return ParameterSet.named("yu2021-table1")


@pytest.fixture(scope="module")
def junction_set(table1):
    """Table 1 with the exhaust line as a quasi-steady junction (V_e = 0)."""
    return table1.with_values({"V_e": 0.0})


@pytest.fixture(scope="module")
def two_cycles(junction_set):
    op = OperatingPoint(6.0, 1.0, 3.0)
    pred = simulate(op, junction_set, cycles=2)
    sched = ValveSchedule.from_table(pred)
    sim = Simulator(op, junction_set, valves=sched, t=pred["t"].to_numpy(), record_states=True)
    return sim, sim.run_result()


@pytest.mark.parametrize("val1", [0.0, 1.0])
def test_exhaust_junction_balances_its_flows(two_cycles, junction_set, val1):
    """At every tick's chamber and tank state, the junction pressure passes the same
    air through the restrictor and through the outflow path, and the temperature
    closes its energy balance c_p T_in q + h S (T_amb - T_e) = c_p T_e q."""
    sim, res = two_cycles
    P = sim.parameter_vector()
    G = sim.op.vector()
    nz = nozzle_constants(P[I_KAPPA], P[I_R], P[I_R_LAM])
    G[G_NZ_B], G[G_NZ_CHOKED], G[G_NZ_SUBSONIC], G[G_NZ_LAMINAR] = nz
    pv = junction_set.values()
    c_p = pv["kappa"] * pv["R"] / (pv["kappa"] - 1.0)
    wall = pv["h_e"] * pv["S_e"]
    p_amb, t_amb = sim.op.ambient_pressure_pa, sim.op.ambient_temperature_k
    valves = np.array([val1, 0.0, 1.0])
    n_flow = 0
    for y in res.states[::5]:
        pa, ta, pt = y[Y_PA], y[Y_TA], y[Y_PT]
        pe, te, q_ae, q_et, q_eo = exhaust_junction(pa, ta, pt, valves, P, G, nz, c_p)
        path_a = PATH_AE if pa >= pe else PATH_EA
        q_in = path_flow(pa, ta, pe, te, path_a, P, nz)
        if val1 > 0.5:
            up = pe - pv["p_crack"]
            q_out = path_flow(up, te, pt, te, PATH_ET, P, nz) if up > pt else 0.0
        else:
            q_out = path_flow(pe, te, p_amb, t_amb, PATH_EO, P, nz)
        scale = max(abs(q_in), 1e-3)  # 1e-12 kg/s floor: the bracket stop, slope x 1e-13 p
        assert q_in == pytest.approx(q_out, abs=JUNCTION_RTOL * scale)
        assert q_ae == pytest.approx(q_in, abs=JUNCTION_RTOL * scale)
        assert q_et + q_eo == pytest.approx(q_ae, rel=1e-15, abs=1e-300)
        if abs(q_ae) > 1e-6:
            n_flow += 1
            t_in = ta if q_ae > 0 else t_amb
            q = abs(q_ae)
            assert c_p * t_in * q + wall * (t_amb - te) == pytest.approx(c_p * te * q, rel=1e-12)
    assert n_flow > 50  # the strokes exhaust through the junction


@pytest.mark.parametrize("v_e", [0.0, 3e-5])
def test_default_tolerances_meet_the_accuracy_targets(two_cycles, table1, v_e):
    """The hybrid stepper (Bogacki-Shampine in motion, Rosenbrock-W at the stops) at
    rtol = atol = 1e-6 against the same kernel at rtol = atol = 1e-10."""
    sim, _ = two_cycles
    pset = table1.with_values({"V_e": v_e})
    loose = SolverOptions(rtol=1e-6, atol=1e-6, **LOOSE_METHODS)
    res = Simulator(sim.op, pset, valves=sim.valves, t=sim.t, solver=loose).run_result()
    assert res.stats[3] > 0  # implicit steps were taken at the stops
    ref = Simulator(
        sim.op, pset, valves=sim.valves, t=sim.t, solver=SolverOptions(rtol=1e-10, atol=1e-10)
    ).run()
    sig = res.signals
    assert np.max(np.abs(sig[:, 4] - ref[:, 4])) * 1e3 < X_MM
    assert np.max(np.abs(sig[:, :4] - ref[:, :4])) / 1e3 < P_KPA


def test_a_dynamic_exhaust_line_still_runs(two_cycles, table1):
    """V_e > 0 keeps the exhaust line a dynamic volume (p_e, T_e states)."""
    sim, _ = two_cycles
    res = Simulator(
        sim.op,
        table1.with_values({"V_e": 3e-5}),
        valves=sim.valves,
        t=sim.t,
        record_states=True,
    ).run_result()
    assert res.status == 0
    pe = res.states[:, 8]
    assert pe.max() > 2e5  # the line fills while chamber a exhausts through it


@pytest.mark.parametrize("method, tol", [("dp45", 1e-9), ("bs23", 1e-10)])
def test_mass_balances_close_to_1e9_at_tight_tolerance(table1, method, tol):
    """Tank node (air in through the check valve = its mass gain) and all volumes
    (supplied - vented = the mass gain of a, b, tank, exhaust and supply lines) over a
    3-cycle run at rtol = atol = ``tol``, with either explicit step in motion. The states
    are p and T, so the masses p V / (R T) follow the flow integrals to the integration
    accuracy: measured for Dormand-Prince 5(4) 8e-13 (tank) and 3e-10 (all) at rtol
    1e-8, 4e-14 and 2.4e-11 at 1e-9; for Bogacki-Shampine 3(2), of order 3, 7.7e-11 and
    3.6e-9 at 1e-9, 9.9e-12 and 4.6e-10 at 1e-10. 1e-9 is the issue-14 bound."""
    op = OperatingPoint(6.0, 1.0, 4.0)
    pv = table1.values()
    opts = SolverOptions(rtol=tol, atol=tol, explicit=method)
    sim = Simulator(op, table1, cycles=3, record_states=True, solver=opts)
    res = sim.run_result()
    s = res.states
    mass = [
        s[:, 2] * (pv["V0_a"] + op.area_a * s[:, 0]) / (pv["R"] * s[:, 3]),
        s[:, 4] * (pv["V0_b"] + op.area_b * (op.stroke_mm * 1e-3 - s[:, 0])) / (pv["R"] * s[:, 5]),
        s[:, 6] * op.tank_volume_l * 1e-3 / (pv["R"] * s[:, 7]),
        s[:, 10] * pv["V_s"] / (pv["R"] * s[:, 11]),
        s[:, 8] * pv["V_e"] / (pv["R"] * s[:, 9]),
    ]
    into_tank = s[-1, 19] - s[0, 19]
    assert into_tank > 1e-3  # grams of air recovered
    assert mass[2][-1] - mass[2][0] == pytest.approx(into_tank, rel=1e-9)
    supplied = s[-1, 12] - s[0, 12]
    vented = s[-1, 13] - s[0, 13]
    gain = sum(m[-1] - m[0] for m in mass)
    assert gain == pytest.approx(supplied - vented, abs=1e-9 * supplied)
