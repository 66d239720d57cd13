"""Stall holds: the piston standing still in mid-stroke, a direct bound on break-away friction.

When a stroke stalls (a recovery stroke against a nearly full tank, docs/calibration.md),
the bench's piston stands still between the stops while the pressures still push it.
Standing still, the piston's force balance (the model's Eq. 9) is

    F_f = (p_a - p_amb) A_a - (p_b - p_amb) A_b - F_sensor          (du/dt = 0)

with F_sensor the force sensor (the load's M du/dt, 0 at rest: force_checks). So the
seals hold |F_f| without moving: the break-away (static) friction force is at least
the largest |F_f| of the hold. That is a measurement, made without the model, against
which the fitted break-away force ``f_s`` is checked (:func:`bound`, used by the trust
stage: trust.stall_hold_check).

A hold: at least :data:`MIN_HOLD_S` of samples whose Savitzky-Golay speed
(:mod:`kinematics`) stays below :data:`V_REST`, whose displacement stays within
:data:`X_SPAN` of the hold's median, clear of both stops by :data:`STOP_CLEARANCE` and
of valve switches by the filter's half width plus 10 ms (the same masks as the
friction map). Forces are smoothed by the same filter (linear: the balance holds
between the smoothed terms).

Columns of :func:`stall_holds` (:data:`HOLD_COLUMNS`):

==================  ==========================================================
``run_id``          run
``t_start_s``       first sample of the hold [s]
``t_end_s``         last sample [s]
``duration_s``      length [s]
``x_mm``            median displacement [mm]
``held_n``          largest |F_f| over the hold [N]: a lower bound on f_s
``median_n``        median |F_f| [N]
``sys_n``           systematic standard uncertainty of ``held_n`` [N]: pressure
                    gains (or sensor accuracy), force sensor, in quadrature
``push``            direction the net force pushes: ``extend`` or ``retract``
==================  ==========================================================
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.identify.end_stops import STOP_CLEARANCE, SWITCH_HALF_WIDTH, Geometry
from pipeline.identify.friction_map import friction_balance
from pipeline.identify.kinematics import near_events, sample_period, valve_switches

#: At rest: Savitzky-Golay speed below this [m/s] (8 times its noise of 1.2e-4 m/s at
#: the bench's displacement noise, kinematics; a creep of 1 mm/s is not a hold).
V_REST = 1.0e-3
#: A hold stays within this distance of its median displacement [m] (40 times the
#: displacement noise of ~2.4 um RMS).
X_SPAN = 1.0e-4
#: Shortest hold [s]: ten times the 1 ms tick and three filter windows, so neither
#: a velocity zero crossing (a reversal) nor a filter artefact makes one.
MIN_HOLD_S = 0.1

HOLD_COLUMNS = (
    "run_id",
    "t_start_s",
    "t_end_s",
    "duration_s",
    "x_mm",
    "held_n",
    "median_n",
    "sys_n",
    "push",
)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of ``mask`` (stop exclusive)."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2], strict=True))


def hold_segments(
    t: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    switches: np.ndarray,
    finite: np.ndarray,
    stroke: float,
) -> list[tuple[int, int]]:
    """Index ranges ``(i0, i1)`` (stop exclusive) of the holds, by the module docstring's rules.

    Parameters
    ----------
    t : ndarray
        Sample times [s], uniform.
    x : ndarray
        Piston displacement [m] (NaN where missing).
    v : ndarray
        Savitzky-Golay piston speed [m/s] (:mod:`kinematics`).
    switches : ndarray of bool
        True at the valve switches (:func:`kinematics.valve_switches`).
    finite : ndarray of bool
        True where every channel the caller needs is finite.
    stroke : float
        Stroke [m] (the far stop).

    Returns
    -------
    list of (int, int)
        Runs of at least :data:`MIN_HOLD_S` below :data:`V_REST`, clear of the stops by
        :data:`STOP_CLEARANCE` and of switches and gaps by ``SWITCH_HALF_WIDTH``
        samples, spanning at most twice :data:`X_SPAN` (a slow creep is not a hold).
    """
    half = SWITCH_HALF_WIDTH
    clear = (x > STOP_CLEARANCE) & (x < stroke - STOP_CLEARANCE)
    calm = ~near_events(switches, half) & ~near_events(~np.asarray(finite, dtype=bool), half)
    rest = clear & calm & (np.abs(v) < V_REST)
    dt = sample_period(t)
    return [
        (i0, i1)
        for i0, i1 in _segments(rest)
        if (i1 - i0) * dt >= MIN_HOLD_S and np.ptp(x[i0:i1]) <= 2 * X_SPAN
    ]


def stall_holds(
    run,
    g_pa: float = 0.0,
    g_pb: float = 0.0,
    se_g_pa: float | None = None,
    se_g_pb: float | None = None,
    stop_offset_n: float = 0.0,
) -> pd.DataFrame:
    """The holds of one run (:data:`HOLD_COLUMNS`, units in the module docstring).

    Parameters
    ----------
    run : Run
        A bench run (SI table, absolute pressures) with a force channel.
    g_pa, g_pb : float
        Gain errors the p_a, p_b readings are corrected with [-] (0: as logged).
    se_g_pa, se_g_pb : float or None
        Standard uncertainty of those gains [-]; None: the pressure-sensor accuracy
        applies instead (uncorrected readings).
    stop_offset_n : float
        The readings' combined zero offset measured at the end stops [N]
        (:func:`force_checks.end_stop_gains`; 0 for the model's own readings).

    Returns
    -------
    DataFrame
        One row per hold, in time order; empty (same columns) if the piston never
        stands still in mid-stroke, or the run has no force channel.
    """
    d = run.data
    geo = Geometry.of(run.meta)
    t = d["t"].to_numpy(dtype=float)
    x = d["x"].to_numpy(dtype=float)
    force = d["force"].to_numpy(dtype=float) if "force" in d else np.full_like(x, np.nan)
    pa_raw, pb_raw = d["p_a"].to_numpy(dtype=float), d["p_b"].to_numpy(dtype=float)
    finite = np.isfinite(x) & np.isfinite(force) & np.isfinite(pa_raw) & np.isfinite(pb_raw)
    if finite.sum() < MIN_HOLD_S / 1e-3:
        return pd.DataFrame(columns=list(HOLD_COLUMNS))
    # at rest du/dt = 0: the balance without the piston's inertia (m_p = 0)
    v, f_f, sys_n = friction_balance(
        run, g_pa, g_pb, 0.0, se_g_pa, se_g_pb, stop_offset_n=stop_offset_n
    )
    rows = []
    for i0, i1 in hold_segments(t, x, v, valve_switches(d), finite, geo.stroke):
        seg = slice(i0, i1)
        k = i0 + int(np.argmax(np.abs(f_f[seg])))
        rows.append(
            {
                "run_id": run.meta.run_id,
                "t_start_s": float(t[i0]),
                "t_end_s": float(t[i1 - 1]),
                "duration_s": float(t[i1 - 1] - t[i0]),
                "x_mm": float(np.median(x[seg]) * 1e3),
                "held_n": float(abs(f_f[k])),
                "median_n": float(np.median(np.abs(f_f[seg]))),
                "sys_n": float(sys_n[k]),
                "push": "extend" if f_f[k] > 0 else "retract",
            }
        )
    return pd.DataFrame(rows, columns=list(HOLD_COLUMNS))


def campaign_holds(runs, gains: dict | None = None) -> pd.DataFrame:
    """:func:`stall_holds` of every run, with one set of gains (``g_pa``, ``g_pb``,
    ``se_g_pa``, ``se_g_pb``, optionally ``stop_offset_n``; None or empty: as logged)."""
    gains = gains or {}
    parts = [
        stall_holds(
            r,
            gains.get("g_pa", 0.0),
            gains.get("g_pb", 0.0),
            gains.get("se_g_pa"),
            gains.get("se_g_pb"),
            gains.get("stop_offset_n", 0.0),
        )
        for r in runs
    ]
    parts = [p for p in parts if len(p)]
    if not parts:
        return pd.DataFrame(columns=list(HOLD_COLUMNS))
    return pd.concat(parts, ignore_index=True)


def bound(holds: pd.DataFrame, z: float = 1.959963984540054) -> dict | None:
    """The strongest hold as a one-sided 95 % lower bound on the break-away force.

    Parameters
    ----------
    holds : DataFrame
        :func:`campaign_holds` rows.
    z : float
        Normal quantile of the bound (default two-sided 95 %, i.e. the same z as the
        parameters' ``ci95``) [-].

    Returns
    -------
    dict or None
        ``lower_n`` = max over holds of ``held_n - z sys_n`` [N] and that hold's
        ``run_id``, ``x_mm``, ``duration_s``, ``held_n``, ``sys_n``; None without holds.
    """
    if holds is None or not len(holds):
        return None
    lower = holds["held_n"] - z * holds["sys_n"]
    row = holds.loc[lower.idxmax()]
    return {
        "lower_n": float(lower.max()),
        "held_n": float(row["held_n"]),
        "sys_n": float(row["sys_n"]),
        "run_id": str(row["run_id"]),
        "x_mm": float(row["x_mm"]),
        "duration_s": float(row["duration_s"]),
        "n_holds": len(holds),
    }
