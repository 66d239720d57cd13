"""Phases of a bench run: every sample in exactly one, from the logged signals alone.

The residual-by-phase table (``benchmarks/residual_phases.py``) splits a replay's
residuals by what the bench was doing. The phase of a sample follows from the logged
valves ``val1``, ``val2``, ``val3`` (energised: True), the displacement ``x`` [m], its
Savitzky-Golay speed ``u`` [m/s] (:mod:`pipeline.identify.kinematics`) and the stroke
[m] of the run's metadata; never from a simulation. The first rule that holds wins,
in this order (:data:`PHASES`):

1. ``valve_switch``: less than :data:`SWITCH_TRANSIENT_S` = 30 ms after a change of
   any valve (the first sample of the new state and the 29 after it, at 1 kHz): the
   pressure transients the valves' dead times and spool travel shape.
2. ``end_stop``: within :data:`STOP_BAND` = 0.1 mm of either end stop (``x <= 0.1 mm``
   or ``x >= stroke - 0.1 mm``): the impact, its settling, and the dwell at the stop
   (a piston at rest at home counts here too).
3. ``stall``: a stall hold (:func:`pipeline.identify.stall_holds.hold_segments`: at
   least 0.1 s with ``|u| < 1 mm/s`` within 0.1 mm of its median position, clear of
   the stops by 0.1 mm and of valve switches by 25 samples) while a chamber is
   pressurised (``val2`` or ``val3`` on).
4. ``extension``: ``val2`` on and moving (``|u| >= 1 mm/s``, the holds' rest speed).
5. ``recovery``: ``val3`` and ``val1`` on and moving: the retraction whose chamber a
   exhausts into the tank (the recovery stroke).
6. ``retraction``: ``val3`` on, ``val1`` off and moving: chamber a exhausts to ambient.
7. ``other``: anything else (mid-stroke pauses shorter than a hold, reversals, all
   valves off).

:func:`classify` returns one boolean mask per phase; the masks are disjoint and
cover every sample.
"""

from __future__ import annotations

import numpy as np

from pipeline.identify.end_stops import STOP_CLEARANCE
from pipeline.identify.kinematics import sample_period, valve_switches, velocity_acceleration
from pipeline.identify.stall_holds import V_REST, hold_segments

#: Phase names, in the order their rules are tried (module docstring).
PHASES = (
    "valve_switch",
    "end_stop",
    "stall",
    "extension",
    "recovery",
    "retraction",
    "other",
)
#: Phase names for tables.
TITLES = {
    "valve_switch": "valve-switch transient",
    "end_stop": "end-stop settling",
    "stall": "stall",
    "extension": "extension",
    "recovery": "recovery stroke",
    "retraction": "retraction",
    "other": "idle/other",
}
#: A valve-switch transient lasts this long after the switch [s].
SWITCH_TRANSIENT_S = 0.030
#: End-stop band [m]: the stall holds' clearance from the stops, 0.1 mm.
STOP_BAND = STOP_CLEARANCE
#: Moving: Savitzky-Golay speed at least this [m/s] (the stall holds' rest speed).
V_MOVING = V_REST


def after_switches(t: np.ndarray, switches: np.ndarray, window_s: float) -> np.ndarray:
    """True where less than ``window_s`` [s] has passed since the last switch.

    Times are compared to half a sample period, so that 30 ms at 1 kHz are exactly the
    switching sample and the 29 after it, whatever the rounding of the logged ``t``.

    Parameters
    ----------
    t : ndarray
        Sample times [s], increasing.
    switches : ndarray of bool
        True at the first sample of a new valve state.
    window_s : float
        Length of the transient [s].
    """
    t = np.asarray(t, dtype=float)
    edges = np.flatnonzero(switches)
    last = np.searchsorted(edges, np.arange(len(t)), side="right") - 1
    out = np.zeros(len(t), dtype=bool)
    seen = last >= 0
    out[seen] = t[seen] - t[edges[last[seen]]] < window_s - 0.5 * sample_period(t)
    return out


def stall_mask(
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    switches: np.ndarray,
    stroke: float,
    pressurised: np.ndarray,
) -> np.ndarray:
    """Samples of a stall hold while a chamber is pressurised (module docstring, rule 3).

    ``t`` [s], ``x`` [m], ``u`` [m/s], ``stroke`` [m]; ``switches`` and ``pressurised``
    boolean per sample.
    """
    out = np.zeros(len(t), dtype=bool)
    for i0, i1 in hold_segments(t, x, u, switches, np.isfinite(x), stroke):
        out[i0:i1] = True
    return out & np.asarray(pressurised, dtype=bool)


def classify(
    t: np.ndarray,
    x: np.ndarray,
    val1: np.ndarray,
    val2: np.ndarray,
    val3: np.ndarray,
    stroke: float,
) -> dict[str, np.ndarray]:
    """The phase masks of one run (rules and units in the module docstring).

    Parameters
    ----------
    t : ndarray
        Sample times [s], uniform (the bench's 1 kHz).
    x : ndarray
        Logged piston displacement [m] (NaN where missing: such samples fall in no
        motion phase, only ``valve_switch`` or ``other``).
    val1, val2, val3 : ndarray of bool
        Logged valve states (True: energised).
    stroke : float
        Stroke [m] from the run's metadata.

    Returns
    -------
    dict of str to ndarray of bool
        One mask per name of :data:`PHASES`, in that order; disjoint, covering all.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    v1, v2, v3 = (np.asarray(v, dtype=bool) for v in (val1, val2, val3))
    u = velocity_acceleration(t, np.nan_to_num(x))[0]
    switches = valve_switches({"val1": v1, "val2": v2, "val3": v3})
    moving = (np.abs(u) >= V_MOVING) & np.isfinite(x)
    rules = {
        "valve_switch": after_switches(t, switches, SWITCH_TRANSIENT_S),
        "end_stop": (x <= STOP_BAND) | (x >= stroke - STOP_BAND),
        "stall": stall_mask(t, x, u, switches, stroke, v2 | v3),
        "extension": v2 & moving,
        "recovery": v3 & v1 & moving,
        "retraction": v3 & ~v1 & moving,
        "other": np.ones(len(t), dtype=bool),
    }
    taken = np.zeros(len(t), dtype=bool)
    masks = {}
    for name in PHASES:
        masks[name] = rules[name] & ~taken
        taken |= masks[name]
    return masks
