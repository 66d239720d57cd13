"""Unit checks of the model's physics functions against hand-worked values.

Tolerances: the hand values are written to 5 significant digits, so they are
compared with a relative tolerance of 1e-4; exact identities (zero flow at
equal pressures, antisymmetry) are compared to 1e-12 relative.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.model import ParameterSet
from pipeline.model.layout import I_A0, I_C0, I_FLOW_MODEL, PATH_SA
from pipeline.model.physics import (
    critical_ratio,
    friction,
    gas_rates,
    iso6358_flow,
    nozzle_constants,
    nozzle_flow,
    path_flow,
)

HAND_RTOL = 1e-4  # hand values carry 5 significant digits
EXACT_RTOL = 1e-12
R, KAPPA, R_LAM = 287.0, 1.4, 0.995
NZ = nozzle_constants(KAPPA, R, R_LAM)


def test_critical_ratio_of_air():
    # (2/2.4)^3.5 = 0.52828
    assert critical_ratio(KAPPA) == pytest.approx(0.52828, rel=HAND_RTOL)


def test_nozzle_choked_value():
    # D = (2/2.4)^2.5 sqrt(2.8/(287*2.4)) = 0.040418; q = 1e-4 * 7e5 * D / sqrt(293) = 0.16529 kg/s
    q = nozzle_flow(7e5, 293.0, 1e5, 1e-4, KAPPA, R, R_LAM)
    assert q == pytest.approx(0.16529, rel=HAND_RTOL)


def test_nozzle_continuous_at_critical_ratio():
    b = critical_ratio(KAPPA)
    below = nozzle_flow(6e5, 293.0, 6e5 * b * (1 - 1e-9), 1e-5, KAPPA, R, R_LAM)
    above = nozzle_flow(6e5, 293.0, 6e5 * b * (1 + 1e-9), 1e-5, KAPPA, R, R_LAM)
    assert above == pytest.approx(below, rel=1e-6)


def test_nozzle_subsonic_value_and_monotone():
    # r = 0.8: sqrt(0.8^(1/0.7) - 0.8^(2.4/1.4)) = sqrt(0.72705 - 0.68213) = 0.21194;
    # B = sqrt(2.8/(287*0.4)) = 0.15617; q = 1e-5 * 5e5 / sqrt(293) * B * 0.21194 = 0.0096687
    q = nozzle_flow(5e5, 293.0, 4e5, 1e-5, KAPPA, R, R_LAM)
    assert q == pytest.approx(0.0096687, rel=1e-3)
    p_low = np.linspace(1e5, 5e5, 200)
    qs = [nozzle_flow(5e5, 293.0, p, 1e-5, KAPPA, R, R_LAM) for p in p_low]
    assert np.all(np.diff(qs) <= 0)


def test_nozzle_laminar_region_continuous_and_zero_at_equal_pressure():
    p_h = 5e5
    at = nozzle_flow(p_h, 293.0, p_h * R_LAM, 1e-5, KAPPA, R, R_LAM)
    just_above = nozzle_flow(p_h, 293.0, p_h * R_LAM * (1 + 1e-10), 1e-5, KAPPA, R, R_LAM)
    assert just_above == pytest.approx(at, rel=1e-6)
    assert nozzle_flow(p_h, 293.0, p_h, 1e-5, KAPPA, R, R_LAM) == 0.0


def test_iso6358_choked_value_continuity_and_zero():
    # 1 dm^3/(s bar) = 1e-8 m^3/(s Pa): q = 1e-8 * 1.185 * 6e5 = 7.11e-3 kg/s at T0
    c, b = 1e-8, 0.3
    assert iso6358_flow(6e5, 293.15, 1e5, c, b, R_LAM) == pytest.approx(7.11e-3, rel=HAND_RTOL)
    below = iso6358_flow(6e5, 293.15, 6e5 * b * (1 - 1e-9), c, b, R_LAM)
    above = iso6358_flow(6e5, 293.15, 6e5 * b * (1 + 1e-9), c, b, R_LAM)
    assert above == pytest.approx(below, rel=1e-6)
    assert iso6358_flow(6e5, 293.15, 6e5, c, b, R_LAM) == 0.0
    # subsonic: r = 0.65, s = (0.65-0.3)/0.7 = 0.5, factor sqrt(0.75) = 0.86603
    assert iso6358_flow(6e5, 293.15, 3.9e5, c, b, R_LAM) == pytest.approx(
        7.11e-3 * 0.86603, rel=HAND_RTOL
    )


@pytest.mark.parametrize("model", [0.0, 1.0])
def test_path_flow_sign_and_antisymmetry(model):
    P = ParameterSet.named().with_values({"flow_model": model}).vector()
    q12 = path_flow(5e5, 300.0, 2e5, 300.0, PATH_SA, P, NZ)
    q21 = path_flow(2e5, 300.0, 5e5, 300.0, PATH_SA, P, NZ)
    assert q12 > 0
    assert q21 == pytest.approx(-q12, rel=EXACT_RTOL)
    assert path_flow(3e5, 300.0, 3e5, 280.0, PATH_SA, P, NZ) == 0.0
    # the path's own parameter is used: halving its area/conductance halves the flow
    P2 = P.copy()
    P2[(I_C0 if P[I_FLOW_MODEL] > 0.5 else I_A0) + PATH_SA] *= 0.5
    assert path_flow(5e5, 300.0, 2e5, 300.0, PATH_SA, P2, NZ) == pytest.approx(
        0.5 * q12, rel=EXACT_RTOL
    )


def test_friction_hand_values():
    args = (110.0, 80.0, 10.0, 5.0, 0.01, 1.0, 0.1, 1e-3)  # f_s f_c beta mu u_s delta u_e u_tanh
    assert friction(0.0, *args) == 0.0
    # u = 0.01 m/s: 80 + 30 e^-1 + 10*0.01 = 91.136 N (tanh(10) = 1 - 4e-9)
    assert friction(0.01, *args) == pytest.approx(91.136, rel=HAND_RTOL)
    assert friction(-0.01, *args) == pytest.approx(-91.136, rel=HAND_RTOL)
    # continuous at u_e and slope mu above it: 80 + 30 e^-10 + 1.0 = 81.001 N at 0.1 m/s
    assert friction(0.1, *args) == pytest.approx(81.001, rel=HAND_RTOL)
    assert friction(0.1 + 1e-9, *args) == pytest.approx(friction(0.1, *args), rel=1e-9)
    assert friction(0.3, *args) - friction(0.2, *args) == pytest.approx(5.0 * 0.1, rel=1e-3)
    # break-away peak near u = 0: static friction f_s is approached for u_tanh << u << u_s
    assert friction(1e-4 * 5, *args) < 110.0


def test_closed_chamber_at_rest_has_no_rates():
    assert gas_rates(2e5, 300.0, 1e-4, 0.0, 0.0, 0.0, 0.0, R, KAPPA, False) == (0.0, 0.0)


def test_closed_chamber_adiabatic_compression():
    # V = 1e-4 m^3, dV/dt = -1e-3 m^3/s, p = 2e5 Pa, T = 300 K:
    # dp/dt = -kappa p dV/V = 2.8e6 Pa/s; dT/dt = -(kappa-1) T dV/V = 1200 K/s
    dp, dT = gas_rates(2e5, 300.0, 1e-4, -1e-3, 0.0, 0.0, 0.0, R, KAPPA, False)
    assert dp == pytest.approx(2.8e6, rel=HAND_RTOL)
    assert dT == pytest.approx(1200.0, rel=HAND_RTOL)
    dp_iso, dT_iso = gas_rates(2e5, 300.0, 1e-4, -1e-3, 0.0, 0.0, 0.0, R, KAPPA, True)
    assert dp_iso == pytest.approx(2.0e6, rel=HAND_RTOL)
    assert dT_iso == 0.0


def test_closed_chamber_wall_heating():
    # Q = 10 W into V = 1e-3 m^3 at 2e5 Pa, 300 K: dp/dt = (kappa-1) Q / V = 4000 Pa/s,
    # dT/dt = T dp/p = 6 K/s
    dp, dT = gas_rates(2e5, 300.0, 1e-3, 0.0, 0.0, 0.0, 10.0, R, KAPPA, False)
    assert dp == pytest.approx(4000.0, rel=HAND_RTOL)
    assert dT == pytest.approx(6.0, rel=HAND_RTOL)


def test_chamber_charging_at_own_temperature():
    # dm = 1e-3 kg/s at T_in = T = 300 K into V = 1e-3 m^3 at 2e5 Pa (Eq. 4 with T_amb = T):
    # dp/dt = kappa R T dm / V = 120540 Pa/s; m = 2.3229e-3 kg; dT/dt = (kappa-1) T dm/m = 51.66 K/s
    c_p = KAPPA * R / (KAPPA - 1)
    dp, dT = gas_rates(2e5, 300.0, 1e-3, 0.0, 1e-3, c_p * 300.0 * 1e-3, 0.0, R, KAPPA, False)
    assert dp == pytest.approx(120540.0, rel=HAND_RTOL)
    assert dT == pytest.approx(51.66, rel=HAND_RTOL)
    # Eq. 8 form of the paper: dp = (1/V) (pV/T dT + R T q)
    assert dp == pytest.approx((2e5 * 1e-3 / 300.0 * dT + R * 300.0 * 1e-3) / 1e-3, rel=1e-9)


def test_discharge_cools_like_eq5():
    # Eq. 5: C_v m dT/dt = R q T with q = -1e-3 kg/s (no heat, no motion)
    c_p = KAPPA * R / (KAPPA - 1)
    c_v = R / (KAPPA - 1)
    p, T, V = 5e5, 300.0, 1e-3
    m = p * V / (R * T)
    dp, dT = gas_rates(p, T, V, 0.0, -1e-3, -c_p * T * 1e-3, 0.0, R, KAPPA, False)
    assert dT == pytest.approx(R * (-1e-3) * T / (c_v * m), rel=1e-9)
    assert math.isfinite(dp) and dp < 0


def test_sensor_lag():
    from pipeline.model.physics import sensor_lag

    dy = np.zeros(2)
    # first order: d(q_m)/dt = (q - q_m)/tau = (1e-2 - 0)/0.5 = 0.02 kg/s^2, reading is the state
    assert sensor_lag(1e-2, 0.0, 0.5, dy, 1) == 0.0
    assert dy[1] == pytest.approx(0.02, rel=EXACT_RTOL)
    # tau = 0: an ideal sensor reads the flow itself
    assert sensor_lag(1e-2, 0.0, 0.0, dy, 0) == 1e-2
    assert dy[0] == 0.0


def test_compiled_functions_share_one_cache_folder_keyed_on_all_model_sources():
    # numba checks only a function's own file; the model's functions are all cached in
    # one folder named after the hash of every model source, so an edit of layout.py
    # or physics.py starts solver.py's kernel from an empty folder
    import hashlib

    import numba
    from numba.core.registry import CPUDispatcher

    from pipeline.model import controller_kernel, jit_cache, physics, solver

    model_dir = Path(physics.__file__).parent
    digest = hashlib.sha256(numba.__version__.encode())
    shared = [model_dir.parent / "constants.py", model_dir.parent / "schema.py"]
    for path in sorted(model_dir.glob("*.py")) + shared:
        digest.update(path.name.encode() + path.read_bytes())
    assert jit_cache.source_hash() == digest.hexdigest()[:16]
    assert jit_cache.source_hash() in str(jit_cache.cache_dir())
    n = 0
    for mod in (physics, solver, controller_kernel):
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod.__name__:
                path = Path(obj._cache._cache_path)  # numba's locator, read-only here
                assert path.is_relative_to(jit_cache.cache_dir()), obj
                n += 1
    assert n >= 10
    # numba's own setting is back to what it was: other packages keep their cache place
    assert numba.config.CACHE_DIR != str(jit_cache.cache_dir())


def test_iso6358_reference_state_is_the_anr_of_constants():
    # one definition: ISO 8778's standard reference atmosphere, 1.185 kg/m^3
    # at 100 kPa, 20 deg C, 65 % RH, which ISO 6358-1 uses as rho_0
    from pipeline import constants
    from pipeline.model import params, physics

    assert physics.RHO0 == constants.RHO_ANR == 1.185
    assert physics.T0 == constants.T_ANR == 293.15
    assert (params._RHO0, params._T0) == (physics.RHO0, physics.T0)


def test_inner_kernel_functions_run_without_reference_counts():
    # numba's atomic reference counts took 59 % of a fit replay's CPU (docs/model.md,
    # "Reference counts"): the right-hand side, the steps and the tick loop are compiled
    # without them, while the functions that allocate keep numba's runtime
    from pipeline.model import jit_cache, physics, solver

    assert jit_cache._NRT_OPTION == "_nrt"  # the installed numba has the switch
    for fn in (physics.rhs, physics.path_flow, solver.step, solver._dp45_step, solver._tick_loop):
        assert fn.targetoptions.get("_nrt") is False, fn
    for fn in (solver.run_kernel, solver.initial_state, solver.implicit_memory):
        assert fn.targetoptions.get("_nrt", True) is not False, fn
    # a function without the runtime refuses to allocate: numba does not compile it
    import numba
    import numpy as np

    @jit_cache.njit(nrt=False, cache=False)
    def allocates(n):
        return np.zeros(n).sum()

    with pytest.raises(numba.core.errors.TypingError):
        allocates(3)
