"""Energy formulas of the EER rig (Yu et al. 2021, Eqs. 12-14), as pure functions.

All pressures are absolute [Pa]; every function works on floats and on numpy
arrays alike. The definitions, and how they differ from the paper as printed,
are in ``docs/energy.md``.
"""

from __future__ import annotations

import numpy as np

from pipeline.constants import R_AIR

__all__ = [
    "R_AIR",
    "air_power",
    "efficiency",
    "eq12_energy",
    "recovered_energy",
    "sample_durations",
    "stored_energy",
    "tank_closed_exergy",
    "tank_flow_exergy",
    "window_integral",
]


def tank_flow_exergy(p_t, v_t, p_amb):
    """Flow exergy of the air in a tank at ambient temperature [J].

    ``p_t V_t ln(p_t / p_amb)``: the mass in the tank, ``p_t V_t / (R T_amb)``,
    times the isothermal flow exergy per unit mass ``R T_amb ln(p_t / p_amb)``
    (the paper's Eq. 12 with ``p_amb V_amb = p_t V_t``).

    Parameters
    ----------
    p_t : float or ndarray
        Tank pressure, absolute [Pa].
    v_t : float
        Tank volume [m^3].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    float or ndarray
        Exergy [J].
    """
    return p_t * v_t * np.log(p_t / p_amb)


def tank_closed_exergy(p_t, v_t, p_amb):
    """Exergy of the air in a closed tank at ambient temperature [J].

    ``V_t [p_t ln(p_t / p_amb) - (p_t - p_amb)]``: the work an isothermal
    expansion of the tank's air to ``p_amb`` delivers beyond pushing back the
    atmosphere (non-flow exergy). Always below :func:`tank_flow_exergy`.

    Parameters
    ----------
    p_t : float or ndarray
        Tank pressure, absolute [Pa].
    v_t : float
        Tank volume [m^3].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    float or ndarray
        Exergy [J].
    """
    return v_t * (p_t * np.log(p_t / p_amb) - (p_t - p_amb))


def eq12_energy(p_t, v_amb, p_amb):
    """The paper's Eq. 12 as printed: ``p_amb V_amb ln(p_t / p_amb)`` [J].

    With ``V_amb`` the volume the *recovered* air takes at a standard state
    (here: ANR, from the tank flow meter) this counts only the air that
    flowed in, not the air the tank held at the start; see ``docs/energy.md``.

    Parameters
    ----------
    p_t : float or ndarray
        Tank pressure, absolute [Pa].
    v_amb : float or ndarray
        Volume of the recovered air at the standard state [m^3].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    float or ndarray
        Energy [J].
    """
    return p_amb * v_amb * np.log(p_t / p_amb)


def recovered_energy(p_t, p_t0, v_t, p_amb):
    """Recovered energy ``E_rec`` (Eq. 12 as flow exergy, relative to the run start) [J].

    ``E_rec = p_t V_t ln(p_t/p_amb) - p_t0 V_t ln(p_t0/p_amb)``.

    Parameters
    ----------
    p_t : float or ndarray
        Tank pressure at the instant of interest, absolute [Pa].
    p_t0 : float
        Tank pressure at the run's start, absolute [Pa].
    v_t : float
        Tank volume [m^3].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    float or ndarray
        Recovered energy [J].
    """
    return tank_flow_exergy(p_t, v_t, p_amb) - tank_flow_exergy(p_t0, v_t, p_amb)


def stored_energy(p_t, p_t0, v_t, p_amb):
    """Closed-tank exergy ``E_stored`` gained since the run start [J].

    ``E_stored = V_t [p_t ln(p_t/p_amb) - (p_t - p_amb)]`` minus the same at ``p_t0``.

    Parameters
    ----------
    p_t : float or ndarray
        Tank pressure at the instant of interest, absolute [Pa].
    p_t0 : float
        Tank pressure at the run's start, absolute [Pa].
    v_t : float
        Tank volume [m^3].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    float or ndarray
        Stored exergy [J].
    """
    return tank_closed_exergy(p_t, v_t, p_amb) - tank_closed_exergy(p_t0, v_t, p_amb)


