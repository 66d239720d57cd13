"""Physics of the EER rig as small pure functions, compiled with numba.

Every function here is ``@njit(cache=True)`` and also callable as plain
Python through ``.py_func`` (see :mod:`pipeline.model.baseline`, which builds
an all-Python copy of this module for the solve_ivp baseline), so there is one
physics. Equations and their deviations from Yu et al. 2021 are in
``docs/model.md``; the equation numbers below are the paper's.

Units: SI, absolute pressures [Pa], temperatures [K], mass flows [kg/s].
"""

from __future__ import annotations

import math

from pipeline.constants import RHO_ANR, T_ANR
from pipeline.model.jit_cache import njit  # numba.njit, cached per model-source hash
from pipeline.model.kernel_args import Flows
from pipeline.model.layout import (
    G_A_A,
    G_A_B,
    G_A_R,
    G_D,
    G_L,
    G_LINE_SETTLED,
    G_M,
    G_NZ_B,
    G_NZ_CHOKED,
    G_NZ_LAMINAR,
    G_NZ_SUBSONIC,
    G_P_AMB,
    G_P_SET,
    G_PE_GUESS,
    G_PS_SLOPE,
    G_S_T,
    G_SUPPLY_INPUT,
    G_T_AMB,
    G_V_T,
    I_A0,
    I_A_MAIN,
    I_B0,
    I_BETA,
    I_C0,
    I_DELTA,
    I_DP_REG,
    I_F_C,
    I_F_S,
    I_FLOW_MODEL,
    I_H_A,
    I_H_B,
    I_H_E,
    I_H_S,
    I_H_T,
    I_ISOTHERMAL,
    I_K_ST,
    I_KAPPA,
    I_M_P,
    I_MU,
    I_P_BAND,
    I_P_CRACK,
    I_P_MAIN,
    I_R,
    I_R_LAM,
    I_REGULATOR,
    I_S_E,
    I_S_S,
    I_TAU_QS,
    I_TAU_QT,
    I_U_E,
    I_U_S,
    I_U_TANH,
    I_V0_A,
    I_V0_B,
    I_V_E,
    I_V_S,
    I_V_U,
    PATH_AE,
    PATH_BO,
    PATH_EA,
    PATH_EO,
    PATH_ET,
    PATH_REG,
    PATH_SA,
    PATH_SB,
    Y_EFRIC,
    Y_HSUP,
    Y_HVENT,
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
    Y_QS_MEAS,
    Y_QT_MEAS,
    Y_QWALL,
    Y_TA,
    Y_TB,
    Y_TE,
    Y_TS,
    Y_TT,
    Y_V,
    Y_WGAS,
    Y_X,
)

#: ISO 6358 reference state: density [kg/m^3] and temperature [K] (ANR, ISO 8778;
#: pipeline.constants, frozen into the compiled code)
RHO0 = RHO_ANR
T0 = T_ANR

#: aux vector written by :func:`rhs` (outputs of the sensors and flows)
AUX_Q_SUPPLY = 0  # supply flow sensor: regulator -> supply line, lagged [kg/s]
AUX_Q_TANK = 1  # tank flow sensor: check valve -> tank, lagged [kg/s]
AUX_FORCE = 2  # force sensor [N]
AUX_F_PNEU = 3  # pneumatic force on the piston [N]
AUX_F_FRIC = 4  # friction force [N]
AUX_ACC = 5  # piston acceleration [m/s^2]
AUX_Q_REG = 6  # regulator mass flow itself (before the sensor's lag) [kg/s]
AUX_Q_ET = 7  # check-valve mass flow itself [kg/s]
AUX_P_E = 8  # exhaust-line pressure [Pa abs] (the junction's when quasi-steady)
AUX_T_E = 9  # exhaust-line temperature [K] (the junction's when quasi-steady)
N_AUX = 10

#: quasi-steady exhaust junction (V_e = 0): the root find stops when the flow balance
#: is met to this fraction of the through-flow (plus JUNCTION_QTOL) or the bracket is
#: this fraction of the upstream pressure wide [-]
JUNCTION_RTOL = 1e-13
#: absolute floor of the junction's flow-balance tolerance [kg/s]
JUNCTION_QTOL = 1e-16
#: iteration limit of the junction's root find (bisection-safeguarded secant)
JUNCTION_MAXIT = 80


@njit(cache=True, nrt=False)
def specific_heat_p(kappa, r_gas):
    """Specific heat at constant pressure c_p = kappa R / (kappa - 1) [J/(kg K)]."""
    return kappa * r_gas / (kappa - 1.0)


@njit(cache=True, nrt=False)
def critical_ratio(kappa):
    """Critical pressure ratio of an ideal nozzle, (2/(kappa+1))^(kappa/(kappa-1)) [-]."""
    return (2.0 / (kappa + 1.0)) ** (kappa / (kappa - 1.0))


@njit(cache=True, nrt=False)
def nozzle_constants(kappa, r_gas, r_lam):
    """Constants of the ideal nozzle (the kernel computes them once per run, set_derived).

    Parameters
    ----------
    kappa, r_gas : float
        Ratio of specific heats [-] and gas constant [J/(kg K)].
    r_lam : float
        Pressure ratio where the laminar band begins [-] (``r_lam`` of the parameters).

    Returns
    -------
    (float, float, float, float)
        Critical pressure ratio b [-]; the choked flow per unit area, p_h and
        1/sqrt(T_h), (2/(kappa+1))^(1/(kappa-1)) sqrt(2 kappa/(R (kappa+1)))
        [sqrt(K) s/m]; the subsonic coefficient sqrt(2 kappa/(R (kappa-1))) [same];
        the subsonic root at ``r_lam``, sqrt(r_lam^(2/kappa) - r_lam^((kappa+1)/kappa))
        [-], on which the laminar band's linear flow ends (two powers a call saved:
        at the end stops nearly every flow is in that band).
    """
    return (
        critical_ratio(kappa),
        (2.0 / (kappa + 1.0)) ** (1.0 / (kappa - 1.0))
        * math.sqrt(2.0 * kappa / (r_gas * (kappa + 1.0))),
        math.sqrt(2.0 * kappa / (r_gas * (kappa - 1.0))),
        math.sqrt(max(r_lam ** (2.0 / kappa) - r_lam ** ((kappa + 1.0) / kappa), 0.0)),
    )


