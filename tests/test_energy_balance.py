"""Per-cycle energy balance on a synthetic run whose energies are worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pipeline.energy.balance import run_balance, window_mean

P_AMB = 100_000.0
T_AMB = 293.0
V_T = 0.004
#: hand values to 6 significant digits
REL = 1e-6
#: one cycle of the synthetic run: 1 s of 1 g/s at 7 bar abs:
#: 287 * 293 * 0.001 * ln 7 * 1 s = 84.091 * 1.9459101 = 163.6335 J
DE_W_CYCLE = 287.0 * 293.0 * 0.001 * math.log(7.0)


def synthetic_run():
    """3 s at 1 kHz: idle 1 s, two 1 s cycles with constant supply flow; tank 1 -> 1.5 -> 2 bar abs."""
    t = np.round(np.arange(0, 3001) * 0.001, 6)
    p_t = np.where(t < 1.5, 1.0e5, np.where(t < 2.5, 1.5e5, 2.0e5))
    q = np.where(t >= 1.0, 0.001, 0.0)
    q_tank = np.where((t >= 1.0) & (t < 1.5), 0.0005, 0.0)  # 0.25 g into the tank in cycle 1
    data = pd.DataFrame({"t": t, "p_t": p_t, "p_s": 7.0e5, "q_supply": q, "q_tank": q_tank})
    cycles = pd.DataFrame(
        {"cycle": [1, 2], "t_start": [1.0, 2.0], "t_end": [2.0, 3.0], "exhaust": "tank"}
    )
    return data, cycles


def test_cumulative_energies_by_hand():
    data, cycles = synthetic_run()
    bal = run_balance(data, cycles, p_amb=P_AMB, t_amb=T_AMB, v_t=V_T)
    c = bal.cycles
    assert bal.p_t0 == 1.0e5 and bal.n_p_t0 == 1000
    # E_rec at 1.5 bar abs: 1.5e5 * 0.004 * ln 1.5 = 600 * 0.4054651 = 243.2791 J
    # at 2 bar abs: 2e5 * 0.004 * ln 2 = 800 * 0.6931472 = 554.5177 J
    np.testing.assert_allclose(c["E_rec_J"], [243.2791, 554.5177], rtol=REL)
    # E_stored: 0.004 (1.5e5 ln 1.5 - 0.5e5) = 43.27906; 0.004 (2e5 ln 2 - 1e5) = 154.5177
    np.testing.assert_allclose(c["E_stored_J"], [43.27906, 154.5177], rtol=REL)
    np.testing.assert_allclose(c["dE_W_J"], [DE_W_CYCLE] * 2, rtol=REL)
    np.testing.assert_allclose(c["E_W_J"], [DE_W_CYCLE, 2 * DE_W_CYCLE], rtol=REL)
    np.testing.assert_allclose(
        c["efficiency"], [243.2791 / 163.6335, 554.5177 / 327.2670], rtol=1e-5
    )
    # tank flow meter: 0.0005 kg/s * 0.5 s = 0.25 g, all in cycle 1, cumulative
    np.testing.assert_allclose(c["m_tank_kg"], [2.5e-4, 2.5e-4], rtol=REL)
    assert bal.notes == []


def test_a_gap_is_not_interpolated_but_reported():
    data, cycles = synthetic_run()
    gap = (data["t"] >= 2.2) & (data["t"] < 2.3)  # 100 samples of cycle 2
    data.loc[gap, ["q_supply", "p_s"]] = np.nan
    bal = run_balance(data, cycles, p_amb=P_AMB, t_amb=T_AMB, v_t=V_T)
    c = bal.cycles
    # cycle 2 counts its 900 valid samples only
    assert c["dE_W_J"].iloc[1] == pytest.approx(0.9 * DE_W_CYCLE, rel=REL)
    assert c["E_W_missing_s"].tolist() == pytest.approx([0.0, 0.1])
    # the missing energy is estimated (constant power on both sides) but not added
    assert c["E_W_gap_J"].iloc[1] == pytest.approx(0.1 * DE_W_CYCLE, rel=REL)
    assert any("missing for 0.100 s" in n for n in bal.notes)


def test_missing_flow_channel_gives_nan_efficiency_not_a_crash():
    data, cycles = synthetic_run()
    bal = run_balance(data.drop(columns="q_supply"), cycles, p_amb=P_AMB, t_amb=T_AMB, v_t=V_T)
    assert bal.cycles["E_W_J"].isna().all() and bal.cycles["efficiency"].isna().all()
    assert bal.cycles["E_rec_J"].notna().all()
    assert any("q_supply" in n and "no such column" in n for n in bal.notes)


def test_tank_pressure_window_falls_back_across_a_gap():
    t = np.round(np.arange(0, 1001) * 0.001, 6)
    y = np.where(t < 0.9, 2.0e5, np.nan)  # the last 0.1 s lost
    y[:10] = 1.0e5
    mean, n = window_mean(t, y, 1.0)
    assert (mean, n) == (2.0e5, 20)  # the last 20 valid samples before the gap
    assert math.isnan(window_mean(t, np.full(t.size, np.nan), 1.0)[0])
