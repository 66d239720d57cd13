"""Cut a run (measured or simulated) into working cycles.

A cycle starts when Val2 is energised (extension) and ends when the next one
starts; the last one ends when the controller switches every valve off (or at
the end of the data). Within a cycle the retraction starts when Val2 goes off.
Chamber a exhausted into the tank during a retraction when Val1 was
energised at any time in it (``exhaust = 'tank'``), otherwise to ambient.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: Distance from the stroke ends that counts as "arrived" [m] (the bench's
#: controller uses 199.5 mm and 0.5 mm on its 200 mm stroke).
END_TOLERANCE = 0.5e-3

CYCLE_COLUMNS = (
    "cycle",
    "t_start",
    "t_end",
    "extend_s",
    "retract_s",
    "exhaust",
    "p_t_end",
    "extend_phase_s",
    "retract_phase_s",
    "tank_s",
    "t_retract",
    "x_max",
)


def _rising(v: np.ndarray) -> np.ndarray:
    v = v.astype(bool)
    idx = np.flatnonzero(v[1:] & ~v[:-1]) + 1
    return np.concatenate(([0], idx)) if v[0] else idx


def _first(mask: np.ndarray, start: int, stop: int) -> int | None:
    hits = np.flatnonzero(mask[start:stop])
    return int(start + hits[0]) if len(hits) else None


def _last_valid(values: np.ndarray, i: int) -> float:
    """The last non-NaN value at or before index ``i`` (NaN when there is none)."""
    valid = np.flatnonzero(~np.isnan(values[: i + 1]))
    return float(values[valid[-1]]) if len(valid) else float("nan")


def find_cycles(data: pd.DataFrame, stroke: float = 0.2) -> pd.DataFrame:
    """Find every working cycle of a run table.

    Parameters
    ----------
    data : pandas.DataFrame
        Run table (``t`` [s], ``x`` [m], ``p_t`` [Pa abs], ``val1..3`` bool).
    stroke : float
        Cylinder stroke [m]; the extension has arrived at ``stroke - 0.5 mm``.

    Returns
    -------
    pandas.DataFrame
        One row per cycle: ``cycle`` (1-based), ``t_start``, ``t_end`` [s];
        ``extend_s`` (Val2 on until the piston reaches the stroke end) and
        ``retract_s`` (Val2 off until it is back within 0.5 mm of 0) [s], NaN
        when it never arrives; ``exhaust`` (``tank`` or ``ambient``);
        ``p_t_end`` tank pressure at the cycle's end [Pa abs]; the valve phase
        durations ``extend_phase_s``, ``retract_phase_s`` [s]; ``tank_s`` time
        Val1 was on during the retraction [s]; ``t_retract`` start of the
        retraction [s]; ``x_max`` furthest extension [m].
    """
    t = data["t"].to_numpy(dtype=float)
    x = data["x"].to_numpy(dtype=float)
    p_t = data["p_t"].to_numpy(dtype=float)
    v1 = data["val1"].to_numpy(dtype=bool)
    v2 = data["val2"].to_numpy(dtype=bool)
    v3 = data["val3"].to_numpy(dtype=bool)
    n = len(t)
    starts = _rising(v2) if n else np.array([], dtype=int)
    if len(starts) == 0:
        return pd.DataFrame(columns=list(CYCLE_COLUMNS))
    all_off = ~(v1 | v2 | v3)
    stop = _first(all_off, int(starts[-1]), n)
    end_last = stop if stop is not None else n - 1
    bounds = [*starts.tolist(), end_last]
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0
    rows = []
    for k in range(len(starts)):
        i0, i1 = bounds[k], bounds[k + 1]
        seg_end = max(i1, i0 + 1)
        ir = _first(~v2, i0, seg_end)
        ir = ir if ir is not None else i1
        i_out = _first(x >= stroke - END_TOLERANCE, i0, ir + 1)
        i_back = _first(x <= END_TOLERANCE, ir, i1 + 1) if ir < i1 else None
        tank = v1[ir:i1]
        xs = x[i0:seg_end]
        t_end = t[i1] if i1 < n else t[-1] + dt
        rows.append(
            {
                "cycle": k + 1,
                "t_start": t[i0],
                "t_end": t_end,
                "extend_s": t[i_out] - t[i0] if i_out is not None else np.nan,
                "retract_s": t[i_back] - t[ir] if i_back is not None else np.nan,
                "exhaust": "tank" if tank.any() else "ambient",
                "p_t_end": _last_valid(p_t, min(i1, n - 1)),
                "extend_phase_s": t[ir] - t[i0] if ir < n else np.nan,
                "retract_phase_s": t_end - t[ir] if ir < n else np.nan,
                "tank_s": float(tank.sum()) * dt,
                "t_retract": t[ir] if ir < n else np.nan,
                "x_max": float(np.nanmax(xs)) if np.isfinite(xs).any() else np.nan,
            }
        )
    return pd.DataFrame(rows, columns=list(CYCLE_COLUMNS))
