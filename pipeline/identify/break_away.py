"""The break-away force f_s from the strokes' departures from the end stops.

Before a stroke starts, the piston rests at a stop while the valve switch reverses the
pneumatic force. Once that force no longer presses into the stop, the seals hold the
piston by static friction, and the force sensor reads no load inertia (the load is
still), so the piston's balance (the model's Eq. 9) at rest is

    F_f = (p_a - p_amb) A_a - (p_b - p_amb) A_b + F_0 - F_sensor

(the readings corrected with the end-stop gains and offset). F_f grows with the
pressures until it reaches the break-away force, and the piston slides. So the largest
|F_f| while the piston still rests is f_s, as the model's stick state defines it
(:func:`pipeline.model.physics.static_friction`): measured at every stroke start of
every run, with no fit. The stall holds (:mod:`pipeline.identify.stall_holds`) are the
same balance in mid-stroke, where the piston never broke away: lower bounds only.

At rest: within :data:`REST_TOL` of the position at the valve switch, until the piston
has moved :data:`MOVED` (the departure). |F_f| goes through a running median of
:data:`MEDIAN_WINDOW` samples (the pressure noise, ~1.4 N per sample on a chamber's
area, would otherwise make the maximum a noise peak).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import median_filter

from pipeline.identify.end_stops import pneumatic_force

#: at rest: within this distance of the position at the switch [m] (8 times the
#: displacement noise of ~2.4 um)
REST_TOL = 2.0e-5
#: departed: this far from the position at the switch [m]
MOVED = 5.0e-4
#: the longest wait for a departure after the switch [s]
MAX_WAIT_S = 1.5
#: running median of |F_f| [samples]
MEDIAN_WINDOW = 5
#: valve -> sense of the force that starts its stroke (val2 extends, val3 retracts)
STARTS = {"val2": 1.0, "val3": -1.0}


def departures(run, corr) -> list[float]:
    """The break-away force at each stroke start of one run [N].

    ``corr``: the end-stop correction (``g_pa``, ``g_pb`` [-], ``stop_offset_n`` [N]).
    A start counts where the piston rests at least :data:`MEDIAN_WINDOW` samples after the
    switch and then departs within :data:`MAX_WAIT_S`.
    """
    d = run.data
    if "force" not in d or not np.isfinite(d["force"].to_numpy(dtype=float)).any():
        return []
    t = d["t"].to_numpy(dtype=float)
    x = d["x"].to_numpy(dtype=float)
    dt = float(np.median(np.diff(t)))
    wait = round(MAX_WAIT_S / dt)
    f = pneumatic_force(run, corr["g_pa"], corr["g_pb"], corr["stop_offset_n"]) - d[
        "force"].to_numpy(dtype=float)
    out = []
    for valve, sense in STARTS.items():
        if valve not in d:
            continue
        on = d[valve].to_numpy(dtype=float) > 0.5
        for e in np.flatnonzero(on[1:] & ~on[:-1]) + 1:
            seg = x[e : e + wait] - x[e]
            if not np.isfinite(seg).all():
                continue
            moved = np.flatnonzero(np.abs(seg) > MOVED)
            if not moved.size:
                continue
            rest = np.flatnonzero(np.abs(seg[: moved[0]]) < REST_TOL)
            if rest.size < MEDIAN_WINDOW:
                continue
            held = sense * f[e : e + rest[-1] + 1]
            if not np.isfinite(held).all():
                continue
            out.append(float(np.max(median_filter(held, size=MEDIAN_WINDOW, mode="nearest"))))
    return out


def run_break_away(run, corr) -> tuple[float, float] | None:
    """(median [N], standard error [N]) of a run's break-away forces, or None with fewer
    than two stroke starts; the error is the median's, 1.2533 s / sqrt(n)."""
    vals = departures(run, corr)
    if len(vals) < 2:
        return None
    v = np.asarray(vals)
    return float(np.median(v)), float(1.2533 * np.std(v, ddof=1) / math.sqrt(v.size))