@njit(cache=True, nrt=False)
def nozzle_flow(p_h, t_h, p_l, area, kappa, r_gas, r_lam):
    """Mass flow through an ideal nozzle, Eq. 1 with its square root restored.

    Parameters
    ----------
    p_h, p_l : float
        Upstream and downstream pressure, absolute [Pa]; requires ``p_h >= p_l``.
    t_h : float
        Upstream temperature [K].
    area : float
        Effective area A_e [m^2].
    kappa, r_gas : float
        Ratio of specific heats [-] and gas constant [J/(kg K)].
    r_lam : float
        Pressure ratio above which the flow is taken linear in (1 - p_l/p_h)
        (laminar regularisation, keeps dq/dp finite at equal pressures) [-].

    Returns
    -------
    float
        Mass flow from the high to the low side [kg/s] (>= 0).
    """
    return nozzle_flow_nz(
        p_h, t_h, p_l, area, kappa, r_lam, nozzle_constants(kappa, r_gas, r_lam)
    )


@njit(cache=True, nrt=False)
def nozzle_flow_nz(p_h, t_h, p_l, area, kappa, r_lam, nz):
    """:func:`nozzle_flow` with its constants ``nz`` (:func:`nozzle_constants`) given."""
    if not t_h > 0.0:
        return math.nan  # a trial state with no physical meaning: the step is rejected
    if p_h <= 0.0 or area <= 0.0:
        return 0.0
    r = p_l / p_h
    if r >= 1.0:
        return 0.0
    b, d, bb, lam = nz
    scale = area * p_h / math.sqrt(t_h)
    if r <= b:
        return scale * d
    if r > r_lam and r_lam > b:
        return scale * bb * lam * (1.0 - r) / (1.0 - r_lam)
    q = r ** (1.0 / kappa)
    f = q * (q - r)  # r^(2/kappa) - r^((kappa+1)/kappa)
    return scale * bb * math.sqrt(max(f, 0.0))


@njit(cache=True, nrt=False)
def iso6358_flow(p_h, t_h, p_l, conductance, b, r_lam):
    """Mass flow by ISO 6358 (sonic conductance C, critical ratio b).

    q = C rho0 p_h sqrt(T0/T_h) for p_l/p_h <= b, times
    sqrt(1 - ((r - b)/(1 - b))^2) above it; linear in (1 - r) above ``r_lam``.

    Parameters
    ----------
    p_h, p_l : float
        Upstream and downstream pressure, absolute [Pa]; ``p_h >= p_l``.
    t_h : float
        Upstream temperature [K].
    conductance : float
        Sonic conductance C [m^3/(s Pa)] (1 dm^3/(s bar) = 1e-8 m^3/(s Pa)).
    b : float
        Critical pressure ratio [-], 0 <= b < 1.
    r_lam : float
        Laminar regularisation ratio [-] (see :func:`nozzle_flow`).

    Returns
    -------
    float
        Mass flow [kg/s] (>= 0).
    """
    if not t_h > 0.0:
        return math.nan  # a trial state with no physical meaning: the step is rejected
    if p_h <= 0.0 or conductance <= 0.0:
        return 0.0
    r = p_l / p_h
    if r >= 1.0:
        return 0.0
    scale = conductance * RHO0 * p_h * math.sqrt(T0 / t_h)
    if r <= b:
        return scale
    if r > r_lam and r_lam > b:
        s = (r_lam - b) / (1.0 - b)
        return scale * math.sqrt(max(1.0 - s * s, 0.0)) * (1.0 - r) / (1.0 - r_lam)
    s = (r - b) / (1.0 - b)
    return scale * math.sqrt(max(1.0 - s * s, 0.0))


@njit(cache=True, nrt=False)
def path_flow(p1, t1, p2, t2, path, P, nz):
    """Signed mass flow from side 1 to side 2 through one flow path.

    Parameters
    ----------
    p1, p2 : float
        Pressures on both sides, absolute [Pa].
    t1, t2 : float
        Temperatures on both sides [K]; the upstream one is used.
    path : int
        Path index (layout.PATH_*), selects A_e / C / b of that path.
    P : ndarray
        Parameter vector (layout.PARAM_NAMES order).
    nz : tuple
        :func:`nozzle_constants` of ``P``'s kappa and R.

    Returns
    -------
    float
        Mass flow 1 -> 2 [kg/s], negative when the air flows 2 -> 1.
    """
    iso = P[I_FLOW_MODEL] > 0.5
    if p1 >= p2:
        if iso:
            return iso6358_flow(p1, t1, p2, P[I_C0 + path], P[I_B0 + path], P[I_R_LAM])
        return nozzle_flow_nz(p1, t1, p2, P[I_A0 + path], P[I_KAPPA], P[I_R_LAM], nz)
    if iso:
        return -iso6358_flow(p2, t2, p1, P[I_C0 + path], P[I_B0 + path], P[I_R_LAM])
    return -nozzle_flow_nz(p2, t2, p1, P[I_A0 + path], P[I_KAPPA], P[I_R_LAM], nz)


