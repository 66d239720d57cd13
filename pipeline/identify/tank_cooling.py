"""The tank's heat-transfer coefficient h_t from its closed-volume cooling.

Between the check valve shutting (Val1 de-energised: chamber a's exhaust goes to the
silencer, the tank is closed) and the next recovery stroke, the tank holds a fixed
mass m of air whose temperature relaxes to the ambient T_amb through its wall
(the model's tank energy balance, docs/model.md):

    m c_v dT/dt = -h_t S_t (T - T_amb),   p = m R T / V_t

so p(t) = p_inf + (p_0 - p_inf) exp(-t / tau) with tau = m c_v / (h_t S_t) and
m = p_inf V_t / (R T_amb), i.e.

    h_t = p_inf V_t / ((kappa - 1) T_amb tau S_t)

with S_t = k_St V_t^(2/3) the model's tank wall area. Each closed phase long enough
(:data:`MIN_PHASE_S`) gets a three-parameter exponential fit from :data:`SETTLE_S`
after the valve switch; the run's h_t is the inverse-variance weighted mean of its
phases, with the phases' scatter as its error where it is larger. A tank that leaks
would read as faster cooling (larger h_t); a phase whose fit does not converge, or
whose pressure does not fall, is left out.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import curve_fit

#: time after the Val1 switch before the phase is fitted [s] (the valve and the
#: check valve have closed, the exhaust line's transient has passed)
SETTLE_S = 0.03
#: shortest closed phase fitted [s]
MIN_PHASE_S = 0.3
#: a phase's pressure must fall by at least this much to carry a time constant [Pa]
MIN_DROP_PA = 3.0e3


def closed_phases(t: np.ndarray, val1: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [start, stop) of the tank's closed phases after a recovery stroke.

    Each starts :data:`SETTLE_S` after a Val1 switch-off and ends at the next switch-on
    (or the end of the log); phases shorter than :data:`MIN_PHASE_S` are dropped.
    """
    on = np.asarray(val1) > 0.5
    edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
    offs = [i for i in edges if not on[i]]
    ons = [i for i in edges if on[i]]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    out = []
    for a in offs:
        later = [i for i in ons if i > a]
        b = later[0] if later else t.size
        a2 = a + round(SETTLE_S / dt)
        if b - a2 > 0 and t[b - 1] - t[a2] >= MIN_PHASE_S:
            out.append((a2, b))
    return out


def _decay(tt, p_inf, dp, tau):
    return p_inf + dp * np.exp(-tt / tau)


def phase_fit(t: np.ndarray, p_t: np.ndarray) -> tuple[float, float, float] | None:
    """(p_inf [Pa], tau [s], se_tau [s]) of one closed phase, or None where the
    pressure does not fall by :data:`MIN_DROP_PA` or the fit fails."""
    ok = np.isfinite(p_t)
    tt, y = t[ok] - t[ok][0], p_t[ok]
    if y.size < 50 or y[: y.size // 10].mean() - y[-y.size // 10 :].mean() < MIN_DROP_PA:
        return None
    span = float(tt[-1])
    try:
        p, cov = curve_fit(
            _decay, tt, y, p0=[y[-1] - 0.1 * (y[0] - y[-1]), 1.1 * (y[0] - y[-1]), span],
            bounds=([0.0, 0.0, 1e-3], [np.inf, np.inf, 1e3]), maxfev=5000,
        )
    except (RuntimeError, ValueError):
        return None
    se = float(math.sqrt(cov[2, 2])) if np.isfinite(cov[2, 2]) else math.inf
    if not (np.isfinite(p).all() and math.isfinite(se)) or se > p[2]:
        return None
    return float(p[0]), float(p[2]), se


def tank_h(run, kappa: float, k_st: float) -> dict | None:
    """h_t of one run from its closed phases.

    Parameters
    ----------
    run : Run
        Table in SI (``t`` [s], ``p_t`` absolute [Pa], ``val1``), metadata with
        ``tank_volume_l`` and ``ambient_temperature_k``.
    kappa : float
        Ratio of specific heats [-] (the model's).
    k_st : float
        Tank wall-area factor k_St [m^2 / m^2] (S_t = k_St V_t^(2/3), the model's).

    Returns
    -------
    dict or None
        ``h_t`` and ``se_h_t`` [W/(m^2 K)], ``n_phases``, ``taus_s`` [s]; None without
        a usable phase (no recovery, or too short).
    """
    d = run.data
    if "val1" not in d or "p_t" not in d:
        return None
    t = d["t"].to_numpy(dtype=float)
    p_t = d["p_t"].to_numpy(dtype=float)
    v_t = float(run.meta.tank_volume_l) * 1e-3
    s_t = k_st * v_t ** (2.0 / 3.0)
    t_amb = float(run.meta.ambient_temperature_k)
    hs, ses, taus = [], [], []
    for a, b in closed_phases(t, d["val1"].to_numpy(dtype=float)):
        fit = phase_fit(t[a:b], p_t[a:b])
        if fit is None:
            continue
        p_inf, tau, se_tau = fit
        h = p_inf * v_t / ((kappa - 1.0) * t_amb * tau * s_t)
        hs.append(h)
        ses.append(h * se_tau / tau)
        taus.append(tau)
    if not hs:
        return None
    h, se = np.array(hs), np.array(ses)
    w = 1.0 / se**2
    mean = float(np.sum(w * h) / np.sum(w))
    err = float(math.sqrt(1.0 / np.sum(w)))
    if h.size > 1:
        err = max(err, float(np.std(h, ddof=1) / math.sqrt(h.size)))
    return {"h_t": mean, "se_h_t": err, "n_phases": int(h.size), "taus_s": taus}
