"""Index layout shared by the compiled kernel and the Python wrappers.

The compiled model takes three flat float64 arrays: the parameter vector ``P``
(order of :data:`PARAM_NAMES`), the operating-point vector ``G`` and the
controller vector ``K``; the state vector ``y`` and the output rows follow the
orders below. The integer constants are module globals, which numba freezes
into the compiled code.
"""

from __future__ import annotations

from pipeline.schema import OUTPUT_SIGNALS

#: Parameter vector order (every name of a ParameterSet, see params.py).
PARAM_NAMES = (
    "R",
    "kappa",
    "h_a",
    "h_b",
    "h_t",
    "h_e",
    "h_s",
    "f_s",
    "f_c",
    "beta",
    "mu",
    "u_s",
    "delta",
    "u_e",
    "u_tanh",
    "m_p",
    "flow_model",
    "isothermal",
    "r_lam",
    "A_reg",
    "A_sa",
    "A_sb",
    "A_ae",
    "A_ea",
    "A_et",
    "A_eo",
    "A_bo",
    "C_reg",
    "C_sa",
    "C_sb",
    "C_ae",
    "C_ea",
    "C_et",
    "C_eo",
    "C_bo",
    "b_reg",
    "b_sa",
    "b_sb",
    "b_ae",
    "b_ea",
    "b_et",
    "b_eo",
    "b_bo",
    "p_crack",
    "V0_a",
    "V0_b",
    "V_e",
    "V_s",
    "S_e",
    "S_s",
    "k_St",
    "d_v1",
    "d_v2",
    "d_v3",
    "dp_reg",
    "tau_qs",
    "tau_qt",
    "regulator",
    "p_band",
    "p_main",
    "A_main",
    "V_u",
    "g_pa",
    "g_pb",
    "g_pt",
    "g_ps",
    "o_pa",
    "o_pb",
    "o_pt",
    "o_ps",
)
_P = {name: i for i, name in enumerate(PARAM_NAMES)}
I_R = _P["R"]
I_KAPPA = _P["kappa"]
I_H_A = _P["h_a"]
I_H_B = _P["h_b"]
I_H_T = _P["h_t"]
I_H_E = _P["h_e"]
I_H_S = _P["h_s"]
I_F_S = _P["f_s"]
I_F_C = _P["f_c"]
I_BETA = _P["beta"]
I_MU = _P["mu"]
I_U_S = _P["u_s"]
I_DELTA = _P["delta"]
I_U_E = _P["u_e"]
I_U_TANH = _P["u_tanh"]
I_M_P = _P["m_p"]
I_FLOW_MODEL = _P["flow_model"]
I_ISOTHERMAL = _P["isothermal"]
I_R_LAM = _P["r_lam"]
#: first index of the nozzle areas, the ISO conductances and critical ratios;
#: paths in the order reg, sa, sb, ae, ea, et, eo, bo.
I_A0 = _P["A_reg"]
I_C0 = _P["C_reg"]
I_B0 = _P["b_reg"]
PATH_REG, PATH_SA, PATH_SB, PATH_AE, PATH_EA, PATH_ET, PATH_EO, PATH_BO = range(8)
PATH_NAMES = ("reg", "sa", "sb", "ae", "ea", "et", "eo", "bo")
I_P_CRACK = _P["p_crack"]
I_V0_A = _P["V0_a"]
I_V0_B = _P["V0_b"]
I_V_E = _P["V_e"]
I_V_S = _P["V_s"]
I_S_E = _P["S_e"]
I_S_S = _P["S_s"]
I_K_ST = _P["k_St"]
I_D_V1 = _P["d_v1"]
I_D_V2 = _P["d_v2"]
I_D_V3 = _P["d_v3"]
I_DP_REG = _P["dp_reg"]
I_TAU_QS = _P["tau_qs"]
I_TAU_QT = _P["tau_qt"]
I_REGULATOR = _P["regulator"]
I_P_BAND = _P["p_band"]
I_P_MAIN = _P["p_main"]
I_A_MAIN = _P["A_main"]
I_V_U = _P["V_u"]
#: first of the four pressure-sensor gain errors, in the order p_a, p_b, p_t, p_s
I_G_P0 = _P["g_pa"]
assert PARAM_NAMES[I_G_P0 : I_G_P0 + 4] == ("g_pa", "g_pb", "g_pt", "g_ps")
#: first of the four pressure-sensor zero offsets [Pa], in the same order
I_O_P0 = _P["o_pa"]
assert PARAM_NAMES[I_O_P0 : I_O_P0 + 4] == ("o_pa", "o_pb", "o_pt", "o_ps")
N_PARAMS = len(PARAM_NAMES)