@njit(cache=True, nrt=False)
def forward_flow_slopes(p_h, t_h, p_l, path, P, nz):
    """Flow from the high to the low side of one path and its pressure derivatives.

    The same flow as :func:`path_flow` for ``p_h >= p_l`` (nozzle or ISO 6358 form,
    laminar regularisation included), with its partial derivatives, used by the
    Newton iteration of the exhaust junction.

    Parameters
    ----------
    p_h, p_l : float
        Upstream and downstream pressure, absolute [Pa], ``p_h >= p_l``.
    t_h : float
        Upstream temperature [K].
    path : int
        Path index (layout.PATH_*).
    P : ndarray
        Parameter vector.
    nz : tuple
        :func:`nozzle_constants`.

    Returns
    -------
    (float, float, float)
        q [kg/s], dq/dp_h and dq/dp_l [kg/(s Pa)].
    """
    if p_h <= 0.0 or not p_l < p_h:
        return 0.0, 0.0, 0.0
    r = p_l / p_h
    r_lam = P[I_R_LAM]
    if P[I_FLOW_MODEL] > 0.5:
        b = P[I_B0 + path]
        coef = P[I_C0 + path] * RHO0 * math.sqrt(T0 / t_h)
        if coef <= 0.0:
            return 0.0, 0.0, 0.0
        if r <= b:
            return coef * p_h, coef, 0.0
        if r > r_lam and r_lam > b:
            s = (r_lam - b) / (1.0 - b)
            c = coef * math.sqrt(max(1.0 - s * s, 0.0)) / (1.0 - r_lam)
            return c * (p_h - p_l), c, -c
        s = (r - b) / (1.0 - b)
        phi = math.sqrt(max(1.0 - s * s, 1e-300))
        dphi = -s / ((1.0 - b) * phi)
    else:
        area = P[I_A0 + path]
        if area <= 0.0:
            return 0.0, 0.0, 0.0
        b, d, bb, lam = nz
        kappa = P[I_KAPPA]
        coef = area / math.sqrt(t_h)
        if r <= b:
            return coef * p_h * d, coef * d, 0.0
        if r > r_lam and r_lam > b:
            c = coef * bb * lam / (1.0 - r_lam)
            return c * (p_h - p_l), c, -c
        q1 = r ** (1.0 / kappa)
        f = q1 * (q1 - r)
        sf = math.sqrt(max(f, 1e-300))
        phi = bb * sf
        # f'(r) = (2/kappa) r^(2/kappa - 1) - ((kappa + 1)/kappa) r^(1/kappa)
        df = (2.0 / kappa) * q1 * q1 / r - ((kappa + 1.0) / kappa) * q1
        dphi = bb * df / (2.0 * sf)
    return coef * p_h * phi, coef * (phi - r * dphi), coef * dphi


@njit(cache=True, nrt=False)
def friction(u, f_s, f_c, beta, mu, u_s, delta, u_e, u_tanh):
    """Friction force of the cylinder, Eq. 10 made continuous and smooth [N].

    Below the critical velocity ``u_e``: Stribeck curve
    f_c + (f_s - f_c) exp(-(|u|/u_s)^delta) + beta |u|; above it the curve goes
    on with slope ``mu`` (continuous at u_e). The sign function is replaced by
    tanh(u/u_tanh); with ``u_tanh`` = 0 it is the exact sign, and the kernel's stick
    state (:func:`static_friction`) takes over at u = 0.

    Parameters
    ----------
    u : float
        Piston velocity [m/s].
    f_s, f_c : float
        Static (break-away) and Coulomb friction [N].
    beta, mu : float
        Viscous coefficients below and above u_e [N s/m].
    u_s, u_e, u_tanh : float
        Stribeck, critical and smoothing velocities [m/s].
    delta : float
        Stribeck exponent [-].

    Returns
    -------
    float
        Friction force, same sign as ``u`` [N].
    """
    au = abs(u)
    ur = min(au, u_e) / u_s
    stribeck = math.exp(-(ur if delta == 1.0 else ur**delta))
    mag = f_c + (f_s - f_c) * stribeck + beta * min(au, u_e) + mu * max(au - u_e, 0.0)
    if u_tanh == 0.0:  # exact sign (Karnopp kernel: u = 0 is the stick state)
        return mag if u > 0.0 else (-mag if u < 0.0 else 0.0)
    return mag * math.tanh(u / u_tanh)


@njit(cache=True, nrt=False)
def static_friction(f_app, x, length, f_s):
    """Friction force of a piston at rest (u = 0) under the applied force ``f_app`` [N].

    The stick state of the Karnopp-style friction law (``u_tanh`` = 0, docs/model.md
    "Friction"): at rest the friction balances the applied (pneumatic) force up to the
    break-away force ``f_s``, so the piston stays still; above it the piston breaks
    away against ``f_s``. Resting on an end stop with the force pushing into it, the
    stop carries the whole force and the friction is 0 (the force sensor then reads
    the pneumatic force, as measured).

    Parameters
    ----------
    f_app : float
        Applied force on the piston, positive towards x = L [N].
    x, length : float
        Piston position and stroke [m].
    f_s : float
        Static (break-away) friction force [N].

    Returns
    -------
    float
        Friction force, positive towards x = 0 [N]: the acceleration is
        (f_app - friction) / mass.
    """
    if (x >= length and f_app > 0.0) or (x <= 0.0 and f_app < 0.0):
        return 0.0
    if abs(f_app) <= f_s:
        return f_app
    return f_s if f_app > 0.0 else -f_s


@njit(cache=True, nrt=False)
def moving_mass(P, G):
    """Mass the piston equation accelerates: the load M plus piston and rod m_p [kg]."""
    return G[G_M] + P[I_M_P]


@njit(cache=True, nrt=False)
def regulator_flows(p_u, ps, ts, p_sp, P, G, nz):
    """Proportional regulator fed by a receiver (regulator model 1).

    The regulator's valve opens in proportion to the droop of the supply line below
    its set point, fully open (area A_reg) ``p_band`` below it; above the set point it
    relieves to ambient the same way. Its inlet is a receiver at ``p_u``, refilled from
    the main (gauge ``p_main``) through ``A_main``. The steady droop grows with the
    flow and, once the receiver is drawn down towards the setting, sharply.

    Parameters
    ----------
    p_u : float
        Receiver pressure, absolute [Pa].
    ps, ts : float
        Supply-line pressure, absolute [Pa], and temperature [K].
    p_sp : float
        Set point, absolute [Pa].
    P, G : ndarray
        Parameter and operating-point vectors.
    nz : tuple
        :func:`nozzle_constants`.

    Returns
    -------
    (float, float)
        Regulator mass flow into the supply line (negative: relieving) [kg/s];
        mass flow from the main into the receiver [kg/s].
    """
    t_amb = G[G_T_AMB]
    band = max(P[I_P_BAND], 1.0)
    if ps < p_sp:
        opening = min((p_sp - ps) / band, 1.0)
        q_reg = opening * max(path_flow(p_u, t_amb, ps, ts, PATH_REG, P, nz), 0.0)
    else:
        opening = min((ps - p_sp) / band, 1.0)
        q_reg = -opening * path_flow(ps, ts, G[G_P_AMB], t_amb, PATH_REG, P, nz)
    p_main = P[I_P_MAIN] + G[G_P_AMB]
    q_main = 0.0
    if p_main > p_u:
        q_main = nozzle_flow_nz(p_main, t_amb, p_u, P[I_A_MAIN], P[I_KAPPA], P[I_R_LAM], nz)
    return q_reg, q_main


