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


def _first_in(hits: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """Per window, the first of the increasing indices ``hits`` in ``[start, stop)``; -1 if none."""
    if hits.size == 0:
        return np.full(len(start), -1)
    j = np.searchsorted(hits, start, side="left")
    first = hits[np.minimum(j, hits.size - 1)]
    return np.where((j < hits.size) & (first < stop), first, -1)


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
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0
    # every cycle at once: sample indices of its start, end, and start of the retraction
    i0 = starts
    i1 = np.append(starts[1:], end_last)
    seg_end = np.maximum(i1, i0 + 1)
    ir = _first_in(np.flatnonzero(~v2), i0, seg_end)
    ir = np.where(ir >= 0, ir, i1)
    i_out = _first_in(np.flatnonzero(x >= stroke - END_TOLERANCE), i0, ir + 1)
    i_back = np.where(ir < i1, _first_in(np.flatnonzero(x <= END_TOLERANCE), ir, i1 + 1), -1)
    # samples with Val1 on in the retraction [ir, i1)
    n_tank = np.concatenate(([0], np.cumsum(v1)))
    n_tank = n_tank[i1] - n_tank[ir]
    # last valid tank pressure at or before the end
    valid_p_t = np.flatnonzero(~np.isnan(p_t))
    k = np.searchsorted(valid_p_t, np.minimum(i1, n - 1), side="right")
    p_t_end = (
        np.where(k > 0, p_t[valid_p_t[np.maximum(k - 1, 0)]], np.nan)
        if valid_p_t.size
        else np.full(len(starts), np.nan)
    )
    # furthest extension in [i0, seg_end): the windows tile [i0[0], seg_end[-1])
    n_finite = np.concatenate(([0], np.cumsum(np.isfinite(x))))
    n_finite = n_finite[seg_end] - n_finite[i0]
    x_max = np.fmax.reduceat(x[: seg_end[-1]], i0)  # NaN-ignoring, like np.nanmax
    t_end = np.where(i1 < n, t[np.minimum(i1, n - 1)], t[-1] + dt)
    t_ir = np.where(ir < n, t[np.minimum(ir, n - 1)], np.nan)
    values = {
        "cycle": np.arange(1, len(starts) + 1),
        "t_start": t[i0],
        "t_end": t_end,
        "extend_s": np.where(i_out >= 0, t[i_out] - t[i0], np.nan),
        "retract_s": np.where(i_back >= 0, t[i_back] - t[ir], np.nan),
        "exhaust": np.where(n_tank > 0, "tank", "ambient").astype(object),
        "p_t_end": p_t_end,
        "extend_phase_s": t_ir - t[i0],
        "retract_phase_s": t_end - t_ir,
        "tank_s": n_tank.astype(float) * dt,
        "t_retract": t_ir,
        "x_max": np.where(n_finite > 0, x_max, np.nan),
    }
    return pd.DataFrame({c: values[c] for c in CYCLE_COLUMNS})
