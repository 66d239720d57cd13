"""The cut-off exhaust line held at ambient pressure (``physics.settle_exhaust_line``).

With Val2 energised and Val1 off the exhaust line is a dead end on the silencer: its
pressure relaxes to ambient in microseconds. Left to the explicit solver, it chattered
a fraction of a pascal around ambient at the solver's stability limit, two steps per
millisecond through every extension stroke after the first (docs/model.md, "The cut-off
exhaust line is held at ambient pressure"). Near ambient the kernel holds its pressure at ambient and keeps only its
temperature as a state, relaxing at constant pressure, and books the mass the step to
ambient removed as vented.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.model import Simulator
from pipeline.model.layout import (
    G_LINE_SETTLED,
    G_P_AMB,
    G_T_AMB,
    I_KAPPA,
    I_R,
    I_V_E,
    N_STATE,
    Y_HVENT,
    Y_M_EO,
    Y_MVENT,
    Y_PE,
    Y_QWALL,
    Y_TE,
)
from pipeline.model.options import LOOSE_METHODS
from pipeline.model.physics import N_AUX, rhs, settle_exhaust_line
from pipeline.model.solver import initial_state


def _pair(reference_run, fitted, method):
    """PREDICT at the reference run's point, rtol 1e-6, with and without the settling."""
    out = {}
    for settle in (True, False):
        sim = Simulator.for_run(
            reference_run.meta,
            None,
            "predict",
            params=fitted,
            solver={"rtol": 1e-6, "atol": 1e-8},
        )
        sim.solver = replace(
            sim.solver, settle_line=settle, explicit=method, at_rest="rosenbrock-w"
        )
        sim.record_states = True
        out[settle] = (sim, sim.run_result())
    return out


@pytest.fixture(scope="module")
def predict_pair(reference_run, fitted):
    """:func:`_pair` with the default step in motion (Bogacki-Shampine 3(2) at rtol 1e-6)."""
    return _pair(reference_run, fitted, "bs23")


def _line_state(sim, dp, dt):
    P, G = sim.parameter_vector(), sim._g.copy()
    y = np.zeros(N_STATE)
    y[Y_PE] = G[G_P_AMB] + dp
    y[Y_TE] = G[G_T_AMB] + dt
    return y, P, G


CUT_OFF = np.array([0.0, 1.0, 1.0])  # Val2 on (chamber a cut off), Val1 off (silencer)


def test_settling_keeps_the_line_s_mass_and_energy_balance(predict_pair):
    sim, _ = predict_pair[True]
    y, P, G = _line_state(sim, 40.0, -3.0)
    before = y.copy()
    assert settle_exhaust_line(y, CUT_OFF, P, G, 100.0)
    assert G[G_LINE_SETTLED] == 1.0
    assert y[Y_PE] == G[G_P_AMB] and y[Y_TE] == before[Y_TE]  # T_e stays a state
    r, kappa, vol = P[I_R], P[I_KAPPA], P[I_V_E]
    dm = vol / (r * y[Y_TE]) * (before[Y_PE] - y[Y_PE])
    assert dm > 0
    assert y[Y_M_EO] == pytest.approx(dm, rel=1e-12)
    assert y[Y_MVENT] == pytest.approx(dm, rel=1e-12)
    # energy: the line's U = p V / (kappa - 1) falls by what leaves (enthalpy) less the
    # wall heat that keeps T_e
    d_u = vol / (kappa - 1.0) * (before[Y_PE] - y[Y_PE])
    assert y[Y_HVENT] - y[Y_QWALL] == pytest.approx(d_u, rel=1e-9)
    # settled: nothing more to do while the valves stay
    assert not settle_exhaust_line(y, CUT_OFF, P, G, 100.0)
    # Val2 off: the line is chamber a's exhaust again, a dynamic pressure
    held = y.copy()
    assert settle_exhaust_line(y, np.array([0.0, 0.0, 1.0]), P, G, 100.0)
    assert G[G_LINE_SETTLED] == 0.0 and np.array_equal(y, held)


@pytest.mark.parametrize(
    "valves, dp",
    [
        ((0.0, 0.0, 1.0), 0.4),  # Val2 off: the line is open to chamber a
        ((1.0, 1.0, 0.0), 0.4),  # Val1 on: the line is open to the check valve
        ((0.0, 1.0, 1.0), 150.0),  # farther from ambient than tol_p
    ],
    ids=["val2-off", "val1-on", "pressure-beyond"],
)
def test_the_line_is_left_alone_otherwise(predict_pair, valves, dp):
    sim, _ = predict_pair[True]
    y, P, G = _line_state(sim, dp, 1.0)
    before = y.copy()
    assert not settle_exhaust_line(y, np.array(valves), P, G, 100.0)
    assert np.array_equal(y, before) and G[G_LINE_SETTLED] == 0.0