@njit(cache=True, nrt=False)
def boundary_inflow(dp_dt, p, temp, vol, h_out, q_out, heat, t_in, r_gas, kappa, isothermal):
    """Inflow that makes a volume follow an imposed pressure (the measured supply line).

    From the energy balance (c_v/R) V dp/dt = H_in - H_out + Q with H_in = c_p T_in q_in
    for an inflow (``c_p T q_in`` for an outflow), or from the mass balance when
    isothermal; the temperature then follows from :func:`gas_rates`.

    Parameters
    ----------
    dp_dt : float
        Imposed pressure rate [Pa/s].
    p, temp, vol : float
        Pressure [Pa abs], temperature [K], volume [m^3] of the line.
    h_out, q_out : float
        Enthalpy [W] and mass [kg/s] flows out to the consumers.
    heat : float
        Wall heat flow into the gas [W].
    t_in : float
        Temperature of the inflowing air [K] (the regulator's, ambient).
    r_gas, kappa : float
        Gas constant [J/(kg K)], ratio of specific heats [-].
    isothermal : bool
        Isothermal volumes.

    Returns
    -------
    (float, float)
        Mass inflow [kg/s] (negative: relieving) and its enthalpy flow [W].
    """
    c_p = specific_heat_p(kappa, r_gas)
    if isothermal:
        q_in = vol * dp_dt / (r_gas * temp) + q_out
        return q_in, c_p * (t_in if q_in > 0.0 else temp) * q_in
    h_in = vol * dp_dt / (kappa - 1.0) + h_out - heat
    return h_in / (c_p * (t_in if h_in > 0.0 else temp)), h_in


@njit(cache=True, nrt=False)
def junction_temperature(q_in, t_in, wall, c_p, t_amb):
    """Temperature of the air leaving a zero-volume junction, from its energy balance [K].

    c_p T_in q_in + h S (T_amb - T) = c_p T q_out with q_out = q_in (no storage), so
    T = (c_p T_in q_in + h S T_amb) / (c_p q_in + h S).

    Parameters
    ----------
    q_in : float
        Mass flow into the junction [kg/s] (>= 0).
    t_in : float
        Temperature of the inflowing air [K].
    wall : float
        Wall conductance h S of the junction [W/K].
    c_p : float
        Specific heat at constant pressure [J/(kg K)].
    t_amb : float
        Wall (ambient) temperature [K].
    """
    den = c_p * q_in + wall
    if den > 0.0:
        return (c_p * t_in * q_in + wall * t_amb) / den
    return t_amb  # no flow, no wall: zero mass, the value does not enter any balance


@njit(cache=True, nrt=False)
def series_balance(p, p_h, t_h, p_l, crack, path_in, path_out, wall, c_p, t_amb, P, nz):
    """Flow balance of a zero-volume junction between two restrictions in series.

    Parameters
    ----------
    p : float
        Junction pressure [Pa abs], p_l + crack <= p <= p_h.
    p_h, t_h : float
        Upstream pressure [Pa abs] and temperature [K].
    p_l : float
        Downstream pressure [Pa abs].
    crack : float
        Cracking pressure of a check valve in the outflow path [Pa] (0: none).
    path_in, path_out : int
        Flow paths into and out of the junction (layout.PATH_*).
    wall, c_p, t_amb : float
        h S [W/K], c_p [J/(kg K)], ambient temperature [K] (:func:`junction_temperature`).
    P, nz : ndarray, tuple
        Parameter vector and nozzle constants.

    Returns
    -------
    (float, float, float, float)
        q_in - q_out [kg/s] (decreasing in p), its derivative in p at the junction
        temperature held [kg/(s Pa)], q_in [kg/s], junction temperature [K].
    """
    q_in, _, dqin = forward_flow_slopes(p_h, t_h, p, path_in, P, nz)
    t_j = junction_temperature(q_in, t_h, wall, c_p, t_amb)
    q_out = 0.0
    dqout = 0.0
    if p - crack > p_l:
        q_out, dqout, _ = forward_flow_slopes(p - crack, t_j, p_l, path_out, P, nz)
    return q_in - q_out, dqin - dqout, q_in, t_j


@njit(cache=True, nrt=False)
def series_junction(p_h, t_h, p_l, crack, path_in, path_out, wall, c_p, t_amb, P, G, nz):
    """Pressure of a zero-volume junction between two restrictions: q_in(p) = q_out(p).

    Newton's method on the monotone balance of :func:`series_balance` in
    [p_l + crack, p_h], safeguarded by bisection of the bracket it keeps, warm-started
    from the last root (G slot ``pe_guess``, updated here). Converged to JUNCTION_RTOL
    of the through-flow; the same q flows in and out, so mass and energy are conserved
    exactly whatever the residual.

    Returns
    -------
    (float, float, float)
        Junction pressure [Pa abs], through-flow [kg/s] (>= 0), temperature [K].
    """
    lo = p_l + crack
    hi = p_h
    tol_p = JUNCTION_RTOL * p_h
    p0 = G[G_PE_GUESS]
    if not (lo < p0 < hi):
        p0 = 0.5 * (lo + hi)
    f0, df0, q0, t0 = series_balance(
        p0, p_h, t_h, p_l, crack, path_in, path_out, wall, c_p, t_amb, P, nz
    )
    for _ in range(JUNCTION_MAXIT):
        if abs(f0) <= JUNCTION_RTOL * q0 + JUNCTION_QTOL or hi - lo <= tol_p:
            break
        if f0 > 0.0:
            lo = p0
        else:
            hi = p0
        p1 = p0 - f0 / df0 if df0 < 0.0 else 0.5 * (lo + hi)
        if not (lo < p1 < hi):
            p1 = 0.5 * (lo + hi)
        p0 = p1
        f0, df0, q0, t0 = series_balance(
            p0, p_h, t_h, p_l, crack, path_in, path_out, wall, c_p, t_amb, P, nz
        )
    G[G_PE_GUESS] = p0
    return p0, q0, t0


