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


def sensed(sim, p_amb: float, rng: np.random.Generator):
    """The generator's sensors applied to a simulated run table ``sim`` (in place, and
    returned): each pressure sensor lags (``LAG_S``, 1 kHz samples), reads with
    ``GAIN`` and ``OFFSET`` around the ambient ``p_amb`` [Pa], then every sensor of
    ``NOISE`` gets white noise from ``rng``."""
    alpha = np.exp(-1e-3 / LAG_S)
    for col in ("p_a", "p_b", "p_t"):
        y = sim[col].to_numpy()
        lagged = lfilter([1 - alpha], [1, -alpha], y - y[0]) + y[0]
        sim[col] = p_amb + (1 + GAIN[col]) * (lagged - p_amb) + OFFSET[col]
    for col, sd in NOISE.items():
        sim[col] = sim[col] + rng.normal(0.0, sd, len(sim))
    return sim
