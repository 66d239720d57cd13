"""The measured supply pressure as a knotted boundary: linear between knots.

The logged p_s carries the pressure sensor's noise (about 400 Pa at 1 kHz on the
sample bench). Replayed sample by sample, as a line within each tick, its slope jumps
at every tick, every solver step must end on a tick, and the chamber that the supply
feeds follows each jump with a transient the error control resolves (docs/model.md,
"Where the fit's time has its floor"). The supply line's own dynamics are slower than
the noise except in the sag and recovery after a valve switch.

:func:`knotted_supply` therefore fits p_s by a least-squares line with a knot every
``spacing`` ticks, finds where the samples leave that line by more than the noise
(``threshold`` robust standard deviations: the sags), puts a knot at every tick there
(``dilate`` ticks either side), and fits again. The boundary is then the measured
samples where p_s moves fast and a line through the noise where it does not; the
solver's steps span the ticks between knots.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_lsq_spline

#: ticks between the knots where p_s moves no faster than its noise
SPACING = 10
#: a sample this many robust standard deviations off the sparse line marks a transient
THRESHOLD = 4.0
#: ticks either side of a marked sample that get a knot each
DILATE = 20


def knotted_supply(
    t, ps, spacing: int = SPACING, threshold: float = THRESHOLD, dilate: int = DILATE
) -> tuple[np.ndarray, np.ndarray]:
    """A knotted, least-squares version of the measured supply pressure.

    Parameters
    ----------
    t : ndarray
        Tick times [s], increasing.
    ps : ndarray
        Measured supply pressure on ``t`` [Pa abs], finite.
    spacing : int
        Ticks between knots away from transients (1 keeps every sample).
    threshold : float
        Residual of the sparse fit, in robust standard deviations (1.4826 times the
        median absolute deviation), above which a sample belongs to a transient [-].
    dilate : int
        Ticks either side of a transient's sample that get knots too.

    Returns
    -------
    ps_fit : ndarray
        The boundary on ``t`` [Pa abs], linear between knots.
    knot_next : ndarray of int64
        For each tick the index of the first knot at or after it (a knot k has
        ``knot_next[k] == k``; the first and the last tick are knots).
    """
    t = np.asarray(t, dtype=np.float64)
    ps = np.asarray(ps, dtype=np.float64)
    n = t.size
    knot = np.zeros(n, dtype=bool)
    knot[:: max(int(spacing), 1)] = True
    knot[[0, -1]] = True
    if spacing > 1 and n > 2:
        fit = _line_fit(t, ps, knot)
        r = ps - fit
        sigma = 1.4826 * np.median(np.abs(r - np.median(r)))
        if sigma > 0.0:
            bad = np.abs(r) > threshold * sigma
            if bad.any():
                width = 2 * int(dilate) + 1
                knot |= np.convolve(bad.astype(float), np.ones(width), mode="same") > 0.0
    ps_fit = _line_fit(t, ps, knot) if not knot.all() else ps.copy()
    idx = np.flatnonzero(knot)
    knot_next = idx[np.searchsorted(idx, np.arange(n))].astype(np.int64)
    return np.ascontiguousarray(ps_fit), knot_next


def _line_fit(t, ps, knot) -> np.ndarray:
    """Least-squares line through ``ps`` with a knot at the ticks ``knot`` [Pa abs]."""
    tk = t[knot]
    vector = np.r_[tk[0], tk, tk[-1]]
    return make_lsq_spline(t, ps, vector, k=1)(t)
