"""Valve dead times from command to pressure response.

At a Val2 switch-on (supply into chamber a) p_a starts to rise, and at a Val3 switch-on
(supply into chamber b) p_b does. The dead time of the valve is the time from the
command to the first sample whose pressure exceeds its level before the command by
:data:`RISE_PA` or :data:`RISE_NOISE` times the pre-command noise (whichever is larger),
less the pressure sensors' measured lag. The choked inflow into a dead volume raises the
pressure by kilopascals within a fraction of a millisecond, so the threshold adds less
than a sample (1 ms at 1 kHz) of bias; the result is a start value for the fit's valve
delays ``d_v2``, ``d_v3``, which stay free (the model's delay and the bench's may also
differ by the valve's spool travel).
"""

from __future__ import annotations

import numpy as np

#: pressure rise that marks the response [Pa]
RISE_PA = 5.0e3
#: ... or this many standard deviations of the pre-command noise
RISE_NOISE = 6.0
#: the window before the command that gives the level and the noise [s]
PRE_S = 0.02
#: systematic standard uncertainty of a pooled dead time [s]: the response falls anywhere
#: within the 1 ms sample period, and the threshold's rise time and the lag's error
#: add to it (no average over switch-ons removes them)
SYSTEMATIC_S = 5.0e-4
#: the longest dead time looked for [s]

MAX_DELAY_S = 0.1
#: valve -> the chamber whose pressure answers its switch-on
RESPONSE = {"val2": ("p_a", "d_v2"), "val3": ("p_b", "d_v3")}


def dead_times(run, lag_s: float = 0.0) -> dict[str, list[float]]:
    """Each valve's dead times [s] at its switch-ons in one run (``d_v2``, ``d_v3``)."""
    d = run.data
    t = d["t"].to_numpy(dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    pre, span = max(round(PRE_S / dt), 3), round(MAX_DELAY_S / dt)
    out: dict[str, list[float]] = {}
    for valve, (signal, name) in RESPONSE.items():
        if valve not in d or signal not in d:
            continue
        on = d[valve].to_numpy(dtype=float) > 0.5
        p = d[signal].to_numpy(dtype=float)
        edges = np.flatnonzero(on[1:] & ~on[:-1]) + 1
        found = []
        for e in edges:
            if e - pre < 0 or e + span > t.size:
                continue
            before = p[e - pre : e]
            if not np.isfinite(before).all():
                continue
            noise = 1.4826 * float(np.median(np.abs(before - np.median(before))))
            level = float(np.median(before))
            after = p[e : e + span] - level
            hit = np.flatnonzero(after > max(RISE_PA, RISE_NOISE * noise))
            if hit.size:
                found.append(float(t[e + hit[0]] - t[e]) - lag_s)
        out[name] = found
    return out


def run_dead_times(run, lag_s: float = 0.0) -> dict[str, tuple[float, float]]:
    """(median, standard error) of each valve's dead times in one run [s]; the error is
    the half 16-84 % spread over sqrt(n), floored at half a sample period."""
    dt = float(np.median(np.diff(run.data["t"].to_numpy(dtype=float))))
    out = {}
    for name, vals in dead_times(run, lag_s).items():
        if len(vals) >= 2:
            v = np.asarray(vals)
            half = 0.5 * (np.percentile(v, 84) - np.percentile(v, 16))
            out[name] = (float(np.median(v)), max(float(half / np.sqrt(v.size)), 0.5 * dt))
    return out