@njit(cache=True, nrt=False)
def exhaust_junction(pa, ta, pt, valves, P, G, nz, c_p):
    """The exhaust line as a quasi-steady junction (V_e = 0): its pressure and flows.

    The line between Val2's exhaust port, Val1 and the check valve stores no air: the
    flow from chamber a (through the meter-out restrictor, or back through its check)
    equals the flow to the tank (through the check valve) or to the silencer, and its
    energy balance gives the temperature (:func:`junction_temperature`).

    Parameters
    ----------
    pa, ta : float
        Chamber a pressure [Pa abs] and temperature [K].
    pt : float
        Tank pressure [Pa abs].
    valves : ndarray
        Physical valve states val1..3.
    P, G : ndarray
        Parameter and operating-point vectors (G's warm-start slots are updated).
    nz : tuple
        Nozzle constants.
    c_p : float
        Specific heat at constant pressure [J/(kg K)].

    Returns
    -------
    (float, float, float, float, float)
        p_e [Pa abs], T_e [K], q_ae (a -> line, negative back into a), q_et (line ->
        tank), q_eo (line -> silencer, negative from it) [kg/s].
    """
    p_amb = G[G_P_AMB]
    t_amb = G[G_T_AMB]
    wall = P[I_H_E] * P[I_S_E]
    crack = P[I_P_CRACK]
    if valves[1] > 0.5:  # Val2 feeds chamber a: the line is cut off from it
        if valves[0] > 0.5:
            pe = G[G_PE_GUESS] if G[G_PE_GUESS] > 0.0 else pt + crack
            return min(pe, pt + crack), t_amb, 0.0, 0.0, 0.0  # trapped, zero mass
        return p_amb, t_amb, 0.0, 0.0, 0.0
    if valves[0] > 0.5:
        if pa <= pt + crack:  # the check valve holds: the line is at p_a, no flow
            return pa, t_amb, 0.0, 0.0, 0.0
        pe, q, te = series_junction(pa, ta, pt, crack, PATH_AE, PATH_ET, wall, c_p, t_amb, P, G, nz)
        return pe, te, q, q, 0.0
    if pa > p_amb:
        pe, q, te = series_junction(
            pa, ta, p_amb, 0.0, PATH_AE, PATH_EO, wall, c_p, t_amb, P, G, nz
        )
        return pe, te, q, 0.0, q
    if pa < p_amb:  # chamber a below ambient: air in from the silencer, through the check
        pe, q, te = series_junction(
            p_amb, t_amb, pa, 0.0, PATH_EO, PATH_EA, wall, c_p, t_amb, P, G, nz
        )
        return pe, te, -q, 0.0, -q
    return pa, t_amb, 0.0, 0.0, 0.0


@njit(cache=True, nrt=False)
def gas_rates(p, temp, vol, dvol, dm, dh, heat, r_gas, kappa, isothermal):
    """Pressure and temperature rates of a gas volume (Eqs. 4-8, 11).

    Energy balance of an open volume of ideal gas, U = c_v p V / R:
    dU/dt = H_in - c_p T q_out + Q - p dV/dt; with the state equation (Eq. 8).

    Parameters
    ----------
    p : float
        Pressure, absolute [Pa].
    temp : float
        Temperature [K].
    vol, dvol : float
        Volume [m^3] and its rate [m^3/s].
    dm : float
        Net mass flow into the volume [kg/s].
    dh : float
        Net enthalpy flow into the volume [W]: c_p T_upstream for every
        inflow, minus c_p T for every outflow.
    heat : float
        Wall heat flow into the gas, h S (T_amb - T) [W].
    r_gas, kappa : float
        Gas constant [J/(kg K)] and ratio of specific heats [-].
    isothermal : bool
        If true, T is held (dT/dt = 0) and dp/dt = (R T dm - p dV)/V.

    Returns
    -------
    (float, float)
        dp/dt [Pa/s], dT/dt [K/s].
    """
    inv_v = 1.0 / vol
    if isothermal:
        return (r_gas * temp * dm - p * dvol) * inv_v, 0.0
    du = dh + heat - p * dvol
    dp = ((kappa - 1.0) * du - p * dvol) * inv_v  # R/c_v = kappa - 1
    # dT/dt = T (dp/p + dV/V - dm/m) with m = p V / (R T)
    dtemp = temp * ((dp - r_gas * temp * dm * inv_v) / p + dvol * inv_v)
    return dp, dtemp


@njit(cache=True, nrt=False)
def chamber_volumes(x, P, G):
    """Volumes of chambers a and b with their dead volumes [m^3]."""
    return P[I_V0_A] + G[G_A_A] * x, P[I_V0_B] + G[G_A_B] * (G[G_L] - x)


@njit(cache=True, nrt=False)
def tank_wall_area(v_t, k_st):
    """Inner wall area of the tank, S_t = k_St V_t^(2/3) [m^2]."""
    return k_st * v_t ** (2.0 / 3.0)


@njit(cache=True, nrt=False)
def set_derived(P, G):
    """Write the run's constants derived from the parameters into ``G`` (in place).

    The nozzle constants (:func:`nozzle_constants`) and the tank wall area
    (:func:`tank_wall_area`) do not change within a run; the kernel sets them once so
    that :func:`rhs` does not recompute them at every call (G_NZ_B > 0 marks them set).
    """
    G[G_NZ_B], G[G_NZ_CHOKED], G[G_NZ_SUBSONIC], G[G_NZ_LAMINAR] = nozzle_constants(
        P[I_KAPPA], P[I_R], P[I_R_LAM]
    )
    G[G_S_T] = tank_wall_area(G[G_V_T], P[I_K_ST])


@njit(cache=True, nrt=False)
def sensor_lag(q, q_meas, tau, dy, index):
    """First-order sensor lag: writes d(q_meas)/dt into ``dy[index]``, returns the reading.

    Parameters
    ----------
    q : float
        True flow [kg/s].
    q_meas : float
        Lag state [kg/s].
    tau : float
        Time constant [s]; 0 means an ideal sensor (reads ``q``).
    """
    if tau > 0.0:
        dy[index] = (q - q_meas) / tau
        return q_meas
    dy[index] = 0.0
    return q


