"""Standard uncertainties of the energies, propagated from the sensor accuracies.

Error model (``docs/energy.md`` explains each choice):

- **Systematic, the same for every sample of a run** (they do not average
  down): the offset of each pressure sensor, the gain of the supply flow
  sensor, the ambient pressure and temperature taken from the metadata, the
  tank volume. Each is one ``uncertainties`` variable per run, shared by every
  cycle of that run, so cumulative values and the efficiency get the right
  correlations (an offset cancels partly in ``E_rec = f(p_t) - f(p_t0)``).
- **Random, independent from sample to sample**: the sensors' white noise,
  estimated from the run itself (:func:`white_noise_sigma`). It averages down
  as ``sigma / sqrt(n)`` in a window mean and as ``sigma dt sqrt(n)`` in an
  integral.
- **Logger gaps**: the estimated energy of the supply air in the missing
  samples (``E_W_gap_J``) enters ``E_W_u`` as one standard uncertainty.

Every maximum error from a data sheet (or an assumption stated as one) is
used as the standard uncertainty itself, as ``pipeline.sensors`` does for
every module: conservative by a factor sqrt(3) against reading it as the
half-width of a rectangular distribution. Propagation is linear (first
order, ``uncertainties``); ``tests/test_energy_uncertainty.py`` checks it
against a Monte Carlo of the same error model.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from uncertainties import ufloat, wrap

from pipeline.constants import RHO_ANR
from pipeline.energy import formulas as f
from pipeline.sensors import DISPLACEMENT, FLOW_RELATIVE_ACCURACY, FORCE, PRESSURE

#: pressure sensors: 1 % of the 0-1 MPa gauge full scale = 0.01 MPa, as a
#: systematic offset per sensor and run [Pa]
U_PRESSURE_PA = PRESSURE.accuracy
#: ASSUMPTION shared with the calibration (the bench doc states no flow
#: accuracy): 3 % of reading, a systematic gain error per run [-]
U_FLOW_REL = FLOW_RELATIVE_ACCURACY
#: ASSUMPTION: the metadata give the ambient pressure to the nearest 1 kPa [Pa]
U_AMBIENT_PRESSURE_PA = 500.0
#: ASSUMPTION: ambient (= supply air, paper assumption 3) temperature [K]
U_AMBIENT_TEMPERATURE_K = 1.0
#: ASSUMPTION: nominal tank volume 2 % (vessel tolerance, hose and fitting volume) [-]
U_TANK_VOLUME_REL = 0.02
#: not used by any energy (listed so that the omission is visible): x [m], force [N]
UNUSED_SENSORS = (DISPLACEMENT, FORCE)

_recovered = wrap(f.recovered_energy)
_eq12 = wrap(f.eq12_energy)
_stored = wrap(f.stored_energy)


def white_noise_sigma(y) -> float:
    """Standard deviation of the white noise on a sampled signal [unit of y].

    From the second differences, which cancel any signal that is smooth on
    the sample clock: ``var(d2 y) = 6 sigma^2`` for white noise, estimated
    robustly (1.4826 MAD). Exact zeros (a signal held at a clipped or idle
    value) are left out. NaN samples are skipped.

    Parameters
    ----------
    y : ndarray
        Samples on a uniform clock [any unit].

    Returns
    -------
    float
        Noise standard deviation; 0 when there is not enough data.
    """
    y = np.asarray(y, dtype=float)
    d2 = np.diff(y, 2)
    d2 = d2[np.isfinite(d2) & (d2 != 0)]
    if d2.size < 10:
        return 0.0
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / math.sqrt(6.0))


def noise_sigmas(data: pd.DataFrame) -> dict[str, float]:
    """White-noise standard deviation of ``p_t``, ``p_s`` [Pa] and ``q_supply`` [kg/s]."""
    return {
        name: white_noise_sigma(data[name].to_numpy(dtype=float)) if name in data else 0.0
        for name in ("p_t", "p_s", "q_supply")
    }


def propagate(balance, sigmas, *, p_amb, t_amb, v_t) -> pd.DataFrame:
    """Cumulative energies per cycle as ``uncertainties`` numbers.

    Parameters
    ----------
    balance : pipeline.energy.balance.Balance
        Nominal balance of the run.
    sigmas : dict
        White-noise standard deviations ``p_t``, ``p_s`` [Pa], ``q_supply`` [kg/s].
    p_amb : float
        Ambient pressure, absolute [Pa].
    t_amb : float
        Ambient temperature [K].
    v_t : float
        Tank volume [m^3].

    Returns
    -------
    DataFrame
        Columns ``E_rec``, ``E_stored``, ``E_W`` [J], ``efficiency`` [-] and
        ``E_eq12`` [J] (Eq. 12 as printed, ``V_amb`` = the recovered air at
        ANR from the tank flow meter); ``uncertainties`` numbers or NaN, one
        row per cycle.
    """
    d_pt = ufloat(0.0, U_PRESSURE_PA, "tank pressure sensor")
    d_ps = ufloat(0.0, U_PRESSURE_PA, "supply pressure sensor")
    d_pa = ufloat(0.0, U_AMBIENT_PRESSURE_PA, "ambient pressure")
    d_tk = ufloat(0.0, U_AMBIENT_TEMPERATURE_K, "ambient temperature")
    g_q = ufloat(1.0, U_FLOW_REL, "supply flow sensor")
    g_v = ufloat(1.0, U_TANK_VOLUME_REL, "tank volume")
    g_qt = ufloat(1.0, U_FLOW_REL, "tank flow sensor")
    # measured absolute pressure = gauge + nominal p_amb; true = measured + offset + d_pa
    pa = p_amb + d_pa
    cyc = balance.cycles
    s_pt = sigmas.get("p_t", 0.0)
    p0 = None
    if np.isfinite(balance.p_t0):
        p0 = _noisy(balance.p_t0, s_pt / math.sqrt(max(balance.n_p_t0, 1))) + d_pt + d_pa
    rows = []
    e_w = 0.0
    for row in cyc.itertuples(index=False):
        rec = stored = eq12 = np.nan
        if p0 is not None and np.isfinite(row.p_t_end):
            pk = _noisy(row.p_t_end, s_pt / math.sqrt(max(row.n_p_t_end, 1))) + d_pt + d_pa
            rec = _recovered(pk, p0, v_t * g_v, pa)
            stored = _stored(pk, p0, v_t * g_v, pa)
            if np.isfinite(row.m_tank_kg):
                eq12 = _eq12(pk, row.m_tank_kg * g_qt / RHO_ANR, pa)
        if np.isfinite(row.dE_W_J) and not (isinstance(e_w, float) and np.isnan(e_w)):
            rand = math.sqrt(
                row.a2 * sigmas.get("q_supply", 0.0) ** 2 + row.b2 * sigmas.get("p_s", 0.0) ** 2
            )
            incr = (row.dE_W_J + row.s_ps * d_ps + row.s_pamb * d_pa) * g_q * (1 + d_tk / t_amb)
            if rand > 0:
                incr = incr + ufloat(0.0, rand, "supply noise")
            if row.E_W_gap_J > 0:
                incr = incr + ufloat(0.0, row.E_W_gap_J, "logger gaps")
            e_w = e_w + incr
        else:
            e_w = np.nan
        eta = np.nan
        if not _isnan(rec) and not _isnan(e_w) and e_w.nominal_value > 0:
            eta = rec / e_w
        rows.append(
            {"E_rec": rec, "E_stored": stored, "E_W": e_w, "efficiency": eta, "E_eq12": eq12}
        )
    return pd.DataFrame(rows, columns=["E_rec", "E_stored", "E_W", "efficiency", "E_eq12"])


def _noisy(value: float, u: float):
    """``value`` with its own random error ``u`` (a plain float when ``u`` is 0)."""
    return ufloat(value, u, "tank pressure noise") if u > 0 else value


def _isnan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)


def std_dev(v) -> float:
    """Standard uncertainty of an ``uncertainties`` number (NaN for NaN)."""
    return float("nan") if _isnan(v) else float(v.std_dev)


def dominant_source(v) -> str:
    """Tag of the error source contributing most to ``v`` ('' for NaN or exact)."""
    if _isnan(v):
        return ""
    comps = v.error_components()
    if not comps:
        return ""
    var, _ = max(comps.items(), key=lambda kv: abs(kv[1]))
    return var.tag or ""
