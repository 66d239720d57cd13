"""Validation metrics of a simulated run against its measurement (pure functions).

Definitions (docs/calibration.md):

* ``nrmse_<s>``: RMSE of simulated minus measured signal ``s`` over the valid samples
  of the measured time base, divided by the measured signal's range (max - min)
  [-, a ratio]; a simulation shorter than the measurement holds its last value.
* ``nrmse_cyc_<s>``: the same, but each simulated cycle k is shifted in time so that it
  starts with measured cycle k; only cycles present in both count. Shape error is
  told apart from accumulated timing drift.
* ``t_3cycles_err_pct``: (simulated - measured) time from the start of cycle 1 to the end
  of cycle 3 [% of measured].
* ``cycles_to_setting``: the cycle whose recovery retraction released val1 before the
  piston was home (the controller's "tank reached its setting", or its stall
  watchdog), from ``pipeline.energy.balance.setting_cycle``; NaN if none.
* ``p_t_end_err_bar``: simulated minus measured tank pressure at the end of the last
  cycle [bar].
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.bench_units import PA_PER_BAR
from pipeline.energy.balance import setting_cycle
from pipeline.schema import METRIC_SIGNALS  # the scored signals


def on_time_base(
    t_target: np.ndarray, t_src: np.ndarray, y_src: np.ndarray, hold: bool = False
) -> np.ndarray:
    """Linear interpolation of ``y_src(t_src)`` at ``t_target``.

    Outside the source span: NaN, or with ``hold`` the first/last value (a simulation
    that ended early rests where it stopped, all valves off).
    """
    t_src = np.asarray(t_src, dtype=float)
    y_src = np.asarray(y_src, dtype=float)
    ok = np.isfinite(y_src)
    if ok.sum() < 2:
        return np.full(np.shape(t_target), np.nan)
    if hold:
        return np.interp(t_target, t_src[ok], y_src[ok])
    return np.interp(t_target, t_src[ok], y_src[ok], left=np.nan, right=np.nan)


def signal_range(y: np.ndarray) -> float:
    """Range of the finite values of a measured signal [its unit]."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return float(y.max() - y.min()) if y.size else np.nan


def nrmse(measured: np.ndarray, simulated: np.ndarray, value_range: float | None = None) -> float:
    """RMSE over samples where both are finite, divided by the measured range [-]."""
    m = np.asarray(measured, dtype=float)
    s = np.asarray(simulated, dtype=float)
    ok = np.isfinite(m) & np.isfinite(s)
    rng = signal_range(m) if value_range is None else value_range
    if not ok.any() or not np.isfinite(rng) or rng <= 0:
        return np.nan
    return float(np.sqrt(np.mean((s[ok] - m[ok]) ** 2)) / rng)


def cycle_aligned(
    t: np.ndarray,
    cycles_exp: pd.DataFrame,
    t_sim: np.ndarray,
    y_sim: np.ndarray,
    cycles_sim: pd.DataFrame,
) -> np.ndarray:
    """Simulated signal on the measured time base, each cycle shifted to start with its measured one.

    Parameters
    ----------
    t : ndarray
        Measured time base [s].
    cycles_exp, cycles_sim : DataFrame
        ``find_cycles`` tables of measurement and simulation.
    t_sim, y_sim : ndarray
        Simulated time [s] and signal [its unit].

    Returns
    -------
    ndarray
        Same length as ``t``: inside measured cycle k (matched in the simulation),
        ``y_sim(t + t_start_sim[k] - t_start_exp[k])``; NaN elsewhere.
    """
    out = np.full(np.shape(t), np.nan)
    n = min(len(cycles_exp), len(cycles_sim))
    for k in range(n):
        t0e, t1e = float(cycles_exp["t_start"].iloc[k]), float(cycles_exp["t_end"].iloc[k])
        shift = float(cycles_sim["t_start"].iloc[k]) - t0e
        sel = (t >= t0e) & (t < t1e)
        out[sel] = on_time_base(t[sel] + shift, t_sim, y_sim)
    return out


def time_n_cycles(cycles: pd.DataFrame, n: int = 3) -> float:
    """Time from the start of cycle 1 to the end of cycle ``n`` [s]; NaN with fewer cycles."""
    if len(cycles) < n:
        return np.nan
    return float(cycles["t_end"].iloc[n - 1] - cycles["t_start"].iloc[0])


def p_t_end(data: pd.DataFrame, cycles: pd.DataFrame) -> float:
    """Tank pressure at the end of the last cycle [Pa abs] (last finite sample if no cycle)."""
    if not cycles.empty and np.isfinite(cycles["p_t_end"].iloc[-1]):
        return float(cycles["p_t_end"].iloc[-1])
    p = data["p_t"].to_numpy(dtype=float)
    p = p[np.isfinite(p)]
    return float(p[-1]) if p.size else np.nan


def run_metrics(
    measured: pd.DataFrame,
    simulated: pd.DataFrame,
    cycles_exp: pd.DataFrame,
    cycles_sim: pd.DataFrame,
) -> dict[str, float]:
    """Every metric of one run in one mode (see the module docstring)."""
    t = measured["t"].to_numpy(dtype=float)
    t_sim = simulated["t"].to_numpy(dtype=float)
    out: dict[str, float] = {}
    for s in METRIC_SIGNALS:
        m = measured[s].to_numpy(dtype=float)
        y = simulated[s].to_numpy(dtype=float)
        rng = signal_range(m)
        out[f"nrmse_{s}"] = nrmse(m, on_time_base(t, t_sim, y, hold=True), rng)
        out[f"nrmse_cyc_{s}"] = nrmse(m, cycle_aligned(t, cycles_exp, t_sim, y, cycles_sim), rng)
    t3e, t3s = time_n_cycles(cycles_exp), time_n_cycles(cycles_sim)
    out["t_3cycles_exp_s"] = t3e
    out["t_3cycles_sim_s"] = t3s
    out["t_3cycles_err_pct"] = 100.0 * (t3s - t3e) / t3e if np.isfinite(t3e) else np.nan
    out["cycles_to_setting_sim"] = setting_cycle(simulated, cycles_sim)
    out["cycles_to_setting_exp"] = setting_cycle(measured, cycles_exp)
    out["n_cycles_sim"] = float(len(cycles_sim))
    out["n_cycles_exp"] = float(len(cycles_exp))
    out["p_t_end_err_bar"] = (p_t_end(simulated, cycles_sim) - p_t_end(measured, cycles_exp)) / (
        PA_PER_BAR
    )
    return out