def air_power(q, p, p_amb, t_amb):
    """Air power of a mass flow of compressed air at ambient temperature [W].

    ``R T_amb q ln(p / p_amb)`` (isothermal flow exergy rate, the integrand
    of Eq. 14 in its dimensionally consistent form).

    Parameters
    ----------
    q : float or ndarray
        Mass flow [kg/s].
    p : float or ndarray
        Pressure of the flowing air, absolute [Pa].
    p_amb : float
        Ambient pressure, absolute [Pa].
    t_amb : float
        Ambient temperature (= supply air temperature) [K].

    Returns
    -------
    float or ndarray
        Air power [W].
    """
    return R_AIR * t_amb * q * np.log(p / p_amb)


def sample_durations(t):
    """Time each sample stands for on its clock (left rectangle rule) [s].

    ``dt_i = t_{i+1} - t_i``; the last sample gets the median step. Summing
    ``f_i dt_i`` over ``t_a <= t_i < t_b`` makes integrals over adjacent
    windows add up exactly to the integral over their union.

    Parameters
    ----------
    t : ndarray
        Sample times, increasing [s].

    Returns
    -------
    ndarray
        Durations [s], same length as ``t``.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return t.copy()
    if t.size == 1:
        return np.zeros(1)
    dt = np.diff(t)
    return np.append(dt, np.median(dt))


def window_integral(t, f, t_a, t_b, *, dt=None):
    """Integral of ``f`` over ``[t_a, t_b)`` from its valid (finite) samples.

    NaN samples (logger gaps) contribute nothing; their duration is returned
    so the caller can report it. Nothing is interpolated. ``t_a`` and ``t_b``
    may be arrays (many windows at once, e.g. one per cycle).

    Parameters
    ----------
    t : ndarray
        Sample times, increasing [s].
    f : ndarray
        Integrand at the samples [unit of f].
    t_a, t_b : float or ndarray
        Window(s) [s]; a sample belongs to one when ``t_a <= t < t_b``.
    dt : ndarray, optional
        ``sample_durations(t)`` [s], when the caller already has it (several
        integrals on one clock); computed from ``t`` when not given.

    Returns
    -------
    integral : float or ndarray
        ``sum f_i dt_i`` over the window's valid samples [unit of f times s].
    missing_s : float or ndarray
        Time within the window covered by NaN samples [s].
    """
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)
    dt = sample_durations(t) if dt is None else dt
    valid = np.isfinite(f)
    if valid.all():  # no gap (the usual case): the same sums, without the masking
        done = np.concatenate(([0.0], np.cumsum(f * dt)))
        lost = np.zeros(t.size + 1)
    else:
        done = np.concatenate(([0.0], np.cumsum(np.where(valid, f * dt, 0.0))))
        lost = np.concatenate(([0.0], np.cumsum(np.where(valid, 0.0, dt))))
    i_a = np.searchsorted(t, t_a, side="left")
    i_b = np.searchsorted(t, t_b, side="left")
    integral, missing = done[i_b] - done[i_a], lost[i_b] - lost[i_a]
    if np.ndim(integral) == 0:
        return float(integral), float(missing)
    return integral, missing


def efficiency(e_rec, e_w):
    """Recovery efficiency ``eta = E_rec / E_W`` (Eq. 13 as a fraction, not percent).

    Parameters
    ----------
    e_rec : float or ndarray
        Recovered energy [J].
    e_w : float or ndarray
        Consumed (supply air) energy [J].

    Returns
    -------
    float or ndarray
        Efficiency [-]; NaN where ``e_w`` is not positive.
    """
    e_rec = np.asarray(e_rec, dtype=float)
    e_w = np.asarray(e_w, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(e_w > 0, e_rec / e_w, np.nan)
    return eta[()] if eta.ndim == 0 else eta
