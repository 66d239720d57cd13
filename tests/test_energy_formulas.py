"""The energy formulas (paper Eqs. 12-14) against values worked out by hand.

Each expected value is written out as arithmetic in the test, from the
definitions in docs/energy.md, not computed by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.energy import formulas as f

#: hand values are given to 6 significant digits
REL = 1e-6


def test_flow_exergy_of_a_tank_by_hand():
    # 2 bar abs in 2 L at 1 bar ambient: 200000 Pa * 0.002 m^3 * ln 2 = 400 J * 0.693147
    assert f.tank_flow_exergy(200_000.0, 0.002, 100_000.0) == pytest.approx(277.2589, rel=REL)
    # at ambient pressure the tank holds no exergy
    assert f.tank_flow_exergy(101_000.0, 0.004, 101_000.0) == 0.0


def test_eq12_with_v_amb_at_ambient_state_is_the_flow_exergy():
    # Eq. 12: p_amb V_amb ln(p_t/p_amb); V_amb of the tank's air at p_amb (isothermal):
    # V_amb = p_t V_t / p_amb = 5e5 * 0.004 / 1.01e5 = 0.0198020 m^3
    # = 2000 J * ln(4.950495) = 2000 * 1.599488 = 3198.976 J, by either formula
    p_amb, p_t, v_t = 101_000.0, 500_000.0, 0.004
    v_amb = 0.0198019802
    assert f.eq12_energy(p_t, v_amb, p_amb) == pytest.approx(3198.976, rel=REL)
    assert f.tank_flow_exergy(p_t, v_t, p_amb) == pytest.approx(3198.976, rel=REL)


def test_closed_tank_exergy_by_hand():
    # 0.002 * (200000 ln 2 - 100000) = 0.002 * (138629.44 - 100000) = 77.25889 J
    assert f.tank_closed_exergy(200_000.0, 0.002, 100_000.0) == pytest.approx(77.25889, rel=REL)


def test_recovered_energy_is_relative_to_the_start():
    e = math.e
    # p_t = 1e5 e^2, p_t0 = 1e5 e, V = 1 L: 1e5 e^2 * 1e-3 * 2 - 1e5 e * 1e-3 * 1
    #   = 200 e^2 - 100 e = 1477.8112 - 271.8282 = 1205.9830 J
    got = f.recovered_energy(1e5 * e**2, 1e5 * e, 0.001, 1e5)
    assert got == pytest.approx(1205.9830, rel=REL)
    # tank vented at the start: nothing to subtract
    assert f.recovered_energy(200_000.0, 100_000.0, 0.002, 100_000.0) == pytest.approx(
        277.2589, rel=REL
    )


def test_stored_energy_is_relative_to_the_start():
    e = math.e
    # closed exergy at 1e5 e^2: 1e-3 (1e5 e^2 * 2 - (1e5 e^2 - 1e5)) = 100 (e^2 + 1) = 838.9056
    # at 1e5 e: 1e-3 (1e5 e - (1e5 e - 1e5)) = 100
    got = f.stored_energy(1e5 * e**2, 1e5 * e, 0.001, 1e5)
    assert got == pytest.approx(738.9056, rel=REL)


def test_stored_is_below_flow_exergy_for_any_charged_tank():
    p = np.linspace(1.1e5, 9e5, 50)
    assert np.all(f.tank_closed_exergy(p, 0.004, 1e5) < f.tank_flow_exergy(p, 0.004, 1e5))


def test_air_power_by_hand():
    # 287 * 300 * 0.01 * ln 7 = 861 * 1.9459101 = 1675.4286 W
    assert f.air_power(0.01, 700_000.0, 100_000.0, 300.0) == pytest.approx(1675.4286, rel=REL)


def test_eq14_as_printed_holds_only_with_volume_flow_at_supply_state():
    # Eq. 14: E_W = p ln(p/p_a) * integral(q dt). With q a VOLUME flow at the supply state
    # (constant p), Q = q_m R T / p, the consistent form gives the same number:
    # q_m = 0.01 kg/s, T = 300 K, p = 7e5: Q = 0.01 * 287 * 300 / 7e5 = 1.23e-3 m^3/s;
    # over 2 s: 7e5 * ln 7 * 2.46e-3 = 3350.857 J = 2 s * 1675.4286 W
    t = np.arange(0.0, 2.0, 0.001)
    power = f.air_power(np.full(t.size, 0.01), 700_000.0, 100_000.0, 300.0)
    e_w, missing = f.window_integral(t, power, 0.0, 2.0)
    assert e_w == pytest.approx(3350.857, rel=REL)
    assert 700_000.0 * math.log(7.0) * (0.01 * 287 * 300 / 7e5) * 2.0 == pytest.approx(e_w)
    assert missing == 0.0


def test_window_integral_skips_gaps_and_reports_them():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([1.0, 2.0, np.nan, 4.0, 5.0])
    # [0, 4): valid samples 0, 1, 3 with dt = 1 s: 1 + 2 + 4 = 7; sample 2 (1 s) missing
    assert f.window_integral(t, y, 0.0, 4.0) == (7.0, 1.0)
    # adjacent windows add up to their union exactly (last sample: the median step, 1 s)
    a, _ = f.window_integral(t, y, 0.0, 2.5)
    b, _ = f.window_integral(t, y, 2.5, 5.0)
    whole, _ = f.window_integral(t, y, 0.0, 5.0)
    assert (a, b, whole) == (3.0, 9.0, 12.0)


def test_sample_durations():
    np.testing.assert_allclose(f.sample_durations([0.0, 0.1, 0.3, 0.4]), [0.1, 0.2, 0.1, 0.1])


def test_efficiency_is_a_fraction_and_nan_without_consumption():
    assert f.efficiency(1.0, 4.0) == 0.25
    assert math.isnan(f.efficiency(1.0, 0.0))
    np.testing.assert_array_equal(f.efficiency([1.0, 2.0], [2.0, np.nan]), [0.5, np.nan])


def test_eq12_as_printed_by_hand():
    # 1e5 Pa * 0.01 m^3 * ln 2 = 1000 J * 0.6931472 = 693.1472 J
    assert f.eq12_energy(200_000.0, 0.01, 100_000.0) == pytest.approx(693.1472, rel=REL)
    # it counts only the inflow: a vented 4 L tank charged to 2 p_amb took in 4 L of
    # ambient air (V_amb = 0.004 m^3): Eq. 12 gives 1e5 * 0.004 * ln 2 = 277.26 J, the
    # tank's flow exergy 2e5 * 0.004 * ln 2 = 554.52 J counts the air it held too
    v_in = 0.004
    full = f.tank_flow_exergy(200_000.0, 0.004, 100_000.0)
    assert full - f.eq12_energy(200_000.0, v_in, 100_000.0) == pytest.approx(277.2589, rel=REL)