#: Operating-point vector G.
G_NAMES = (
    "p_set",  # regulator setting, absolute [Pa]
    "p_crit",  # critical pressure p_b, a gauge difference [Pa]
    "V_t",  # tank volume [m^3]
    "M",  # moving mass [kg]
    "p_amb",  # ambient pressure [Pa]
    "T_amb",  # ambient temperature [K]
    "A_a",  # piston area, cap side [m^2]
    "A_b",  # annulus area, rod side [m^2]
    "A_r",  # rod area [m^2]
    "L",  # stroke [m]
    "D",  # bore [m]
    "recovery",  # 1.0 recovery run, 0.0 conventional
    "supply_input",  # 1.0: the supply line follows a measured p_s (REPLAY), 0.0: modelled
    "ps_slope",  # with supply_input: dp_s/dt over the current tick [Pa/s] (set by the kernel)
    # constants derived from the parameters, set once per run by the kernel
    # (physics.set_derived; 0.0: the right-hand side computes them itself)
    "nz_b",  # nozzle critical pressure ratio [-] (physics.nozzle_constants)
    "nz_choked",  # nozzle choked-flow coefficient [sqrt(K) s/m]
    "nz_subsonic",  # nozzle subsonic-flow coefficient [sqrt(K) s/m]
    "nz_laminar",  # nozzle's laminar-band root sqrt(r^(2/kappa) - r^((kappa+1)/kappa)) at r_lam [-]
    "S_t",  # tank wall area [m^2] (physics.tank_wall_area)
    # warm start of the quasi-steady exhaust junction (V_e = 0), written by physics.rhs
    "pe_guess",  # last junction pressure solved [Pa abs] (0.0: none yet)
    "pe_slope",  # last slope of its flow balance d(q_in - q_out)/dp_e [kg/(s Pa)] (0.0: none)
    # 1.0 while the cut-off exhaust line is held at ambient pressure (set by the kernel,
    # physics.settle_exhaust_line), 0.0 while its pressure is a dynamic state
    "line_settled",
)
(
    G_P_SET,
    G_P_CRIT,
    G_V_T,
    G_M,
    G_P_AMB,
    G_T_AMB,
    G_A_A,
    G_A_B,
    G_A_R,
    G_L,
    G_D,
    G_RECOVERY,
    G_SUPPLY_INPUT,
    G_PS_SLOPE,
    G_NZ_B,
    G_NZ_CHOKED,
    G_NZ_SUBSONIC,
    G_NZ_LAMINAR,
    G_S_T,
    G_PE_GUESS,
    G_PE_SLOPE,
    G_LINE_SETTLED,
) = range(22)
N_G = len(G_NAMES)

#: Controller vector K (ControllerSettings, in this order).
K_NAMES = (
    "idle_s",
    "x_extended_m",
    "dwell_s",
    "wait_fraction",
    "wait_timeout_s",
    "val1_margin_pa",
    "lowpass_tau_s",
    "watchdog_start_s",
    "watchdog_window_s",
    "watchdog_min_travel_m",
    "watchdog_max_stroke_s",
    "x_retracted_m",
    "max_cycles",
    "conventional_cycles",
    "extra_cycles",
    "tail_s",
    "tick_s",
    "max_duration_s",
)
(
    K_IDLE,
    K_X_EXT,
    K_DWELL,
    K_WAIT_FRAC,
    K_WAIT_TIMEOUT,
    K_VAL1_MARGIN,
    K_LOWPASS_TAU,
    K_WD_START,
    K_WD_WINDOW,
    K_WD_TRAVEL,
    K_WD_MAX_STROKE,
    K_X_RET,
    K_MAX_CYCLES,
    K_CONV_CYCLES,
    K_EXTRA_CYCLES,
    K_TAIL,
    K_TICK,
    K_MAX_DURATION,
) = range(18)
N_K = len(K_NAMES)