@njit(cache=True, nrt=False, inline="always")  # inlined into rhs: a call costs rhs 12 %
def piston_forces(y, P, G, aux):
    """Pneumatic and friction forces on the piston [N] and its acceleration [m/s^2].

    Eq. 9 with the end stops, which hold the piston while the net force pushes it into
    them, and the friction law (:func:`friction`; :func:`static_friction` at rest with
    the Karnopp law). Writes them, and the force sensor's reading, into ``aux``
    (force, F_pneu, F_fric, acceleration); returns ``(f_pneu, f_fric, acc)``.
    """
    x = y[Y_X]
    v = y[Y_V]
    length = G[G_L]
    f_pneu = y[Y_PA] * G[G_A_A] - y[Y_PB] * G[G_A_B] - G[G_P_AMB] * G[G_A_R]
    if v == 0.0 and P[I_U_TANH] == 0.0:
        f_fric = static_friction(f_pneu, x, length, P[I_F_S])
    else:
        f_fric = friction(
            v, P[I_F_S], P[I_F_C], P[I_BETA], P[I_MU], P[I_U_S], P[I_DELTA], P[I_U_E], P[I_U_TANH]
        )
    acc = (f_pneu - f_fric) / moving_mass(P, G)
    if x >= length and v >= 0.0 and acc > 0.0:
        acc = 0.0
    elif x <= 0.0 and v <= 0.0 and acc < 0.0:
        acc = 0.0
    # the force sensor sits between the rod and the load: it carries what the rod
    # transmits to the load, M a plus the stop reaction (the stops act on the load side);
    # the piston and rod's own m_p a stays on the cylinder side
    aux[AUX_FORCE] = f_pneu - f_fric - P[I_M_P] * acc
    aux[AUX_F_PNEU] = f_pneu
    aux[AUX_F_FRIC] = f_fric
    aux[AUX_ACC] = acc
    return f_pneu, f_fric, acc


@njit(cache=True, nrt=False)
def sensor_outputs(y, P, G, aux):
    """The tick outputs of :func:`rhs` that need no flow: force and the lagged flow sensors.

    Writes ``aux``'s force, F_pneu, F_fric, acceleration, q_supply and q_tank (the two
    flow sensors' lag states) and returns True, when both flow sensors have a lag
    (``tau_qs``, ``tau_qt`` > 0) and the exhaust line is a volume (``V_e`` > 0);
    otherwise writes nothing and returns False (the caller evaluates :func:`rhs`).
    The same functions as :func:`rhs`'s give the same values.
    """
    if not (P[I_TAU_QS] > 0.0 and P[I_TAU_QT] > 0.0 and P[I_V_E] > 0.0):
        return False
    piston_forces(y, P, G, aux)
    aux[AUX_Q_SUPPLY] = y[Y_QS_MEAS]
    aux[AUX_Q_TANK] = y[Y_QT_MEAS]
    return True


@njit(cache=True, nrt=False)
def settle_exhaust_line(y, valves, P, G, tol_p):
    """Hold a cut-off exhaust line at ambient pressure, or let it go when it is open again.

    With Val2 energised (the line cut off from chamber a) and Val1 off (open to the
    silencer only) the exhaust line is a dead end on the ambient: it depends on nothing
    else, and its pressure relaxes to p_amb in microseconds at the fitted volumes
    (tau_p = V_e / (kappa R T G), G the silencer port's conductance). Left to the explicit
    solver, that relaxation held every step at its stability limit, a chatter of a
    fraction of a pascal around ambient through every extension stroke after the first
    (docs/model.md, "The cut-off exhaust line is held at ambient pressure"). Once within ``tol_p`` [Pa] of ambient, the line
    is *settled*: its pressure is held at p_amb (``G[G_LINE_SETTLED] = 1``) and only its
    temperature stays a state, relaxing to T_amb through its wall at constant pressure
    (:func:`rhs`: the air the wall heat expands or contracts leaves or enters through the
    silencer). The mass the step to p_amb removes leaves through the silencer
    (``m_eo``, ``m_vent``; its enthalpy c_p T_e dm into ``h_vent``, the wall holding T_e:
    R T_e dm into ``q_wall``), so the line's balances stay exact. When Val2 or Val1
    switches, the line's pressure is a dynamic state again, from p_amb.

    Parameters
    ----------
    y : ndarray
        State; ``y[Y_PE]`` and the vent integrals are changed on settling.
    valves : ndarray
        Physical valve states val1, val2, val3.
    P, G : ndarray
        Parameter and operating-point vectors; ``G[G_LINE_SETTLED]`` is set here.
    tol_p : float
        Largest |p_e - p_amb| that settles [Pa].

    Returns
    -------
    bool
        True when ``y`` or the line's treatment changed (the caller renews f(y)).
    """
    settled = G[G_LINE_SETTLED] > 0.5
    if not (P[I_V_E] > 0.0 and valves[1] > 0.5 and valves[0] < 0.5):
        if settled:
            G[G_LINE_SETTLED] = 0.0
            return True
        return False
    if settled:
        return False
    p_amb = G[G_P_AMB]
    pe, te = y[Y_PE], y[Y_TE]
    if not abs(pe - p_amb) <= tol_p:
        return False
    dm = P[I_V_E] / (P[I_R] * te) * (pe - p_amb)
    y[Y_PE] = p_amb
    y[Y_M_EO] += dm
    y[Y_MVENT] += dm
    c_p = specific_heat_p(P[I_KAPPA], P[I_R])
    y[Y_HVENT] += c_p * te * dm
    y[Y_QWALL] += P[I_R] * te * dm  # dU = c_v T dm: the rest is the wall's, at constant T_e
    G[G_LINE_SETTLED] = 1.0
    return True


