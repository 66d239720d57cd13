"""Compiled integration of the rig model: an embedded Runge-Kutta pair across controller ticks.

The bench is a 1 kHz loop acting on sampled signals, so the valves are constant
between tick boundaries (apart from the valve delays, which split a tick at the
delayed switching instant). :func:`run_kernel` integrates with an adaptive embedded
Runge-Kutta step in motion (RMS error norm like scipy's RK45: Dormand-Prince 5(4), or
Bogacki-Shampine 3(2)) and, while the piston is held at rest, the same or a
Rosenbrock-W step (the options' choice, :class:`pipeline.model.options.SolverOptions`;
the arguments are the named tuples of :mod:`pipeline.model.kernel_args`); it locates the end-stop impacts
by shortening the step, and evaluates the controller (or the replayed valve
schedule) and the sensor outputs at every tick boundary.
The controller's tick is :func:`pipeline.model.controller_kernel.controller_step`.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.model.controller_kernel import (
    CS_PHASE,
    PH_STOP,
    controller_init,
    controller_step,
)
from pipeline.model.jit_cache import njit  # numba.njit, cached per model-source hash
from pipeline.model.kernel_args import (
    Bench,
    Buffers,
    Drive,
    LoopSettings,
    Reading,
    Record,
    Target,
    Valves,
)
from pipeline.model.layout import (
    CONTROLLED,
    G_L,
    G_LINE_SETTLED,
    G_P_AMB,
    G_P_CRIT,
    G_P_SET,
    G_PE_GUESS,
    G_PE_SLOPE,
    G_PS_SLOPE,
    G_RECOVERY,
    G_SUPPLY_INPUT,
    G_T_AMB,
    I_D_V1,
    I_D_V2,
    I_D_V3,
    I_G_P0,
    I_O_P0,
    I_P_MAIN,
    I_R_LAM,
    I_U_TANH,
    I_V_E,
    IMPLICIT,
    K_TICK,
    N_CONTROLLED,
    N_IMPLICIT,
    N_SIGNALS,
    N_STATE,
    STATUS_MAX_DURATION,
    STATUS_NONFINITE,
    STATUS_OK,
    STATUS_STEP_UNDERFLOW,
    Y_EIMPACT,
    Y_PA,
    Y_PB,
    Y_PE,
    Y_PS,
    Y_PT,
    Y_PU,
    Y_QS_MEAS,
    Y_QT_MEAS,
    Y_TA,
    Y_TB,
    Y_TE,
    Y_TS,
    Y_TT,
    Y_V,
    Y_X,
)
from pipeline.model.physics import (
    AUX_FORCE,
    AUX_P_E,
    AUX_Q_SUPPLY,
    AUX_Q_TANK,
    AUX_T_E,
    N_AUX,
    moving_mass,
    rhs,
    sensor_outputs,
    set_derived,
    settle_exhaust_line,
)

# Dormand-Prince 5(4) tableau
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# error coefficients: b (5th order) minus b* (4th order)
E1 = 71.0 / 57600.0
E3 = -71.0 / 16695.0
E4 = 71.0 / 1920.0
E5 = -17253.0 / 339200.0
E6 = 22.0 / 525.0
E7 = -1.0 / 40.0

#: smallest step [s] before the solver reports a stall
H_MIN = 1e-12
#: overshoot of an end stop accepted without shortening the step further [m]
X_STOP_TOL = 1e-9
#: Karnopp friction (u_tanh = 0): a step ending within this speed of zero, decelerating,
#: lands on the stick state [m/s] (kinetic energy 0.5 M V^2 < 1e-8 J for 100 kg)
V_STICK_TOL = 1e-5
#: a cut-off exhaust line is held at ambient pressure within this many error tolerances
#: of it, or within its port's laminar band if that is wider (physics.settle_exhaust_line)
SETTLE_FACTOR = 10.0


@njit(cache=True)
def state_scale(G):
    """Per-state scale that multiplies ``atol`` (m, m/s, Pa, K, kg/s)."""
    s = np.ones(N_STATE)
    s[Y_X] = G[G_L]
    s[Y_V] = 1.0
    for i in (Y_PA, Y_PB, Y_PT, Y_PE, Y_PS):
        s[i] = 1.0e5
    for i in (Y_TA, Y_TB, Y_TT, Y_TE, Y_TS):
        s[i] = 300.0
    s[Y_QS_MEAS] = 0.01
    s[Y_QT_MEAS] = 0.01
    s[Y_PU] = 1.0e5
    return s


@njit(cache=True)
def initial_state(G, val3_on, p_u):
    """Start of a run: piston retracted, tank and chamber a at ambient, b at supply if Val3 is on.

    ``p_u`` is the receiver pressure [Pa abs] (full: the main's pressure).
    """
    y = np.zeros(N_STATE)
    p_amb = G[G_P_AMB]
    t_amb = G[G_T_AMB]
    y[Y_X] = 0.0
    y[Y_V] = 0.0
    y[Y_PA] = p_amb
    y[Y_PB] = G[G_P_SET] if val3_on else p_amb
    y[Y_PT] = p_amb
    y[Y_PE] = p_amb
    y[Y_PS] = G[G_P_SET]
    y[Y_PU] = p_u
    for i in (Y_TA, Y_TB, Y_TT, Y_TE, Y_TS):
        y[i] = t_amb
    return y


@njit(cache=True, nrt=False)
def _dp45_step(y, t, h, k1, valves, P, G, ks, ytmp, ynew, aux):
    """One Dormand-Prince step from ``y`` with derivative ``k1``; ``ynew`` gets the 5th order
    solution, ``ks[6]`` its derivative (FSAL); returns the error vector in ks[7].

    The right-hand side reads only the controlled states (layout.CONTROLLED), so the
    stages and the error are formed for those alone; the bookkeeping integrals get
    their 5th order update in ``ynew``. (``ks[7]`` holds no error for the others.)"""
    n = y.shape[0]
    k2 = ks[1]
    k3 = ks[2]
    k4 = ks[3]
    k5 = ks[4]
    k6 = ks[5]
    k7 = ks[6]
    err = ks[7]
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * A21 * k1[i]
    rhs(ytmp, valves, P, G, k2, aux)
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
    rhs(ytmp, valves, P, G, k3, aux)
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    rhs(ytmp, valves, P, G, k4, aux)
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    rhs(ytmp, valves, P, G, k5, aux)
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
    rhs(ytmp, valves, P, G, k6, aux)
    for i in range(n):
        ynew[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
    rhs(ynew, valves, P, G, k7, aux)
    for i in CONTROLLED:
        err[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])


# Bogacki-Shampine 3(2) tableau (FSAL; MATLAB's ode23): 3 new stages per step
BS_A21 = 1.0 / 2.0
BS_A32 = 3.0 / 4.0
BS_B1, BS_B2, BS_B3 = 2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0
# error coefficients: b (3rd order) minus b* (2nd order, which uses the FSAL stage)
BS_E1, BS_E2, BS_E3, BS_E4 = -5.0 / 72.0, 1.0 / 12.0, 1.0 / 9.0, -1.0 / 8.0


@njit(cache=True, nrt=False)
def _bs23_step(y, t, h, k1, valves, P, G, ks, ytmp, ynew, aux):
    """One Bogacki-Shampine 3(2) step from ``y`` with derivative ``k1``, laid out as
    :func:`_dp45_step`'s: ``ynew`` the 3rd order solution, ``ks[1]``, ``ks[2]`` the
    stages, ``ks[6]`` the derivative at ``ynew`` (FSAL), ``ks[7]`` the error vector."""
    n = y.shape[0]
    k2 = ks[1]
    k3 = ks[2]
    k4 = ks[6]
    err = ks[7]
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * BS_A21 * k1[i]
    rhs(ytmp, valves, P, G, k2, aux)
    for i in CONTROLLED:
        ytmp[i] = y[i] + h * BS_A32 * k2[i]
    rhs(ytmp, valves, P, G, k3, aux)
    for i in range(n):
        ynew[i] = y[i] + h * (BS_B1 * k1[i] + BS_B2 * k2[i] + BS_B3 * k3[i])
    rhs(ynew, valves, P, G, k4, aux)
    for i in CONTROLLED:
        err[i] = h * (BS_E1 * k1[i] + BS_E2 * k2[i] + BS_E3 * k3[i] + BS_E4 * k4[i])


@njit(cache=True, nrt=False)
def _error_norm(y, ynew, err, rtol, atol_vec):
    acc = 0.0
    for i in CONTROLLED:
        sc = atol_vec[i] + rtol * max(abs(y[i]), abs(ynew[i]))
        e = err[i] / sc
        acc += e * e
    return math.sqrt(acc / N_CONTROLLED)


# Rosenbrock-W method of Shampine and Reichelt (MATLAB's ode23s): order 2, L-stable,
# with an error estimate of order 3 that passes through W^-1 (stiff components damped);
# a W-method: its order holds for any matrix in W = I - h d J, so a lagged Jacobian
# (and an LU factorisation made for a slightly different h) keeps it.
ROS_D = 1.0 / (2.0 + math.sqrt(2.0))
ROS_E32 = 6.0 + math.sqrt(2.0)
#: accepted implicit steps after which the Jacobian is renewed anyway
JAC_MAX_AGE = 200
#: an LU factorisation is reused while the step is within this factor of its own
LU_H_RATIO = 1.25


@njit(cache=True, nrt=False)
def _lu_factor(a, piv):
    """In-place LU factorisation with partial pivoting of the square ``a``; False if singular."""
    n = a.shape[0]
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        if not big > 0.0:
            return False
        piv[k] = m
        if m != k:
            for j in range(n):
                a[k, j], a[m, j] = a[m, j], a[k, j]
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
    return True


@njit(cache=True, nrt=False)
def _lu_solve(lu, piv, b):
    """Solve in place with the factors of :func:`_lu_factor`."""
    n = lu.shape[0]
    for k in range(n):
        m = piv[k]
        if m != k:
            b[k], b[m] = b[m], b[k]
    for i in range(1, n):
        acc = b[i]
        for j in range(i):
            acc -= lu[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= lu[i, j] * b[j]
        b[i] = acc / lu[i, i]


@njit(cache=True, nrt=False)
def held(y, f):
    """The piston is held at rest (f = dy/dt): on an end stop that carries the net force,
    or, with the Karnopp friction law (``u_tanh`` = 0), anywhere while static friction
    holds it (physics.static_friction)."""
    return y[Y_V] == 0.0 and f[Y_V] == 0.0


@njit(cache=True, nrt=False)
def _jacobian(y, f0, valves, P, G, scale, jac, ytmp, ftmp, aux):
    """Forward-difference Jacobian of the implicit states (layout.IMPLICIT) at ``y``."""
    for c in range(N_IMPLICIT):
        j = IMPLICIT[c]
        for i in range(y.shape[0]):
            ytmp[i] = y[i]
        d = 1.5e-8 * max(abs(y[j]), scale[j])
        ytmp[j] = y[j] + d
        d = ytmp[j] - y[j]
        rhs(ytmp, valves, P, G, ftmp, aux)
        for r in range(N_IMPLICIT):
            jac[r, c] = (ftmp[IMPLICIT[r]] - f0[IMPLICIT[r]]) / d


@njit(cache=True, nrt=False)
def _w_solve(lu, piv, v, tmp):
    """v <- W^-1 v on the implicit states (the other rows of W are the identity)."""
    for r in range(N_IMPLICIT):
        tmp[r] = v[IMPLICIT[r]]
    _lu_solve(lu, piv, tmp)
    for r in range(N_IMPLICIT):
        v[IMPLICIT[r]] = tmp[r]


@njit(cache=True, nrt=False)
def _ros_step(y, h, f0, valves, P, G, rw, lu, piv, ynew, aux):
    """One Rosenbrock-W step (ode23s) from ``y`` with f0 = f(y) and the factors of W.

    ``rw`` rows: 0 k1, 1 f1, 2 k2, 3 f2 = f(ynew), 4 k3 / error, 5 scratch.
    Returns False if the piston left its stop within the step (the step is void).
    """
    n = y.shape[0]
    k1, f1, k2, f2, k3, tmp = rw[0], rw[1], rw[2], rw[3], rw[4], rw[5]
    for i in range(n):
        k1[i] = f0[i]
    _w_solve(lu, piv, k1, tmp)
    for i in range(n):
        ynew[i] = y[i] + 0.5 * h * k1[i]
    rhs(ynew, valves, P, G, f1, aux)
    for i in range(n):
        k2[i] = f1[i] - k1[i]
    _w_solve(lu, piv, k2, tmp)
    for i in range(n):
        k2[i] += k1[i]
        ynew[i] = y[i] + h * k2[i]
    rhs(ynew, valves, P, G, f2, aux)
    for i in range(n):
        k3[i] = f2[i] - ROS_E32 * (k2[i] - f1[i]) - 2.0 * (k1[i] - f0[i])
    _w_solve(lu, piv, k3, tmp)
    for i in range(n):
        k3[i] = h / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])  # the error estimate
    return f1[Y_V] == 0.0 and f2[Y_V] == 0.0


#: slots of the implicit step's memory vector
MEM_JAC_OK, MEM_JAC_AGE, MEM_H_LU, MEM_V1 = 0, 1, 2, 3
N_MEM = 6


@njit(cache=True)
def implicit_memory():
    """Jacobian, LU factors, pivots and bookkeeping of the linearly implicit step."""
    return (
        np.zeros((N_IMPLICIT, N_IMPLICIT)),
        np.zeros((N_IMPLICIT, N_IMPLICIT)),
        np.zeros(N_IMPLICIT, dtype=np.int64),
        np.zeros(N_MEM),
    )


#: Dormand-Prince's continuous extension (Shampine 1986, as scipy's RK45): the 4th order
#: dense output y(t + th h) = y + h sum_j K_j sum_m DENSE_P[j, m] th^(m+1)
DENSE_P = np.array(
    [
        [
            1.0,
            -8048581381.0 / 2820520608.0,
            8663915743.0 / 2820520608.0,
            -12715105075.0 / 11282082432.0,
        ],
        [0.0, 0.0, 0.0, 0.0],
        [
            0.0,
            131558114200.0 / 32700410799.0,
            -68118460800.0 / 10900136933.0,
            87487479700.0 / 32700410799.0,
        ],
        [
            0.0,
            -1754552775.0 / 470086768.0,
            14199869525.0 / 1410260304.0,
            -10690763975.0 / 1880347072.0,
        ],
        [
            0.0,
            127303824393.0 / 49829197408.0,
            -318862633887.0 / 49829197408.0,
            701980252875.0 / 199316789632.0,
        ],
        [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
        [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
    ]
)
#: Bogacki-Shampine's dense output, the cubic Hermite interpolant of the step's ends
#: (y, f(y), ynew, f(ynew)), in :data:`DENSE_P`'s form: rows K1, K2, K3, (unused), K4 = ks[6]
DENSE_BS = np.array(
    [
        [1.0, -4.0 / 3.0, 5.0 / 9.0, 0.0],
        [0.0, 1.0, -2.0 / 3.0, 0.0],
        [0.0, 4.0 / 3.0, -8.0 / 9.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, -1.0, 1.0, 0.0],
    ]
)
#: rows of the dense-output memory: the step's start, then its stages K1..K7
N_DENSE = 8


@njit(cache=True, nrt=False)
def dense_value(dense, h, theta, out, length, weights):
    """The state at ``t_old + theta h`` within the last accepted explicit step, into ``out``.

    ``weights`` is the continuous extension of the step's method: Dormand-Prince's of 4th
    order (:data:`DENSE_P`) or Bogacki-Shampine's cubic Hermite (:data:`DENSE_BS`), from
    ``dense`` (row 0 the step's start state, then its stages). Rosenbrock-W steps have none: they
    end on ticks and at switches (``run_kernel``), so no tick and no cut falls inside
    one. The piston position is kept within the stroke [0, ``length``] [m]: the
    interpolant of a step that ends on a stop may overshoot it by a rounding error.
    """
    n = out.shape[0]
    for i in range(n):
        out[i] = dense[0][i]
    for j in range(7):
        th = theta
        w = 0.0
        for m in range(4):
            w += weights[j, m] * th
            th *= theta
        if w == 0.0:
            continue  # (Bogacki-Shampine leaves rows unused)
        w *= h
        for i in range(n):
            out[i] += w * dense[1 + j][i]
    if out[Y_X] > length:
        out[Y_X] = length
    elif out[Y_X] < 0.0:
        out[Y_X] = 0.0


#: outcomes of one implicit trial step (:func:`_implicit_trial`)
TRIAL_ACCEPTED, TRIAL_REJECTED, TRIAL_EXPLICIT, TRIAL_NONFINITE = range(4)


@njit(cache=True, nrt=False, inline="always")
def _implicit_trial(y, t, t1, h, last, h_prop, valves, P, G, loop, buf):
    """One Rosenbrock-W trial of :func:`step` while the piston is held, on ``y`` in place.

    Renews the Jacobian (a new valve state, too old, or void) and the LU factors of W
    (the step moved beyond ``LU_H_RATIO`` of theirs) first.

    Returns
    -------
    outcome : int
        ``TRIAL_ACCEPTED`` (``y`` and ``work[0]`` advanced), ``TRIAL_REJECTED`` (retry
        with the returned ``h``), ``TRIAL_EXPLICIT`` (the piston left its stop within
        the step: take an explicit one) or ``TRIAL_NONFINITE``.
    t_new : float
        End of an accepted step [s].
    h : float
        The next step or the retry's [s].
    """
    work, aux, stats = buf.work, buf.aux, buf.stats
    jac, lu, piv, mem = buf.implicit
    k1 = work[0]
    ytmp = work[9]
    ynew = work[10]
    n = y.shape[0]
    if (
        mem[MEM_JAC_OK] == 0.0
        or mem[MEM_JAC_AGE] >= JAC_MAX_AGE
        or mem[MEM_V1] != valves[0]
        or mem[MEM_V1 + 1] != valves[1]
        or mem[MEM_V1 + 2] != valves[2]
    ):
        _jacobian(y, k1, valves, P, G, loop.atol_vec, jac, ytmp, ynew, aux)
        stats[2] += N_IMPLICIT
        stats[4] += 1
        mem[MEM_JAC_OK] = 1.0
        mem[MEM_JAC_AGE] = 0.0
        mem[MEM_H_LU] = 0.0
        for j in range(3):
            mem[MEM_V1 + j] = valves[j]
    if not (mem[MEM_H_LU] > 0.0 and 1.0 / LU_H_RATIO <= h / mem[MEM_H_LU] <= LU_H_RATIO):
        for r in range(N_IMPLICIT):
            for c in range(N_IMPLICIT):
                lu[r, c] = -h * ROS_D * jac[r, c]
            lu[r, r] += 1.0
        if not _lu_factor(lu, piv):
            return TRIAL_NONFINITE, t, h
        mem[MEM_H_LU] = h
    rw = work[11:17]
    if not _ros_step(y, h, k1, valves, P, G, rw, lu, piv, ynew, aux):
        stats[2] += 2
        return TRIAL_EXPLICIT, t, h
    stats[2] += 2
    err = _error_norm(y, ynew, rw[4], loop.rtol, loop.atol_vec)
    if not (err <= 1.0):
        if not math.isfinite(err):
            h *= 0.1
        else:
            h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
        if mem[MEM_JAC_AGE] > 0.0:
            mem[MEM_JAC_OK] = 0.0  # renew a lagged Jacobian before retrying
        stats[1] += 1
        return TRIAL_REJECTED, t, h
    t_new = t1 if last else t + h
    for i in range(n):
        y[i] = ynew[i]
        k1[i] = rw[3][i]
    stats[0] += 1
    stats[3] += 1
    mem[MEM_JAC_AGE] += 1.0
    for i in CONTROLLED:
        if not math.isfinite(y[i]):
            return TRIAL_NONFINITE, t_new, h
    fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** (-1.0 / 3.0)))
    if not last:
        h *= fac
    else:
        h = max(h_prop, h * fac)
    return TRIAL_ACCEPTED, t_new, h


@njit(cache=True, nrt=False, inline="always")
def _stop_contact(y, ynew, f_new, length, karnopp):
    """Where an accepted explicit step from ``y`` to ``ynew`` leaves the piston.

    ``f_new`` is the derivative at ``ynew``; ``length`` the stroke [m]; ``karnopp`` the
    Karnopp friction law (``u_tanh`` = 0). Returns ``(hit, frac)``: ``frac`` > 0, the
    step overshot an end stop (or, with ``karnopp``, passed through zero speed) and
    is retried shortened to that fraction; else ``hit`` is 1 on the extended stop, -1
    on the retracted one, 2 stuck at zero speed, 0 none.
    """
    xn = ynew[Y_X]
    if xn > length + X_STOP_TOL and ynew[Y_V] > 0.0 and y[Y_X] < length - X_STOP_TOL:
        return 0, (length - y[Y_X]) / (xn - y[Y_X])
    if xn < -X_STOP_TOL and ynew[Y_V] < 0.0 and y[Y_X] > X_STOP_TOL:
        return 0, y[Y_X] / (y[Y_X] - xn)
    if xn >= length - X_STOP_TOL and ynew[Y_V] > 0.0:
        return 1, 0.0
    if xn <= X_STOP_TOL and ynew[Y_V] < 0.0:
        return -1, 0.0
    if karnopp and y[Y_V] != 0.0:
        # the velocity reaches zero within the stroke: shorten the step onto it, then
        # the stick state (rhs: static friction) holds the piston or lets it go on
        vo, vn = y[Y_V], ynew[Y_V]
        if vo * vn < 0.0 and abs(vn) > V_STICK_TOL:
            return 0, vo / (vo - vn)
        if vo * vn <= 0.0 or (abs(vn) <= V_STICK_TOL and vn * f_new[Y_V] < 0.0):
            return 2, 0.0
    return 0, 0.0


@njit(cache=True, nrt=False, inline="always")
def _accept_explicit(y, hit, keep_dense, valves, P, G, buf):
    """Take an accepted explicit step (``work[10]``) into ``y``, in place.

    Keeps the step's dense output (``keep_dense``), stops the piston on an end stop
    (``hit`` of :func:`_stop_contact`: inelastic, its kinetic energy booked as impact
    loss [J]) and sets ``work[0]`` to f of the new ``y``. Returns ``fresh``:
    ``work[0]`` and ``aux`` are f's at the returned ``y``.
    """
    work, aux, stats = buf.work, buf.aux, buf.stats
    mem = buf.implicit[3]
    length = G[G_L]
    k1 = work[0]
    ks = work[1:9]
    ynew = work[10]
    dense = work[17 : 17 + N_DENSE]
    n = y.shape[0]
    if keep_dense:
        for i in range(n):
            dense[0][i] = y[i]
            dense[1][i] = k1[i]
        for j in range(1, 7):
            for i in range(n):
                dense[1 + j][i] = ks[j][i]
    for i in range(n):
        y[i] = ynew[i]
    stats[0] += 1
    if hit != 0:
        y[Y_EIMPACT] += 0.5 * moving_mass(P, G) * y[Y_V] * y[Y_V]
        if hit != 2:
            y[Y_X] = length if hit > 0 else 0.0
        y[Y_V] = 0.0
        mem[MEM_JAC_OK] = 0.0  # the held state's Jacobian is made afresh
        rhs(y, valves, P, G, k1, aux)
        stats[2] += 1
    else:
        for i in range(n):
            k1[i] = ks[6][i]
    fresh = True  # k1 and aux are f(y)'s, unless x is clamped below
    if y[Y_X] > length:
        y[Y_X] = length
        fresh = False
    elif y[Y_X] < 0.0:
        y[Y_X] = 0.0
        fresh = False
    return fresh


@njit(cache=True, nrt=False, inline="always")
def step(y, t, t1, h, valves, P, G, loop, buf, keep_dense):
    """One accepted step of ``y`` (in place) from ``t`` towards ``t1``, with constant valves.

    ``loop`` is the run's :data:`~pipeline.model.kernel_args.LoopSettings` (tolerances,
    methods), ``buf`` its :data:`~pipeline.model.kernel_args.Buffers`: ``work`` row 0
    holds f(y) on entry and f of the new ``y`` on return; rows 17 to 17 + N_DENSE get
    an explicit step's dense output (:func:`dense_value`) if ``keep_dense``. Rejected
    trials are retried with a smaller step until one is accepted.

    While the piston is held at rest (:func:`held`: on an end stop, or stuck) and
    ``loop.implicit_at_rest``, the step is the Rosenbrock-W step (:func:`_ros_step`):
    there only the gas volumes move, and the small one at the stop relaxes through an
    open port in microseconds (stiff); in motion it is Bogacki-Shampine 3(2) with
    ``loop.order3``, else Dormand-Prince 5(4). An accepted explicit step that carries
    the piston onto an end stop (or, with the Karnopp law, to zero speed) ends on it.

    Returns
    -------
    t_new : float
        End of the step [s] (``t1`` exactly when the step reached it).
    h_next : float
        Proposed next step [s].
    status : int
        layout.STATUS_*.
    h_used : float
        Length of an accepted explicit step [s] (the dense output's ``h``); 0 for a
        Rosenbrock-W step, which keeps no dense output.
    fresh : bool
        ``work[0]`` and ``aux`` are those of :func:`rhs` at the returned ``y`` (its last
        evaluation), so the tick at ``t_new`` need not evaluate it again.
    """
    work, aux, stats = buf.work, buf.aux, buf.stats
    rtol, atol_vec, order3 = loop.rtol, loop.atol_vec, loop.order3
    karnopp = P[I_U_TANH] == 0.0
    expo = -1.0 / 3.0 if order3 else -0.2
    length = G[G_L]
    k1 = work[0]
    ks = work[1:9]
    ytmp = work[9]
    ynew = work[10]
    while True:
        if h < H_MIN:
            return t, h, STATUS_STEP_UNDERFLOW, 0.0, False
        last = False
        h_prop = h
        if t + h >= t1 - 1e-12:
            h = t1 - t
            last = True
        if loop.implicit_at_rest and held(y, k1):
            outcome, t_new, h = _implicit_trial(y, t, t1, h, last, h_prop, valves, P, G, loop, buf)
            if outcome == TRIAL_ACCEPTED:
                return t_new, h, STATUS_OK, 0.0, True
            if outcome == TRIAL_REJECTED:
                continue
            if outcome == TRIAL_NONFINITE:
                return t_new, h, STATUS_NONFINITE, 0.0, False
        if order3:
            _bs23_step(y, t, h, k1, valves, P, G, ks, ytmp, ynew, aux)
            stats[2] += 3
        else:
            _dp45_step(y, t, h, k1, valves, P, G, ks, ytmp, ynew, aux)
            stats[2] += 6
        err = _error_norm(y, ynew, ks[7], rtol, atol_vec)
        if not (err <= 1.0):
            if not math.isfinite(err):
                h *= 0.1
            else:
                h *= max(0.2, 0.9 * err**expo)
            stats[1] += 1
            continue
        # end stops: shorten the step onto the impact, then stop the piston (inelastic)
        hit, frac = _stop_contact(y, ynew, ks[6], length, karnopp)
        if frac > 0.0:
            h = h * max(min(frac, 0.999), 1e-3)
            stats[1] += 1
            continue
        h_used = h
        t_new = t1 if last else t + h
        fresh = _accept_explicit(y, hit, keep_dense, valves, P, G, buf)
        for i in CONTROLLED:
            if not math.isfinite(y[i]):
                return t_new, h, STATUS_NONFINITE, h_used, False
        fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err**expo))
        if not last:
            h *= fac
        else:
            h = max(h_prop, h * fac)  # a step cut at the boundary keeps its proposal
        return t_new, h, STATUS_OK, h_used, fresh


@njit(cache=True)
def _loop_settings(P, G, K, drive, opts):
    """What :func:`run_kernel` derives once per run from its arguments.

    Returns ``(G, drive, loop, bench)``: a copy of ``G`` with the supply-input and
    derived slots set (physics.set_derived), ``drive`` with a measured supply
    pressure taken back from the logged reading to the true one [Pa abs] (its gain
    and offset inverted), the :data:`~pipeline.model.kernel_args.LoopSettings` and the
    :data:`~pipeline.model.kernel_args.Bench`.
    """
    tk = drive.tk
    n_t = tk.shape[0]
    G = G.copy()  # the supply-input slots are written per tick
    gain = np.empty(4)
    offset = np.empty(4)  # zero offsets [Pa]
    for j in range(4):
        gain[j] = 1.0 + P[I_G_P0 + j]
        offset[j] = P[I_O_P0 + j]
    ps_in = drive.ps_in
    supply_input = ps_in.shape[0] == n_t
    if supply_input:  # the logged supply pressure, back to the true one
        ps_in = G[G_P_AMB] + (ps_in - G[G_P_AMB] - offset[3]) / gain[3]
    G[G_SUPPLY_INPUT] = 1.0 if supply_input else 0.0
    G[G_PS_SLOPE] = 0.0
    G[G_PE_GUESS] = 0.0  # the exhaust junction starts without a warm start
    G[G_PE_SLOPE] = 0.0
    set_derived(P, G)
    atol_vec = opts.atol * state_scale(G)
    rtol = opts.rtol
    p_amb = G[G_P_AMB]
    # Steps may span ticks (``span_ticks``; with a measured supply pressure only when it
    # is knotted, ``ps_knot``: the samples are linear within each tick, a knotted
    # boundary between its knots, where steps end): the state at a tick inside a step is
    # the step's dense output, and a valve switch the controller orders for a time
    # inside the step cuts the step there (the dense output's state). Otherwise every
    # tick ends a step.
    knotted = supply_input and drive.ps_knot.shape[0] == n_t
    span = opts.span_ticks and (knotted or not supply_input)
    # the Rosenbrock-W steps at the stops still end at every tick: their dense output is
    # of order 2 only (100 Pa off in chamber b's rise after a switch at rtol 1e-6), and
    # longer steps leave errors of ~30 Pa in the resting chamber that their error
    # estimate (passed through W^-1) does not see (docs/model.md, "Numerics")
    implicit_at_rest = opts.implicit_at_rest
    dense_w = DENSE_BS if opts.order3 else DENSE_P
    # a cut-off exhaust line this close to ambient is held there (physics.settle_exhaust_line):
    # the laminar band of its port, where the flow is linear in the pressure difference
    settle_p = max((1.0 - P[I_R_LAM]) * p_amb, SETTLE_FACTOR * (atol_vec[Y_PE] + rtol * p_amb))
    G[G_LINE_SETTLED] = 0.0
    settle = opts.settle_line
    tick = K[K_TICK] if K[K_TICK] > 0.0 else 1e-3
    loop = LoopSettings(
        rtol=rtol,
        atol_vec=atol_vec,
        h0=opts.h0,
        record_states=opts.record_states,
        stop_at_end=opts.stop_at_end,
        supply_input=supply_input,
        span=span,
        implicit_at_rest=implicit_at_rest,
        settle=settle,
        settle_p=settle_p,
        order3=opts.order3,
        dense_w=dense_w,
        tick=tick,
        knotted=knotted,
    )
    target = Target(
        setting=G[G_P_SET] - p_amb,
        p_crit=G[G_P_CRIT],
        recovery=G[G_RECOVERY] > 0.5,
        n_cycles=drive.n_cycles,
    )
    delays = np.array([P[I_D_V1], P[I_D_V2], P[I_D_V3]])
    bench = Bench(p_amb=p_amb, gain=gain, offset=offset, delays=delays, target=target)
    drive = Drive(
        tk=tk,
        mode=drive.mode,
        sched_t=drive.sched_t,
        sched_v=drive.sched_v,
        n_cycles=drive.n_cycles,
        ps_in=ps_in,
        ps_knot=drive.ps_knot,
    )
    return G, drive, loop, bench


@njit(cache=True, nogil=True)  # threads (dask) can run simulations in parallel
def run_kernel(P, G, K, drive, opts):
    """Simulate the rig on the tick grid ``drive.tk``.

    Parameters
    ----------
    P, G, K : ndarray
        Parameter, operating-point and controller vectors (layout.py).
    drive : Drive
        What drives the rig (kernel_args.Drive):

        - ``tk``: tick boundaries = output times [s], increasing;
        - ``mode``: 0 PREDICT (the bench controller runs), 1 REPLAY (``sched_t``/``sched_v``);
        - ``sched_t``: REPLAY, times of the valve events [s];
        - ``sched_v``: REPLAY, (n_events, 3) valve states after each event (1.0 energised);
        - ``n_cycles``: PREDICT, run exactly this many cycles; 0 applies the bench's stop rules;
        - ``ps_in``: measured supply pressure on ``tk`` [Pa abs], finite, or an empty
          array. Given, the supply line follows it (linear within a tick) instead of the
          regulator model: the measured boundary condition of REPLAY;
        - ``ps_knot`` (int64): with ``ps_in``, for each tick the first knot at or after it
          (an index into ``tk``; a knot is a tick k with ``ps_knot[k] == k``, the first
          and the last tick always), ``ps_in`` being linear between knots (a knotted
          boundary, :func:`pipeline.model.boundary.knotted_supply`). Steps then span the
          ticks between knots (with ``span_ticks``) and end at every knot. Empty:
          ``ps_in`` is linear within each tick only, and every tick ends a step.
    opts : KernelOptions
        Solver settings (kernel_args.KernelOptions):

        - ``rtol``, ``atol``: relative tolerance and absolute tolerance (times the state scale);
        - ``h0``: first trial step [s];
        - ``record_states``: also return the full state at every tick (else a 1-row array);
        - ``stop_at_end``: PREDICT, end the output when the bench's run ends (all valves
          off plus the tail); False fills the whole grid ``tk`` (valves off after the end);
        - ``span_ticks``: let a step span ticks (not with a ``ps_in`` without knots): the
          sensors and the controller read the step's dense output at the ticks inside
          it, and a valve switch ordered for a time inside the step cuts it there.
          False ends a step at every tick, as the bench's loop does;
        - ``settle_line``: hold the exhaust line at ambient pressure while it is cut off
          from chamber a and open to the silencer only, once near ambient
          (:func:`physics.settle_exhaust_line`); False leaves its pressure to the solver
          throughout;
        - ``order3``: the explicit step in motion is Bogacki-Shampine 3(2)
          (:func:`_bs23_step`, 3 right-hand sides per step) instead of Dormand-Prince
          5(4) (6);
        - ``implicit_at_rest``: the step while the piston is held at rest is the
          Rosenbrock-W step (:func:`_ros_step`) instead of the explicit one
          (:class:`pipeline.model.options.SolverOptions` weighs the choices).

    Returns
    -------
    out : ndarray
        (n_used, 11) signals in layout.SIGNAL_NAMES order.
    states : ndarray
        (n_used, n_state) states, if ``record_states``.
    n_used : int
        Rows filled (PREDICT ends after the bench's tail).
    status : int
        layout.STATUS_*.
    stats : ndarray
        accepted steps, rejected steps, rhs calls (Jacobian columns included),
        implicit steps (at the end stops), Jacobians.
    """
    G, drive, loop, bench = _loop_settings(P, G, K, drive, opts)
    n_t = drive.tk.shape[0]
    rec = Record(
        out=np.full((n_t, N_SIGNALS), np.nan),
        states=np.full((n_t if opts.record_states else 1, N_STATE), np.nan),
    )
    buf = Buffers(
        work=np.zeros((17 + N_DENSE, N_STATE)),
        implicit=implicit_memory(),
        aux=np.empty(N_AUX),
        stats=np.zeros(5, dtype=np.int64),
        ytick=np.empty(N_STATE),
        ftick=np.empty(N_STATE),
    )
    # commands and physical valve states
    cmd = np.zeros(3)
    if drive.mode == 1:
        if drive.sched_t.shape[0] > 0:
            for j in range(3):
                cmd[j] = drive.sched_v[0, j]
    else:
        cmd[2] = 1.0
    valves = Valves(cmd=cmd, phys=cmd.copy(), pend_t=np.full(3, np.inf), pend_v=np.zeros(3))
    y = initial_state(G, valves.phys[2] > 0.5, P[I_P_MAIN] + bench.p_amb)
    if loop.supply_input:
        y[Y_PS] = drive.ps_in[0]
        if valves.phys[2] > 0.5:
            y[Y_PB] = drive.ps_in[0]
    ctrl = controller_init(K)
    n_used, status = _tick_loop(P, G, K, drive, loop, bench, valves, ctrl, y, rec, buf)
    states = rec.states[: (n_used if opts.record_states else 1)]
    return rec.out[:n_used], states, n_used, status, buf.stats


@njit(cache=True, nrt=False, inline="always")
def _supply_at_tick(k, t, tc, drive, loop, y, G):
    """Set the measured supply pressure and its slope up to its next knot at tick ``k``
    (time ``t`` [s], the state's time ``tc``), where it is due: every tick of the samples
    (never spanning: every tick is at ``tc``), a knotted boundary's own knots (steps end
    at them, so each is at ``tc``). Returns True when it set ``y``'s supply pressure."""
    tk, ps_in, ps_knot = drive.tk, drive.ps_in, drive.ps_knot
    if not (loop.supply_input and (not loop.knotted or (ps_knot[k] == k and abs(t - tc) <= 1e-12))):
        return False
    y[Y_PS] = ps_in[k]
    if k + 1 < tk.shape[0]:
        e = ps_knot[k + 1] if loop.knotted else k + 1
        G[G_PS_SLOPE] = (ps_in[e] - ps_in[k]) / (tk[e] - t)
    return True


@njit(cache=True, nrt=False, inline="always")
def _record_tick(k, yk, P, aux, bench, loop, rec):
    """The sensors at tick ``k`` from the state ``yk`` and the right-hand side's ``aux``:
    the pressure sensors (gauge readings with their gain errors and zero offsets, as
    logged and as the controller sees them) [Pa abs], position [m], force [N] and flows
    [kg/s] into ``rec.out[k]``, the state into ``rec.states[k]`` if recorded."""
    if not P[I_V_E] > 0.0:  # quasi-steady exhaust line: its state is the junction's
        yk[Y_PE] = aux[AUX_P_E]
        yk[Y_TE] = aux[AUX_T_E]
    out = rec.out
    p_amb, gain, offset = bench.p_amb, bench.gain, bench.offset
    out[k, 0] = p_amb + gain[0] * (yk[Y_PA] - p_amb) + offset[0]
    out[k, 1] = p_amb + gain[1] * (yk[Y_PB] - p_amb) + offset[1]
    out[k, 2] = p_amb + gain[2] * (yk[Y_PT] - p_amb) + offset[2]
    out[k, 3] = p_amb + gain[3] * (yk[Y_PS] - p_amb) + offset[3]
    out[k, 4] = yk[Y_X]
    out[k, 5] = aux[AUX_FORCE]
    out[k, 6] = aux[AUX_Q_SUPPLY]
    out[k, 7] = aux[AUX_Q_TANK]
    if loop.record_states:
        for i in range(N_STATE):
            rec.states[k, i] = yk[i]


@njit(cache=True, nrt=False, inline="always")
def _reading(out_k, x, p_amb):
    """The controller's :data:`~pipeline.model.kernel_args.Reading` of one output row."""
    return Reading(
        x=x, pa_g=out_k[0] - p_amb, pb_g=out_k[1] - p_amb, ps_g=out_k[3] - p_amb, pt_g=out_k[2] - p_amb
    )  # fmt: skip


@njit(cache=True, nrt=False, inline="always")
def _replay_commands(t, drive, i_ev, cmd):
    """REPLAY: the logged valve events due by tick time ``t`` [s] into ``cmd``; returns
    the index of the next event."""
    while i_ev < drive.sched_t.shape[0] and drive.sched_t[i_ev] <= t + 1e-9:
        for j in range(3):
            cmd[j] = drive.sched_v[i_ev, j]
        i_ev += 1
    return i_ev


@njit(cache=True, nrt=False, inline="always")
def _order_switches(k, t, tk, bench, loop, valves, out, t_cut):
    """Log tick ``k``'s commands into ``out[k]`` and order each changed valve to switch
    after its dead time (a switch within 1 ns of a tick boundary falls on the boundary).
    Returns ``t_cut``, lowered to the earliest switch ordered [s]."""
    cmd, phys, pend_t, pend_v = valves.cmd, valves.phys, valves.pend_t, valves.pend_v
    delays = bench.delays
    n_t = tk.shape[0]
    tick = loop.tick
    for j in range(3):
        out[k, 8 + j] = cmd[j]
        if cmd[j] != (pend_v[j] if pend_t[j] < np.inf else phys[j]):
            pend_v[j] = cmd[j]
            pend_t[j] = t + delays[j]
            for kk in range(k, min(k + 1 + int(delays[j] / tick) + 1, n_t)):
                if abs(pend_t[j] - tk[kk]) < 1e-9:
                    pend_t[j] = tk[kk]
            t_cut = min(t_cut, pend_t[j])
    return t_cut


@njit(cache=True, nrt=False, inline="always")
def _switch_due(tc, valves):
    """The valves whose pending switch is due by ``tc`` [s] switch; True if one changed."""
    changed = False
    for j in range(3):
        if valves.pend_t[j] <= tc + 1e-12:
            if valves.pend_v[j] != valves.phys[j]:
                changed = True
            valves.phys[j] = valves.pend_v[j]
            valves.pend_t[j] = np.inf
    return changed


@njit(cache=True, nrt=False, nogil=True)
def _tick_loop(P, G, K, drive, loop, bench, valves, ctrl, y, rec, buf):
    """The tick loop of :func:`run_kernel`, on the arrays it allocated (compiled without
    numba's reference counts: ``jit_cache.njit(nrt=False)``). Fills ``rec``, ``buf``
    and ``valves`` in place; returns ``(n_used, status)``."""
    tk = drive.tk
    n_t = tk.shape[0]
    work, aux, stats, ytick, ftick = buf.work, buf.aux, buf.stats, buf.ytick, buf.ftick
    cmd, phys, pend_t = valves.cmd, valves.phys, valves.pend_t
    out = rec.out
    i_ev = 0
    h = loop.h0
    status = STATUS_OK
    n_used = n_t
    dense = work[17 : 17 + N_DENSE]
    k = 0  # the next tick to evaluate
    tc = tk[0]  # the time of y
    t_old = tc  # start and length of the last accepted step
    h_step = 0.0
    k1_ready = False
    # work[0] and aux are rhs's at (y, phys) from the last step's own last evaluation, so a
    # tick at the step's end need not evaluate it again (not with the quasi-steady
    # junction, V_e = 0, whose root-find starts from its last root: every call counts)
    fresh = False
    reuse = P[I_V_E] > 0.0
    ended = False
    while True:
        # the ticks up to tc (and up to the first switch ordered on the way)
        t_cut = np.inf
        for j in range(3):
            t_cut = min(t_cut, pend_t[j])
        while k < n_t and tk[k] <= tc + 1e-12 and tk[k] <= t_cut + 1e-12:
            t = tk[k]
            if _supply_at_tick(k, t, tc, drive, loop, y, G):
                fresh = False
            # sensors at the tick; at the state's own time the derivative is where the
            # next step starts from (work[0]; rhs leaves dE_impact/dt at its 0: impacts jump)
            if abs(t - tc) <= 1e-12:
                yk = y
                if not (fresh and reuse):
                    rhs(y, phys, P, G, work[0], aux)
                    fresh = True
                k1_ready = True
            else:  # inside the last (explicit) step
                yk = ytick
                fresh = False  # aux gets the tick's values
                dense_value(dense, h_step, (t - t_old) / h_step, ytick, G[G_L], loop.dense_w)
                if not sensor_outputs(ytick, P, G, aux):
                    rhs(ytick, phys, P, G, ftick, aux)
                    stats[2] += 1
            _record_tick(k, yk, P, aux, bench, loop, rec)
            # valve commands for the coming tick
            if drive.mode == 1:
                i_ev = _replay_commands(t, drive, i_ev, cmd)
            else:
                t_prev = tk[k - 1] if k > 0 else t
                reading = _reading(out[k], yk[Y_X], bench.p_amb)
                if controller_step(k, t, t_prev, reading, ctrl, cmd, K, bench.target) and (
                    loop.stop_at_end
                ):
                    n_used = k + 1
                    for j in range(3):
                        out[k, 8 + j] = cmd[j]
                    ended = True
                    break
            t_cut = _order_switches(k, t, tk, bench, loop, valves, out, t_cut)
            if k == n_t - 1:
                if drive.mode == 0 and loop.stop_at_end and ctrl.cs[CS_PHASE] != PH_STOP:
                    status = STATUS_MAX_DURATION
                ended = True
                break
            k += 1
        if ended:
            break
        if t_cut < tc - 1e-12:
            # a switch ordered inside the last step: the step ends there instead
            dense_value(dense, h_step, (t_cut - t_old) / h_step, y, G[G_L], loop.dense_w)
            tc = t_cut
            k1_ready = False
            fresh = False
        if _switch_due(tc, valves):  # the switches due now
            k1_ready = False
            fresh = False
        # a cut-off exhaust line near ambient is held there; one open again is let go
        if loop.settle and settle_exhaust_line(y, phys, P, G, loop.settle_p):
            k1_ready = False
            fresh = False
            buf.implicit[3][MEM_JAC_OK] = 0.0  # the line's equations changed
        # integrate: one step, up to the next switch (and the next tick unless spanning)
        if not k1_ready:
            rhs(y, phys, P, G, work[0], aux)
            stats[2] += 1
            k1_ready = True
            fresh = True
        span = loop.span
        if loop.knotted and span:
            t_next = tk[drive.ps_knot[k]]
        else:
            t_next = tk[n_t - 1] if span else tk[k]
        if span and loop.implicit_at_rest and held(y, work[0]):
            t_next = tk[k]
        for j in range(3):
            if pend_t[j] < t_next:
                t_next = pend_t[j]
        t_old = tc
        tc, h, st, h_step, fresh = step(y, tc, t_next, h, phys, P, G, loop, buf, span)
        if st != STATUS_OK:
            status = st
            n_used = k
            break
    return n_used, status
