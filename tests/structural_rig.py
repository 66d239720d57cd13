"""A rig that the fitted model does not describe exactly: the structurally different
generator of ``tests/test_calibrate_structural.py`` and ``benchmarks/known_rig.py``.

The model with these true values (``TRUTH`` over ``yu2021-table1``), then sensors the
model knows only in part: gains *and* offsets on the pressure sensors, a first-order
lag of 1 ms on them, and the bench's noise on every sensor. The fit's model differs in
its friction law (``delta`` 1 against 2, ``u_tanh`` 1 against 3 mm/s), in the delays it
holds (``FIT_HOLDS``), and it knows no offsets and no lag.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

#: bench noise at rest (ps5_pb1.5_vt2, idle 0.35 s), as in test_calibrate_recovery
#: [Pa, m, N]
NOISE = {"p_a": 440.0, "p_b": 450.0, "p_t": 410.0, "p_s": 420.0, "x": 2.3e-6, "force": 0.41}
OFFSET = {"p_a": 3.0e3, "p_b": -2.0e3, "p_t": 1.0e3}  # pressure sensor zero offsets [Pa]
GAIN = {"p_a": 0.005, "p_b": -0.003, "p_t": 0.002}  # pressure sensor gain errors [-]
LAG_S = 1.0e-3  # pressure sensor time constant [s]
#: the generator's values [SI] (Gaussian Stribeck drop, wider sign smoothing, unequal
#: valve delays)
TRUTH = {
    "h_a": 40.0,
    "h_b": 25.0,
    "h_t": 15.0,
    "f_s": 140.0,
    "f_c": 70.0,
    "beta": 60.0,
    "delta": 2.0,
    "u_tanh": 3.0e-3,
    "A_sa": 3.0e-5,
    "A_ae": 8.0e-6,
    "A_bo": 3.0e-5,
    "d_v1": 0.004,
    "d_v2": 0.012,
    "d_v3": 0.020,
}
#: what the fitted model holds differently (its own structure)
FIT_HOLDS = {"delta": 1.0, "u_tanh": 1.0e-3, "d_v1": 0.015, "d_v3": 0.015}


def _lagged(y: np.ndarray, lag_s: float, continuous: bool, dt: float = 1e-3) -> np.ndarray:
    """``y`` through a first-order lag of time constant ``lag_s`` [s] at sample period
    ``dt`` [s], starting settled. ``continuous``: the exact response of tau y' + y = x to
    an input linear between the samples; otherwise :func:`sensed`'s recursive filter
    y[n] = a y[n-1] + (1 - a) x[n], a = exp(-dt / lag_s), which delays a slow signal
    by a / (1 - a) samples (0.58 ms for 1 ms), not by ``lag_s``."""
    if lag_s <= 0.0:
        return y
    alpha = np.exp(-dt / lag_s)
    if continuous:
        r = lag_s / dt * (1.0 - alpha)
        b = [1.0 - r, r - alpha]
    else:
        b = [1 - alpha]
    return lfilter(b, [1, -alpha], y - y[0]) + y[0]


def sensed_with(sim, p_amb: float, rng: np.random.Generator, gain, offset, lag_s: float,
                continuous: bool = True):
    """:func:`sensed` with other sensors: the pressure sensors of ``gain`` [-] and
    ``offset`` [Pa] (mappings over ``p_a``, ``p_b``, ``p_t``) and a first-order lag of
    time constant ``lag_s`` [s] (0: none; ``continuous`` as in :func:`_lagged`: a real
    sensor's lag, which the identification's tau dF/dt measures), then the bench's
    noise; ``sim`` in place, and returned."""
    for col in ("p_a", "p_b", "p_t"):
        lagged = _lagged(sim[col].to_numpy(), lag_s, continuous)
        sim[col] = p_amb + (1 + gain[col]) * (lagged - p_amb) + offset[col]
    for col, sd in NOISE.items():
        sim[col] = sim[col] + rng.normal(0.0, sd, len(sim))
    return sim


def sensed(sim, p_amb: float, rng: np.random.Generator):
    """The generator's sensors applied to a simulated run table ``sim`` (in place, and
    returned): each pressure sensor lags (``LAG_S``, 1 kHz samples), reads with
    ``GAIN`` and ``OFFSET`` around the ambient ``p_amb`` [Pa], then every sensor of
    ``NOISE`` gets white noise from ``rng``."""
    return sensed_with(sim, p_amb, rng, GAIN, OFFSET, LAG_S, continuous=False)