@njit(cache=True, nrt=False, inline="always")  # inlined into rhs, as piston_forces
def port_flows(y, valves, P, G, nz, c_p):
    """The mass flows through the valves' ports at state ``y`` [kg/s] (:func:`rhs`'s first half).

    ``nz`` are the nozzle constants and ``c_p`` the specific heat [J/(kg K)]. Returns a
    :data:`~pipeline.model.kernel_args.Flows`: supply line to a, a to the exhaust line,
    exhaust line to the tank and to the silencer, supply line to b, b to ambient, the
    regulator's (0 with a measured supply pressure: :func:`rhs` sets it from the line's
    balance), the main's and the receiver's, and the exhaust line's pressure [Pa] and
    temperature [K] (the junction's, V_e = 0; ambient while settled).
    """
    iso = P[I_ISOTHERMAL] > 0.5
    p_amb = G[G_P_AMB]
    t_amb = G[G_T_AMB]
    pa, ta = y[Y_PA], y[Y_TA]
    pb, tb = y[Y_PB], y[Y_TB]
    pt, tt = y[Y_PT], y[Y_TT]
    pe, te = y[Y_PE], y[Y_TE]
    ps, ts = y[Y_PS], y[Y_TS]

    # Val2: supply line -> a, else a -> exhaust line through the one-way restrictor
    q_sa = 0.0
    q_ae = 0.0
    q_et = 0.0
    q_eo = 0.0
    quasi_steady_e = not P[I_V_E] > 0.0  # V_e = 0: the exhaust line is a junction
    settled_e = G[G_LINE_SETTLED] > 0.5  # cut off and held at p_amb (settle_exhaust_line)
    if valves[1] > 0.5:
        q_sa = path_flow(ps, ts, pa, ta, PATH_SA, P, nz)
    if quasi_steady_e:
        pe, te, q_ae, q_et, q_eo = exhaust_junction(pa, ta, pt, valves, P, G, nz, c_p)
    elif valves[1] < 0.5:
        if pa >= pe:
            q_ae = path_flow(pa, ta, pe, te, PATH_AE, P, nz)  # metered out
        else:
            q_ae = path_flow(pa, ta, pe, te, PATH_EA, P, nz)  # free flow back into a

    # Val3: supply line -> b, else b -> ambient
    q_sb = 0.0
    q_bo = 0.0
    if valves[2] > 0.5:
        q_sb = path_flow(ps, ts, pb, tb, PATH_SB, P, nz)
    else:
        q_bo = path_flow(pb, tb, p_amb, t_amb, PATH_BO, P, nz)

    # regulator -> supply line (relieving regulator: flow is signed); with a measured
    # supply pressure as the boundary (REPLAY) it follows from the line's balances below
    supply_input = G[G_SUPPLY_INPUT] > 0.5
    q_main = 0.0
    q_u = 0.0
    q_reg = 0.0  # supply_input: set from the line's balances below
    if not supply_input:
        if P[I_REGULATOR] > 0.5:
            q_reg, q_main = regulator_flows(y[Y_PU], ps, ts, G[G_P_SET] + P[I_DP_REG], P, G, nz)
            q_u = max(q_reg, 0.0)  # a relieving regulator vents to ambient, not the receiver
        else:
            q_reg = path_flow(G[G_P_SET] + P[I_DP_REG], t_amb, ps, ts, PATH_REG, P, nz)

    # Val1: exhaust line -> check valve -> tank, else exhaust line -> silencer
    if quasi_steady_e:
        pass
    elif valves[0] > 0.5:
        p_up = pe - P[I_P_CRACK]
        if p_up > pt:
            q_et = path_flow(p_up, te, pt, tt, PATH_ET, P, nz)
    elif settled_e:
        # held at p_amb (settle_exhaust_line): the wall heat Q moves air through the
        # silencer at constant U = p V / (kappa - 1): out at T_e (Q > 0), in at T_amb
        pe = p_amb
        if not iso:
            q_w = P[I_H_E] * P[I_S_E] * (t_amb - te)
            q_eo = q_w / (c_p * (te if q_w >= 0.0 else t_amb))
    else:
        q_eo = path_flow(pe, te, p_amb, t_amb, PATH_EO, P, nz)
    return Flows(
        q_sa=q_sa, q_ae=q_ae, q_et=q_et, q_eo=q_eo, q_sb=q_sb, q_bo=q_bo, q_reg=q_reg,
        q_main=q_main, q_u=q_u, pe=pe, te=te,
    )  # fmt: skip


@njit(cache=True, nrt=False, inline="always")  # inlined into rhs, as piston_forces
def bookkeeping(dy, fl, q_reg, h_reg, h_vent, q_wall, p_gas, p_fric):
    """The bookkeeping integrals' rates into ``dy``: the port flows ``fl`` (:func:`port_flows`)
    [kg/s], the supplied mass ``q_reg`` [kg/s] and enthalpy ``h_reg`` [W], the vented
    enthalpy ``h_vent`` [W], the walls' heat ``q_wall`` [W], the gas's work on the piston
    ``p_gas`` and the friction's ``p_fric`` [W]."""
    dy[Y_MSUP] = q_reg
    dy[Y_MVENT] = fl.q_bo + fl.q_eo
    dy[Y_HSUP] = h_reg
    dy[Y_HVENT] = h_vent
    dy[Y_QWALL] = q_wall
    dy[Y_WGAS] = p_gas
    dy[Y_EFRIC] = p_fric
    dy[Y_MTANK] = fl.q_et
    dy[Y_M_SA] = fl.q_sa
    dy[Y_M_AE] = fl.q_ae
    dy[Y_M_SB] = fl.q_sb
    dy[Y_M_BO] = fl.q_bo
    dy[Y_M_EO] = fl.q_eo
    dy[Y_M_MAIN] = fl.q_main
    dy[Y_M_U] = fl.q_u