#: State vector y: mechanics, five gas volumes (p [Pa abs], T [K]), then
#: running integrals used for the mass and energy bookkeeping.
STATE_NAMES = (
    "x",  # piston position [m]
    "v",  # piston velocity [m/s]
    "p_a",
    "T_a",
    "p_b",
    "T_b",
    "p_t",
    "T_t",
    "p_e",  # exhaust line between Val2 and Val1 / check valve
    "T_e",
    "p_s",  # supply line after the regulator
    "T_s",
    "m_supply",  # integral of the regulator mass flow [kg]
    "m_vent",  # integral of the mass flow to ambient [kg]
    "H_supply",  # integral of the enthalpy flow from the regulator [J]
    "H_vent",  # integral of the enthalpy flow to ambient [J]
    "Q_wall",  # integral of the wall heat flow into the gas [J]
    "W_gas",  # integral of the work done by the gas on the piston [J]
    "E_fric",  # integral of the friction dissipation [J]
    "m_tank_in",  # integral of the check-valve mass flow into the tank [kg]
    "E_impact",  # kinetic energy dissipated in the end-stop impacts [J]
    "q_supply_meas",  # supply flow sensor reading (first-order lag) [kg/s]
    "q_tank_meas",  # tank flow sensor reading (first-order lag) [kg/s]
    "p_u",  # receiver upstream of the regulator [Pa abs] (regulator model 1; isothermal)
    # per-path mass integrals [kg] (signed: positive in the named direction), so that each
    # node's mass balance can be checked (with m_supply and m_tank_in above)
    "m_sa",  # supply line -> chamber a (Val2 energised)
    "m_ae",  # chamber a -> exhaust line (meter-out restrictor, or back through its check)
    "m_sb",  # supply line -> chamber b (Val3 energised)
    "m_bo",  # chamber b -> ambient (Val3 off)
    "m_eo",  # exhaust line -> silencer (Val1 off)
    "m_main",  # main -> receiver (regulator model 1)
    "m_u",  # receiver -> regulator (regulator model 1)
)
(
    Y_X,
    Y_V,
    Y_PA,
    Y_TA,
    Y_PB,
    Y_TB,
    Y_PT,
    Y_TT,
    Y_PE,
    Y_TE,
    Y_PS,
    Y_TS,
    Y_MSUP,
    Y_MVENT,
    Y_HSUP,
    Y_HVENT,
    Y_QWALL,
    Y_WGAS,
    Y_EFRIC,
    Y_MTANK,
    Y_EIMPACT,
    Y_QS_MEAS,
    Y_QT_MEAS,
    Y_PU,
    Y_M_SA,
    Y_M_AE,
    Y_M_SB,
    Y_M_BO,
    Y_M_EO,
    Y_M_MAIN,
    Y_M_U,
) = range(31)
N_STATE = len(STATE_NAMES)
#: the states the step-size control acts on: the 12 physical states, the two
#: flow-sensor lags and the receiver (the bookkeeping integrals follow along)
CONTROLLED = (*range(12), 21, 22, 23)
N_CONTROLLED = len(CONTROLLED)
#: the states the linearly implicit step at an end stop treats implicitly: the
#: controlled states without the (held) piston's x and v
IMPLICIT = (*range(2, 12), 21, 22, 23)
N_IMPLICIT = len(IMPLICIT)

#: Output row: the run-table columns after ``t`` (:data:`pipeline.schema.OUTPUT_SIGNALS`).
SIGNAL_NAMES = OUTPUT_SIGNALS
N_SIGNALS = len(SIGNAL_NAMES)

#: Kernel status codes.
STATUS_OK = 0
STATUS_MAX_DURATION = 1
STATUS_STEP_UNDERFLOW = 2
STATUS_NONFINITE = 3
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_MAX_DURATION: "the controlled run did not end within max_duration_s",
    STATUS_STEP_UNDERFLOW: "step size underflow (solver stalled)",
    STATUS_NONFINITE: "non-finite state",
}
assert STATE_NAMES[21] == "q_supply_meas" and STATE_NAMES[22] == "q_tank_meas"