def test_the_settled_line_relaxes_at_constant_pressure(predict_pair):
    """rhs of a settled line: no pressure change; the wall heat moves T_e and the silencer flow."""
    sim, _ = predict_pair[True]
    for dt in (-5.0, 5.0):
        y0, P, G = _line_state(sim, 0.0, dt)
        y = initial_state(G, True, 6e5)
        y[Y_PE], y[Y_TE] = y0[Y_PE], y0[Y_TE]
        G[G_LINE_SETTLED] = 1.0
        dy, aux = np.zeros(N_STATE), np.zeros(N_AUX)
        rhs(y, CUT_OFF, P, G, dy, aux)
        assert dy[Y_PE] == 0.0
        assert np.sign(dy[Y_TE]) == -np.sign(dt)  # towards T_amb
        # the air the wall heat pushes out (dt < 0: warming) or draws in (dt > 0)
        assert np.sign(dy[Y_M_EO]) == -np.sign(dt)
        # mass: d/dt (p_amb V_e / (R T_e)) = -q_eo
        m_dot = -G[G_P_AMB] * P[I_V_E] / (P[I_R] * y[Y_TE] ** 2) * dy[Y_TE]
        assert m_dot == pytest.approx(-dy[Y_M_EO], rel=1e-12)


@pytest.mark.parametrize("method", ["bs23", "dp45"])
def test_settling_saves_steps_and_changes_no_signal_beyond_the_solver_tolerance(
    reference_run, fitted, predict_pair, method
):
    pair = predict_pair if method == "bs23" else _pair(reference_run, fitted, method)
    (sim, on), (_, off) = pair[True], pair[False]
    assert on.status == 0 and off.status == 0
    # the same run: same length, valve commands on the same ticks
    assert on.signals.shape == off.signals.shape
    assert np.array_equal(on.signals[:, 8:], off.signals[:, 8:])
    names = list(sim.signal_names)
    diff = np.max(np.abs(on.signals - off.signals), axis=0)
    # measured at rtol 1e-6 over four operating points, at worst: Dormand-Prince 5(4)
    # 4.3 Pa, 4e-8 m, 0.011 N; Bogacki-Shampine 3(2) 18.2 Pa, 3.9e-7 m, 0.053 N. Bounds:
    # the kernel's accuracy targets (0.05 kPa, 0.01 mm; test_model_numerics), and
    # 1/10 of the force sensor's 1.5 N accuracy
    for s in ("p_a", "p_b", "p_t", "p_s"):
        assert diff[names.index(s)] < 50.0, s
    assert diff[names.index("x")] < 1e-5
    assert diff[names.index("force")] < 0.15
    # the extension strokes after the first no longer crawl: at least 10 % fewer
    # right-hand sides (measured 17-29 % at four operating points with either method)
    assert on.stats[2] < 0.9 * off.stats[2]
    # and it did settle: the line is held at ambient pressure on ticks after cycle 1
    G = sim._g
    val2 = on.signals[:, names.index("val2")] > 0.5
    at_rest = on.states[:, Y_PE] == G[G_P_AMB]
    later = on.t > on.t[np.argmax(val2)] + 1.0  # after the first extension
    assert np.count_nonzero(at_rest & val2 & later) > 100
    # never once Val2 has been off for 50 ms (beyond its delay): the line then carries
    # chamber a's exhaust
    off_50ms = np.convolve(~val2, np.ones(50), mode="full")[: val2.size] == 50
    assert np.count_nonzero(off_50ms & later) > 1000
    assert not np.any(at_rest & off_50ms & later)


@pytest.mark.parametrize("rtol", [1e-7, 1e-6])
def test_replay_settles_the_line(reference_run, fitted, rtol):
    """REPLAY of the measured run (its valve events and p_s), at the fit's rtol 1e-7
    (Dormand-Prince throughout) and at rtol 1e-6 (Bogacki-Shampine in motion, the
    Rosenbrock-W steps at rest): the settling saves steps and stays within the accuracy
    targets."""
    out = {}
    for settle in (True, False):
        sim = Simulator.for_run(
            reference_run.meta,
            reference_run.data,
            "replay",
            params=fitted,
            solver={"rtol": rtol, "atol": rtol * 1e-2, **(LOOSE_METHODS if rtol >= 1e-6 else {})},
        )
        sim.solver = replace(sim.solver, settle_line=settle)
        out[settle] = sim.run_result()
    on, off = out[True], out[False]
    names = list(sim.signal_names)
    diff = np.max(np.abs(on.signals - off.signals), axis=0)
    # measured at six runs of the campaign: within 15.0 Pa and 2.3e-8 m, with 11-18 %
    # fewer right-hand sides; bounds as in the PREDICT test above (the kernel's targets)
    for s in ("p_a", "p_b", "p_t"):
        assert diff[names.index(s)] < 50.0, s
    assert diff[names.index("x")] < 1e-5
    # the measured p_s ends a step at every tick: fewer, not far fewer, right-hand sides
    assert on.stats[2] < off.stats[2]
