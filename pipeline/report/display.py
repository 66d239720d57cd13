"""Display conventions shared by the static (matplotlib) and interactive (plotly) figures
of the report: each source's colour, display units, residuals on the measured time base.

Its own module so that ``figures`` and ``interactive`` both import it and not each other.
"""

from __future__ import annotations

import numpy as np

#: Colours: measurement black, each simulation mode its own colour.
COLORS = {"measured": "black", "replay": "tab:blue", "predict": "tab:orange"}


def to_display(signal: str, values, p_amb: float) -> np.ndarray:
    """Convert a run-table column to display units.

    Parameters
    ----------
    signal : str
        ``x`` or a pressure column.
    values : array_like
        SI values: position [m] or absolute pressure [Pa].
    p_amb : float
        Ambient pressure, absolute [Pa].

    Returns
    -------
    ndarray
        Position [mm] or gauge pressure [bar].
    """
    v = np.asarray(values, dtype=float)
    if signal == "x":
        return v * 1e3
    return (v - p_amb) / 1e5


def residual(t_meas, y_meas, t_sim, y_sim) -> np.ndarray:
    """Simulated minus measured on the measured time base (NaN where not comparable).

    Parameters
    ----------
    t_meas, y_meas : array_like
        Measured time [s] and values (NaN for dropped samples).
    t_sim, y_sim : array_like
        Simulated time [s] (increasing) and values, same unit.
    """
    t_meas = np.asarray(t_meas, float)
    y_meas = np.asarray(y_meas, float)
    t_sim = np.asarray(t_sim, float)
    y_sim = np.asarray(y_sim, float)
    ok = np.isfinite(t_sim) & np.isfinite(y_sim)
    if ok.sum() < 2:
        return np.full_like(y_meas, np.nan)
    sim_on_meas = np.interp(t_meas, t_sim[ok], y_sim[ok], left=np.nan, right=np.nan)
    return sim_on_meas - y_meas
