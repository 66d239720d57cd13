"""Uncertainty propagation: linear (``uncertainties``) against a Monte Carlo of the same model.

The Monte Carlo draws every systematic error once per draw (sensor offsets,
flow gain, ambient state, tank volume) and adds white noise of the estimated
size to every sample, then recomputes the nominal balance of the perturbed run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from pipeline.energy import uncertainty as unc
from pipeline.energy.balance import run_balance
from pipeline.energy.run_tables import energy_of_run

#: Monte Carlo draws; the spread of a standard deviation from N draws is 1/sqrt(2N) = 4.1 %
N_DRAWS = 300
#: linear propagation vs Monte Carlo: 3.7 x the sampling spread, which also covers the small
#: non-linearity of ln() over +-2 % errors
MC_REL_TOL = 0.15
SEED = 20210204


def _balance(run, data=None, p_amb=None, t_amb=None, v_t=None, cycles=None):
    m = run.meta
    return run_balance(
        run.data if data is None else data,
        cycles,
        p_amb=m.ambient_pressure_pa if p_amb is None else p_amb,
        t_amb=m.ambient_temperature_k if t_amb is None else t_amb,
        v_t=m.tank_volume_l * 1e-3 if v_t is None else v_t,
    )


def test_linear_propagation_matches_monte_carlo(reference_run):
    from pipeline.cycles import find_cycles

    run = reference_run
    cycles = find_cycles(run.data)
    m = run.meta
    res = energy_of_run(run, cycles)
    sig = unc.noise_sigmas(run.data)
    rng = np.random.default_rng(SEED)
    base = run.data
    n = len(base)
    draws = []
    for _ in range(N_DRAWS):
        d_pt, d_ps = rng.normal(0.0, unc.U_PRESSURE_PA, 2)
        d_pa = rng.normal(0.0, unc.U_AMBIENT_PRESSURE_PA)
        data = base.copy()
        # measured absolute = gauge + nominal p_amb, so an ambient error shifts every pressure
        data["p_t"] = base["p_t"] + d_pt + d_pa + rng.normal(0.0, sig["p_t"], n)
        data["p_s"] = base["p_s"] + d_ps + d_pa + rng.normal(0.0, sig["p_s"], n)
        data["q_supply"] = base["q_supply"] * rng.normal(1.0, unc.U_FLOW_REL) + rng.normal(
            0.0, sig["q_supply"], n
        )
        bal = _balance(
            run,
            data,
            p_amb=m.ambient_pressure_pa + d_pa,
            t_amb=m.ambient_temperature_k + rng.normal(0.0, unc.U_AMBIENT_TEMPERATURE_K),
            v_t=m.tank_volume_l * 1e-3 * rng.normal(1.0, unc.U_TANK_VOLUME_REL),
            cycles=cycles,
        )
        draws.append(bal.cycles[["E_rec_J", "E_stored_J", "E_W_J", "efficiency"]].to_numpy())
    mc_std = np.std(np.array(draws), axis=0, ddof=1)  # (cycles, 4)
    linear = res.cycles[["E_rec_J_u", "E_stored_J_u", "E_W_J_u", "efficiency_u"]].to_numpy()
    np.testing.assert_allclose(linear, mc_std, rtol=MC_REL_TOL)


def test_a_systematic_offset_does_not_average_down():
    """Ten times longer at constant flow: E_W_u grows tenfold (systematic), noise only sqrt(10)."""

    def u_of(duration_s):
        t = np.round(np.arange(0, int(duration_s * 1000) + 1) * 0.001, 6)
        rng = np.random.default_rng(1)
        data = pd.DataFrame(
            {
                "t": t,
                "p_t": 1.0e5 + rng.normal(0, 400.0, t.size),
                "p_s": 7.0e5 + rng.normal(0, 400.0, t.size),
                "q_supply": np.full(t.size, 0.002),
            }
        )
        cycles = pd.DataFrame({"cycle": [1], "t_start": [0.0], "t_end": [t[-1]], "exhaust": "tank"})
        bal = run_balance(data, cycles, p_amb=1.0e5, t_amb=293.0, v_t=0.004)
        out = unc.propagate(bal, unc.noise_sigmas(data), p_amb=1.0e5, t_amb=293.0, v_t=0.004)
        e_w = out["E_W"].iloc[0]
        noise = math.sqrt(sum(v**2 for k, v in e_w.error_components().items() if "noise" in k.tag))
        return e_w.nominal_value, e_w.std_dev, noise

    e1, u1, n1 = u_of(1.0)
    e10, u10, n10 = u_of(10.0)
    assert e10 / e1 == pytest.approx(10.0, rel=1e-3)
    assert u10 / e10 == pytest.approx(u1 / e1, rel=1e-3)  # relative u stays put
    assert n10 / n1 == pytest.approx(math.sqrt(10.0), rel=0.05)  # random part: sqrt(N)


def test_offset_cancels_in_e_rec_of_an_uncharged_tank(reference_run):
    """E_rec = f(p_t) - f(p_t0): a tank offset enters only as V_t ln(p_t/p_t0)."""
    res = energy_of_run(reference_run)
    last = res.run
    v_t = reference_run.meta.tank_volume_l * 1e-3
    p_t = last["p_t_end_bar"] * 1e5 + reference_run.meta.ambient_pressure_pa
    p_t0 = last["p_t0_bar"] * 1e5 + reference_run.meta.ambient_pressure_pa
    offset_part = v_t * math.log(p_t / p_t0) * unc.U_PRESSURE_PA
    # the offset part alone is a lower bound of E_rec_u, and well below the naive
    # V_t (ln(p_t/p_amb) + 1) * u_p of an uncorrelated treatment
    assert offset_part < last["E_rec_J_u"] < v_t * (math.log(p_t / 1.01e5) + 1) * unc.U_PRESSURE_PA


def test_white_noise_estimate():
    rng = np.random.default_rng(7)
    t = np.arange(20000) * 1e-3
    y = 5e5 + 2e4 * np.sin(2 * np.pi * 0.5 * t) + rng.normal(0.0, 400.0, t.size)
    assert unc.white_noise_sigma(y) == pytest.approx(400.0, rel=0.05)
    y[100:200] = np.nan
    assert unc.white_noise_sigma(y) == pytest.approx(400.0, rel=0.05)
    assert unc.white_noise_sigma(np.zeros(100)) == 0.0


def test_sensor_constants_come_from_the_bench_contract():
    # bench-log-format.md: gauge 0-1 MPa, 1 % -> 0.01 MPa
    assert unc.U_PRESSURE_PA == 1.0e4
    assert unc.U_FLOW_REL == 0.03
    assert dataclasses.is_dataclass(unc.UNUSED_SENSORS[0])