@njit(cache=True, nrt=False)
def rhs(y, valves, P, G, dy, aux):
    """Right-hand side of the rig model: writes dy/dt into ``dy``, outputs into ``aux``.

    Parameters
    ----------
    y : ndarray
        State (layout.STATE_NAMES order) [SI].
    valves : ndarray
        Physical valve states val1, val2, val3 (1.0 energised, 0.0 not).
    P, G : ndarray
        Parameter and operating-point vectors.
    dy : ndarray
        Output: state derivative.
    aux : ndarray
        Output: q_supply, q_tank as the sensors read them [kg/s], force, F_pneu,
        F_fric [N], acceleration [m/s^2], the regulator and check-valve flows [kg/s].
    """
    r_gas = P[I_R]
    kappa = P[I_KAPPA]
    c_p = specific_heat_p(kappa, r_gas)
    iso = P[I_ISOTHERMAL] > 0.5
    if G[G_NZ_B] > 0.0:  # set by the kernel (set_derived)
        nz = (G[G_NZ_B], G[G_NZ_CHOKED], G[G_NZ_SUBSONIC], G[G_NZ_LAMINAR])
        s_t = G[G_S_T]
    else:
        nz = nozzle_constants(kappa, r_gas, P[I_R_LAM])
        s_t = tank_wall_area(G[G_V_T], P[I_K_ST])
    p_amb = G[G_P_AMB]
    t_amb = G[G_T_AMB]
    a_a = G[G_A_A]
    a_b = G[G_A_B]
    bore = G[G_D]

    x = y[Y_X]
    v = y[Y_V]
    pa, ta = y[Y_PA], y[Y_TA]
    pb, tb = y[Y_PB], y[Y_TB]
    pt, tt = y[Y_PT], y[Y_TT]
    ps, ts = y[Y_PS], y[Y_TS]

    fl = port_flows(y, valves, P, G, nz, c_p)
    q_sa, q_ae, q_et, q_eo, q_sb, q_bo = fl.q_sa, fl.q_ae, fl.q_et, fl.q_eo, fl.q_sb, fl.q_bo
    q_reg, q_main, q_u, pe, te = fl.q_reg, fl.q_main, fl.q_u, fl.pe, fl.te
    quasi_steady_e = not P[I_V_E] > 0.0  # V_e = 0: the exhaust line is a junction
    settled_e = G[G_LINE_SETTLED] > 0.5  # cut off and held at p_amb (settle_exhaust_line)
    supply_input = G[G_SUPPLY_INPUT] > 0.5
    h_sa = c_p * (ts if q_sa > 0.0 else ta) * q_sa
    h_ae = c_p * (ta if q_ae > 0.0 else te) * q_ae
    h_sb = c_p * (ts if q_sb > 0.0 else tb) * q_sb
    h_bo = c_p * (tb if q_bo > 0.0 else t_amb) * q_bo
    h_reg = c_p * (t_amb if q_reg > 0.0 else ts) * q_reg
    h_et = c_p * te * q_et
    h_eo = c_p * (te if q_eo > 0.0 else t_amb) * q_eo

    # volumes, wall areas, heat flows
    va, vb = chamber_volumes(x, P, G)
    dva = a_a * v
    dvb = -a_b * v
    v_t = G[G_V_T]
    s_a = 2.0 * a_a + math.pi * bore * (va / a_a)
    s_b = 2.0 * a_b + math.pi * bore * (vb / a_b)
    q_wa = P[I_H_A] * s_a * (t_amb - ta)
    q_wb = P[I_H_B] * s_b * (t_amb - tb)
    q_wt = P[I_H_T] * s_t * (t_amb - tt)
    q_we = P[I_H_E] * P[I_S_E] * (t_amb - te)
    q_ws = P[I_H_S] * P[I_S_S] * (t_amb - ts)

    dy[Y_PA], dy[Y_TA] = gas_rates(
        pa, ta, va, dva, q_sa - q_ae, h_sa - h_ae, q_wa, r_gas, kappa, iso
    )
    dy[Y_PB], dy[Y_TB] = gas_rates(
        pb, tb, vb, dvb, q_sb - q_bo, h_sb - h_bo, q_wb, r_gas, kappa, iso
    )
    dy[Y_PT], dy[Y_TT] = gas_rates(pt, tt, v_t, 0.0, q_et, h_et, q_wt, r_gas, kappa, iso)
    if quasi_steady_e:  # no storage: in = out for mass and energy (junction_temperature)
        dy[Y_PE], dy[Y_TE] = 0.0, 0.0
    elif settled_e:  # m = p_amb V_e / (R T_e), dm/dt = -q_eo: dT/dt = T q_eo / m
        dy[Y_PE] = 0.0
        dy[Y_TE] = r_gas * te * te * q_eo / (p_amb * P[I_V_E])
    else:
        dy[Y_PE], dy[Y_TE] = gas_rates(
            pe, te, P[I_V_E], 0.0, q_ae - q_et - q_eo, h_ae - h_et - h_eo, q_we, r_gas, kappa, iso
        )
    # the receiver is a large steel vessel: isothermal at ambient
    dy[Y_PU] = r_gas * t_amb * (q_main - q_u) / P[I_V_U] if P[I_REGULATOR] > 0.5 else 0.0
    if supply_input:
        q_reg, h_reg = boundary_inflow(
            G[G_PS_SLOPE], ps, ts, P[I_V_S], h_sa + h_sb, q_sa + q_sb, q_ws, t_amb, r_gas, kappa, iso
        )  # fmt: skip
    dy[Y_PS], dy[Y_TS] = gas_rates(
        ps, ts, P[I_V_S], 0.0, q_reg - q_sa - q_sb, h_reg - h_sa - h_sb, q_ws, r_gas, kappa, iso
    )
    if supply_input:
        dy[Y_PS] = G[G_PS_SLOPE]  # exact (gas_rates gives it up to round-off)

    # piston, Eq. 9, with end stops that hold while the net force pushes into them
    _, f_fric, acc = piston_forces(y, P, G, aux)
    dy[Y_X] = v
    dy[Y_V] = acc

    # bookkeeping integrals
    q_wall = q_wa + q_wb + q_wt + q_we + q_ws
    bookkeeping(dy, fl, q_reg, h_reg, h_bo + h_eo, q_wall, (pa * a_a - pb * a_b) * v, f_fric * v)

    # flow sensors: first-order lags (time constants tau_qs, tau_qt; 0 = ideal)
    q_s_meas = sensor_lag(q_reg, y[Y_QS_MEAS], P[I_TAU_QS], dy, Y_QS_MEAS)
    q_t_meas = sensor_lag(q_et, y[Y_QT_MEAS], P[I_TAU_QT], dy, Y_QT_MEAS)
    aux[AUX_Q_SUPPLY] = q_s_meas
    aux[AUX_Q_TANK] = q_t_meas
    aux[AUX_Q_REG] = q_reg
    aux[AUX_Q_ET] = q_et
    aux[AUX_P_E] = pe
    aux[AUX_T_E] = te
