"""The same model through ``scipy.integrate.solve_ivp`` with a pure-Python right-hand side.

Only for the speed and accuracy benchmark (benchmarks/simulate.py) and its
test: the physics functions of :mod:`pipeline.model.physics` are copied as
plain Python functions (their ``.py_func``, re-bound so that they call each
other's Python copies, not the compiled ones), so both paths run one physics.
The valves are replayed from a schedule (the events a PREDICT run logged),
tick by tick, with the same valve delays and end-stop treatment as the
compiled kernel: the stops are located with solve_ivp events.
"""

from __future__ import annotations

import types

import numpy as np

from pipeline.model import physics
from pipeline.model.control import ValveSchedule
from pipeline.model.layout import (
    G_L,
    G_P_AMB,
    I_D_V1,
    I_D_V2,
    I_D_V3,
    I_P_MAIN,
    N_STATE,
    Y_EIMPACT,
    Y_V,
    Y_X,
)
from pipeline.model.physics import AUX_FORCE, AUX_Q_SUPPLY, AUX_Q_TANK, N_AUX
from pipeline.model.solver import X_STOP_TOL, initial_state, state_scale

_PHYSICS_FUNCS = (
    "critical_ratio",
    "nozzle_constants",
    "nozzle_flow",
    "nozzle_flow_nz",
    "iso6358_flow",
    "path_flow",
    "friction",
    "moving_mass",
    "regulator_flows",
    "boundary_inflow",
    "junction_temperature",
    "series_balance",
    "series_junction",
    "exhaust_junction",
    "gas_rates",
    "chamber_volumes",
    "tank_wall_area",
    "set_derived",
    "sensor_lag",
    "rhs",
)


def pure_physics() -> types.SimpleNamespace:
    """Plain-Python copies of the physics functions, calling each other (no numba)."""
    namespace = dict(vars(physics))
    copies = {}
    for name in _PHYSICS_FUNCS:
        f = getattr(physics, name).py_func
        copies[name] = types.FunctionType(
            f.__code__, namespace, name, f.__defaults__, f.__closure__
        )
    namespace.update(copies)
    return types.SimpleNamespace(**copies)


def simulate_solve_ivp(sim, rtol: float, atol: float, schedule: ValveSchedule | None = None):
    """Replay ``schedule`` on ``sim.t`` with solve_ivp (RK45) and the Python physics.

    Parameters
    ----------
    sim : Simulator
        Gives the operating point, parameters and output times.
    rtol, atol : float
        Tolerances, ``atol`` scaled per state as in the compiled kernel.
    schedule : ValveSchedule, optional
        Default: ``sim.valves``.

    Returns
    -------
    ndarray
        (n_t, 8) signals p_a, p_b, p_t, p_s, x, force, q_supply, q_tank [SI].
    """
    from scipy.integrate import solve_ivp

    py = pure_physics()
    schedule = schedule or sim.valves
    P = sim.parameter_vector()
    G = sim._g.copy()  # rhs writes the exhaust junction's warm start into G
    t = sim.t
    length = G[G_L]
    atol_vec = atol * state_scale.py_func(G)
    delays = np.array([P[I_D_V1], P[I_D_V2], P[I_D_V3]])
    cmd = schedule.states[0].astype(float).copy()
    phys = cmd.copy()
    pend_t = np.full(3, np.inf)
    pend_v = np.zeros(3)
    y = initial_state.py_func(G, phys[2] > 0.5, P[I_P_MAIN] + G[G_P_AMB])
    dy = np.zeros(N_STATE)
    aux = np.zeros(N_AUX)
    out = np.full((t.size, 8), np.nan)
    i_ev = 0

    def fun(_t, yy, valves):
        # zeros: rhs leaves dE_impact/dt unwritten (impacts jump, as in the kernel's
        # zeroed work arrays); np.empty gave it stale memory, which the step control saw
        d = np.zeros(N_STATE)
        py.rhs(yy, valves, P, G, d, aux)
        return d

    # events 1 nm beyond the stops (the kernel's X_STOP_TOL), so a piston at rest
    # on a stop (x exactly 0 or L) is not an event
    def upper(_t, yy, valves):
        return yy[Y_X] - length - X_STOP_TOL

    upper.terminal, upper.direction = True, 1.0

    def lower(_t, yy, valves):
        return yy[Y_X] + X_STOP_TOL

    lower.terminal, lower.direction = True, -1.0

    for k in range(t.size):
        py.rhs(y, phys, P, G, dy, aux)
        out[k, :5] = y[2], y[4], y[6], y[10], y[0]
        out[k, 5] = aux[AUX_FORCE]
        out[k, 6] = aux[AUX_Q_SUPPLY]
        out[k, 7] = aux[AUX_Q_TANK]
        while i_ev < schedule.t.size and schedule.t[i_ev] <= t[k] + 1e-9:
            cmd[:] = schedule.states[i_ev]
            i_ev += 1
        for j in range(3):
            if cmd[j] != (pend_v[j] if np.isfinite(pend_t[j]) else phys[j]):
                pend_v[j] = cmd[j]
                pend_t[j] = t[k] + delays[j]
                near = np.abs(t - pend_t[j]) < 1e-9
                if near.any():
                    pend_t[j] = t[np.argmax(near)]
        if k == t.size - 1:
            break
        tc, t_end = t[k], t[k + 1]
        while True:
            for j in range(3):
                if pend_t[j] <= tc + 1e-12:
                    phys[j] = pend_v[j]
                    pend_t[j] = np.inf
            t_next = min(t_end, pend_t.min())
            while tc < t_next:
                # a huge trial step's error norm can overflow to inf, which only rejects it
                with np.errstate(over="ignore"):
                    sol = solve_ivp(
                        fun,
                        (tc, t_next),
                        y,
                        method="RK45",
                        rtol=rtol,
                        atol=atol_vec,
                        args=(phys.copy(),),
                        events=(upper, lower),
                    )
                y = sol.y[:, -1].copy()
                tc = sol.t[-1]
                if sol.status == 1:  # an end stop: stop the piston there (inelastic)
                    y[Y_EIMPACT] += 0.5 * py.moving_mass(P, G) * y[Y_V] ** 2
                    y[Y_X] = length if sol.t_events[0].size else 0.0
                    y[Y_V] = 0.0
                elif sol.status != 0:
                    raise RuntimeError(f"solve_ivp failed at t = {tc}: {sol.message}")
                y[Y_X] = min(max(y[Y_X], 0.0), length)
            tc = t_next
            if tc >= t_end:
                break
    return out
