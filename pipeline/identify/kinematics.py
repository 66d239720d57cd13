"""Piston kinematics from the logged displacement: one smoothing differentiator.

Velocity and acceleration of the piston come from a Savitzky-Golay filter
(:func:`scipy.signal.savgol_filter`) of the 1 kHz displacement ``x``: a cubic fitted
over ``WINDOW`` = 31 samples (31 ms), differentiated once and twice. The same filter
(derivative 0) smooths every force of a force balance, so that the balance holds
between the smoothed terms exactly as between the raw ones (the filter is linear).

Why 31 samples, cubic: the displacement noise at rest is ~2.4 um RMS (sample
campaign, sensor accuracy 5 um). For white noise of that level this filter leaves
1.2e-4 m/s of velocity noise and 0.012 m/s^2 of acceleration noise (0.4 N at 30 kg),
both far below what the friction map resolves (bins 0.05 m/s wide, forces of tens of
N). A stroke accelerates over ~80 ms; over 31 ms a cubic follows that rise: the peak
acceleration of an extension start (~7 m/s^2, ps6_pb1.0_vt4) comes out 2 % below a
15-sample filter's, where a 61-sample window loses 7 %. The filter's half width is
``WINDOW // 2`` samples; samples
whose window reaches an end stop or a valve switch are masked by the callers
(:func:`near_events`).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d
from scipy.signal import savgol_filter

#: Savitzky-Golay window [samples at 1 kHz] and polynomial order [-].
WINDOW = 31
ORDER = 3


def sample_period(t: np.ndarray) -> float:
    """Median sample period of a time base [s]."""
    return float(np.median(np.diff(np.asarray(t, dtype=float))))


def smooth(signal: np.ndarray, window: int = WINDOW, order: int = ORDER) -> np.ndarray:
    """The signal through the same Savitzky-Golay filter as the kinematics (derivative 0)."""
    return savgol_filter(np.asarray(signal, dtype=float), window, order, mode="interp")


def rate(t: np.ndarray, signal: np.ndarray, window: int = WINDOW, order: int = ORDER) -> np.ndarray:
    """d(signal)/dt by the Savitzky-Golay differentiator of the velocity [signal unit/s];
    ``t`` the sample times [s]. NaN samples read as 0 (callers mask them)."""
    y = np.nan_to_num(np.asarray(signal, dtype=float))
    return savgol_filter(y, window, order, deriv=1, delta=sample_period(t), mode="interp")


def as_rate(t: np.ndarray, signal: np.ndarray, window: int = WINDOW, order: int = ORDER) -> np.ndarray:
    """``signal`` through the kernel that :func:`rate` applies to a derivative [signal unit].

    :func:`rate` of a signal's running integral (trapezoidal, so centred): a regression
    of ``signal`` on the :func:`rate` of another, y = tau dF/dt, then compares the two
    through one filter. The derivative filter's own kernel differs from :func:`smooth`'s
    (derivative 0), and against a raw or a :func:`smooth` ed ``signal`` the slope comes
    out too steep where the rate peaks (by about 11 % for the lag of a stop's filling,
    on the generator of tests/structural_rig.py). NaN samples read as 0."""
    y = np.nan_to_num(np.asarray(signal, dtype=float))
    dt = sample_period(t)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]))]) * dt
    return rate(t, integral, window, order)


def as_acceleration(
    t: np.ndarray, signal: np.ndarray, window: int = WINDOW, order: int = ORDER
) -> np.ndarray:
    """``signal`` through the kernel that :func:`velocity_acceleration` applies to an
    acceleration [signal unit]: its second derivative of the signal's double running
    integral (centred: the integral's second difference at a sample is the sample), so
    that a force F = M a compares with the acceleration through one filter (against a
    :func:`smooth` ed force M comes out about 1 % high). NaN samples read as 0."""
    y = np.nan_to_num(np.asarray(signal, dtype=float))
    dt = sample_period(t)
    once = np.cumsum(y) * dt
    twice = np.concatenate([[0.0], np.cumsum(once)[:-1]]) * dt
    return savgol_filter(twice, window, order, deriv=2, delta=dt, mode="interp")


def velocity_acceleration(
    t: np.ndarray, x: np.ndarray, window: int = WINDOW, order: int = ORDER
) -> tuple[np.ndarray, np.ndarray]:
    """Piston velocity and acceleration by the Savitzky-Golay differentiator.

    Parameters
    ----------
    t : ndarray
        Sample times [s], uniform (the bench's 1 kHz).
    x : ndarray
        Piston displacement [m], finite.
    window, order : int
        Filter window [samples] (odd) and polynomial order [-].

    Returns
    -------
    (ndarray, ndarray)
        Velocity [m/s] and acceleration [m/s^2] at every sample.
    """
    x = np.asarray(x, dtype=float)
    v = rate(t, x, window, order)
    a = savgol_filter(x, window, order, deriv=2, delta=sample_period(t), mode="interp")
    return v, a


def near_events(events: np.ndarray, half_width: int) -> np.ndarray:
    """Samples within ``half_width`` samples of a True entry of ``events`` (bool array)."""
    events = np.asarray(events, dtype=bool)
    if half_width <= 0:
        return events.copy()
    return maximum_filter1d(events.astype(np.uint8), 2 * half_width + 1) > 0


def valve_switches(data) -> np.ndarray:
    """True at every sample where any of val1..val3 changed (``data``: a run table, or
    any mapping of those names to equally long arrays)."""
    out = np.zeros(len(data["val1"]), dtype=bool)
    for col in ("val1", "val2", "val3"):
        v = np.asarray(data[col]).astype(np.int8)
        out[1:] |= v[1:] != v[:-1]
    return out
