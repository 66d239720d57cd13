"""Mass balance of every gas node over a whole run, from the per-path mass integrals.

The states of a node are p and T; its mass is m = p V / (R T) (the receiver's, at
ambient temperature: it is isothermal). The kernel integrates the mass flow of every
path (``m_sa``, ``m_ae``, ``m_sb``, ``m_bo``, ``m_eo``, ``m_main``, ``m_u``, with
``m_supply`` and ``m_tank_in``) along with the states, so for each node

    m(end) - m(start) = (integral of the inflows) - (integral of the outflows).

The tolerance is 1e-9 relative to the node's scale: its initial mass plus the mass
that went in and out over the run. The bookkeeping is exact (every path's
flow is integrated once and booked on both of its nodes; the settled exhaust line of
PREDICT books the gas its pressure step removes); what is left is the
solver's error, since m = p V / (R T) is not an integrated state and a step's error
control allows each of p and T rtol of their value. So the test runs at rtol 1e-8 /
atol 1e-10, where the worst node closes to 4.2e-10 (chamber a, REPLAY of
ps6_pb1.0_vt4); at the fit's and validate's rtol 1e-7 the same balances close to
1.2e-9 (chamber b, PREDICT) and 3.5e-10 (REPLAY), at rtol 1e-6 only to ~1e-5. The
quasi-steady exhaust line (V_e = 0) stores nothing, so its
in- and outflows must agree on their own.
"""

from __future__ import annotations

import pytest

from pipeline.model import Simulator
from pipeline.model.layout import (
    G_T_AMB,
    G_V_T,
    I_R,
    I_V_E,
    I_V_S,
    I_V_U,
    Y_M_AE,
    Y_M_BO,
    Y_M_EO,
    Y_M_MAIN,
    Y_M_SA,
    Y_M_SB,
    Y_M_U,
    Y_MSUP,
    Y_MTANK,
    Y_MVENT,
    Y_PA,
    Y_PB,
    Y_PE,
    Y_PS,
    Y_PT,
    Y_PU,
    Y_TA,
    Y_TB,
    Y_TE,
    Y_TS,
    Y_TT,
    Y_X,
)
from pipeline.model.physics import chamber_volumes

REL = 1e-9
SOLVER = {"rtol": 1e-8, "atol": 1e-10}


def node_masses(y, P, G) -> dict:
    """Mass of each gas node at state ``y`` [kg]."""
    r = P[I_R]
    va, vb = chamber_volumes(y[Y_X], P, G)
    return {
        "a": y[Y_PA] * va / (r * y[Y_TA]),
        "b": y[Y_PB] * vb / (r * y[Y_TB]),
        "tank": y[Y_PT] * G[G_V_T] / (r * y[Y_TT]),
        "exhaust line": y[Y_PE] * P[I_V_E] / (r * y[Y_TE]) if P[I_V_E] > 0 else 0.0,
        "supply line": y[Y_PS] * P[I_V_S] / (r * y[Y_TS]),
        "receiver": y[Y_PU] * P[I_V_U] / (r * G[G_T_AMB]),
    }


def node_flows(y0, y1) -> dict:
    """(inflow, outflow) of each node over the run [kg], from the path integrals."""

    def d(i):
        return y1[i] - y0[i]

    return {
        "a": (d(Y_M_SA), d(Y_M_AE)),
        "b": (d(Y_M_SB), d(Y_M_BO)),
        "tank": (d(Y_MTANK), 0.0),
        "exhaust line": (d(Y_M_AE), d(Y_MTANK) + d(Y_M_EO)),
        "supply line": (d(Y_MSUP), d(Y_M_SA) + d(Y_M_SB)),
        "receiver": (d(Y_M_MAIN), d(Y_M_U)),
    }


@pytest.mark.parametrize(
    "mode, v_e, spacing",
    [("predict", None, 1), ("replay", None, 1), ("replay", None, 10), ("predict", 0.0, 1)],
    ids=["predict", "replay-measured-supply", "replay-knotted-supply", "predict-junction"],
)
def test_every_node_balances_its_mass(reference_run, fitted, mode, v_e, spacing):
    table = reference_run.data if mode == "replay" else None
    solver = SOLVER | ({"supply_spacing": spacing} if spacing > 1 else {})
    sim = Simulator.for_run(reference_run.meta, table, mode, params=fitted, solver=solver)
    sim.record_states = True
    values = None if v_e is None else {"V_e": v_e}
    res = sim.run_result(values)
    assert res.status == 0
    P, G = sim.parameter_vector(values), sim._g
    y0, y1 = res.states[0], res.states[-1]
    m0, m1 = node_masses(y0, P, G), node_masses(y1, P, G)
    flows = node_flows(y0, y1)
    moved = 0
    for node, (q_in, q_out) in flows.items():
        scale = abs(q_in) + abs(q_out) + m0[node]
        err = (m1[node] - m0[node]) - (q_in - q_out)
        assert abs(err) <= REL * scale, (node, err / scale)
        moved += abs(q_in) > 1e-4  # kg: the node carried air
    assert moved >= 4  # a, b, tank, exhaust line and supply line all carry air
    # the vent integral is the sum of its two paths
    vent = y1[Y_MVENT] - y0[Y_MVENT]
    assert vent == pytest.approx((y1[Y_M_BO] - y0[Y_M_BO]) + (y1[Y_M_EO] - y0[Y_M_EO]), rel=1e-12)


def test_a_wrong_path_integral_breaks_the_balance(reference_run, fitted):
    """The check can fail: booking chamber a's exhaust flow as 1 % larger leaves it unbalanced."""
    sim = Simulator.for_run(reference_run.meta, None, "predict", params=fitted, solver=SOLVER)
    sim.record_states = True
    res = sim.run_result()
    P, G = sim.parameter_vector(), sim._g
    y0, y1 = res.states[0], res.states[-1].copy()
    y1[Y_M_AE] = y0[Y_M_AE] + 1.01 * (y1[Y_M_AE] - y0[Y_M_AE])
    q_in, q_out = node_flows(y0, y1)["a"]
    m0, m1 = node_masses(y0, P, G)["a"], node_masses(y1, P, G)["a"]
    err = (m1 - m0) - (q_in - q_out)
    assert abs(err) > 1e3 * REL * (abs(q_in) + abs(q_out) + m0)
