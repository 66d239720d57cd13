"""The fitted friction curve with its 95 % band: |F_f(u)| of the model's friction law.

The law is :func:`pipeline.model.physics.friction` (Stribeck curve with viscous slopes
beta below and mu above u_e, sgn smoothed by tanh(u/u_tanh); docs/model.md). A stick
state (a velocity held at zero below break-away) does not change the sliding curve, so
the curve is that of any piston speed u > 0.

The band is the delta method: Var F(u) = g^T C g with g the analytic gradient of
|F(u)| with respect to the parameters that have a variance in C (the friction
parameters f_s, f_c, beta, mu, u_s, delta; any other name a covariance holds, e.g.
u_e, by a central difference), C the covariance of those parameters *with their
correlations* (the friction parameters of this fit are correlated at 0.97-0.98,
docs/calibration.md: leaving the correlations out would widen the band several
times). The 95 % band is F +- 1.96 sqrt(g^T C g). The covariance is the fit's
(stderr and correlation of params.json, :func:`covariance_from_record`) unless an
override is given (e.g. from profile-likelihood intervals, :func:`covariance_from_ci95`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.model import physics

#: Parameters of the friction law, in the order of physics.friction's arguments.
FRICTION_PARAMETERS = ("f_s", "f_c", "beta", "mu", "u_s", "delta", "u_e", "u_tanh")
#: Two-sided 95 % normal quantile [-].
Z95 = 1.959963984540054
#: Speeds of the curve [m/s]: 0.02 to 0.5 in steps of 0.02, plus 0.05 (so that 0.05,
#: 0.1, 0.2 and 0.4 are exact entries).
CURVE_SPEEDS = np.unique(np.round(np.concatenate((np.arange(1, 26) * 0.02, [0.05])), 10))


def friction_magnitude(u: float, values: Mapping[str, float]) -> float:
    """|F_f| at piston speed ``u`` [m/s] of the friction law with ``values`` [N]."""
    args = [float(values[n]) for n in FRICTION_PARAMETERS]
    return abs(physics.friction(float(u), *args))


def friction_gradient(u: float, values: Mapping[str, float]) -> dict[str, float]:
    """Analytic gradient of |F_f(u)| (u > 0) with respect to f_s, f_c, beta, mu, u_s, delta.

    With w = min(u, u_e), r = w/u_s, e = exp(-r^delta), T = tanh(u/u_tanh) (1 for u_tanh = 0):
    dF/df_s = e T, dF/df_c = (1 - e) T, dF/dbeta = w T, dF/dmu = max(u - u_e, 0) T,
    dF/du_s = (f_s - f_c) e delta r^delta / u_s T, dF/ddelta = -(f_s - f_c) e r^delta
    ln(r) T [N per unit of each parameter].
    """
    u = abs(float(u))
    f_s, f_c = float(values["f_s"]), float(values["f_c"])
    u_s, delta = float(values["u_s"]), float(values["delta"])
    u_e, u_tanh = float(values["u_e"]), float(values["u_tanh"])
    w = min(u, u_e)
    r = w / u_s
    rd = r**delta
    e = math.exp(-rd)
    tt = 1.0 if u_tanh == 0.0 else math.tanh(u / u_tanh)  # 0: the exact sign (Karnopp)
    return {
        "f_s": e * tt,
        "f_c": (1.0 - e) * tt,
        "beta": w * tt,
        "mu": max(u - u_e, 0.0) * tt,
        "u_s": (f_s - f_c) * e * delta * rd / u_s * tt,
        "delta": -(f_s - f_c) * e * rd * (math.log(r) if r > 0 else 0.0) * tt,
    }


def _gradient(u: float, values: Mapping[str, float], names: Sequence[str]) -> np.ndarray:
    analytic = friction_gradient(u, values)
    out = np.zeros(len(names))
    for k, name in enumerate(names):
        if name in analytic:
            out[k] = analytic[name]
        elif name in FRICTION_PARAMETERS:  # u_e, u_tanh: a central difference
            h = 1e-6 * max(abs(float(values[name])), 1e-9)
            hi = {**values, name: float(values[name]) + h}
            lo = {**values, name: float(values[name]) - h}
            out[k] = (friction_magnitude(u, hi) - friction_magnitude(u, lo)) / (2 * h)
    return out


def friction_curve(
    values: Mapping[str, float],
    names: Sequence[str],
    cov: np.ndarray | None,
    speeds: Sequence[float] | None = None,
    z: float = Z95,
) -> list[dict[str, float | None]]:
    """|F_f(u)| with its band at the given speeds: rows {v_m_s, force_n, lo_n, hi_n}.

    Parameters
    ----------
    values : mapping
        Every parameter of :data:`FRICTION_PARAMETERS` [N, N s/m, m/s, -].
    names : sequence of str
        Order of the rows and columns of ``cov``; names outside the friction law
        (e.g. the fit's flow areas) contribute nothing.
    cov : ndarray or None
        Covariance of ``names`` [their units squared]; None (or non-finite entries
        for a friction parameter) gives ``lo_n = hi_n = None``.
    speeds : sequence of float or None
        Piston speeds [m/s], > 0; default :data:`CURVE_SPEEDS` (0.02-0.5 m/s).
    z : float
        Normal quantile of the band (1.96: 95 %).

    Returns
    -------
    list of dict
        ``v_m_s`` [m/s], ``force_n`` [N], ``lo_n``, ``hi_n`` [N] (force -+ z sigma).
    """
    speeds = CURVE_SPEEDS if speeds is None else np.asarray(speeds, dtype=float)
    names = list(names)
    use = [k for k, n in enumerate(names) if n in FRICTION_PARAMETERS]
    sub = None
    if cov is not None and use:
        sub = np.asarray(cov, dtype=float)[np.ix_(use, use)]
        if not np.all(np.isfinite(sub)):
            sub = None
    rows = []
    for u in speeds:
        f = friction_magnitude(u, values)
        lo = hi = None
        if sub is not None:
            g = _gradient(u, values, [names[k] for k in use])
            s = z * math.sqrt(max(float(g @ sub @ g), 0.0))
            lo, hi = f - s, f + s
        rows.append({"v_m_s": float(u), "force_n": f, "lo_n": lo, "hi_n": hi})
    return rows


def covariance_from_stderr(stderr: Sequence[float], correlation: np.ndarray) -> np.ndarray:
    """Covariance diag(s) R diag(s) from standard errors and a correlation matrix."""
    s = np.asarray([np.nan if v is None else v for v in stderr], dtype=float)
    r = np.asarray(
        [[np.nan if v is None else v for v in row] for row in np.asarray(correlation)],
        dtype=float,
    )
    return r * np.outer(s, s)


def covariance_from_ci95(
    ci95: Mapping[str, Sequence[float]], names: Sequence[str], correlation: np.ndarray
) -> np.ndarray:
    """Covariance from 95 % intervals per parameter and the fit's correlations.

    Each interval [lo, hi] gives sigma = (hi - lo) / (2 z95) (an asymmetric profile
    interval taken at its mean half width); a name without an interval gets NaN.
    """
    s = [
        (float(ci95[n][1]) - float(ci95[n][0])) / (2 * Z95) if ci95.get(n) else np.nan
        for n in names
    ]
    return covariance_from_stderr(s, correlation)


def covariance_from_record(doc: Mapping) -> tuple[list[str], np.ndarray]:
    """``(names, covariance)`` of the free parameters of a params.json document."""
    names = list(doc["correlation"]["names"])
    stderr = [doc["parameters"][n].get("stderr") for n in names]
    return names, covariance_from_stderr(stderr, np.asarray(doc["correlation"]["matrix"]))


def curve_of_record(doc: Mapping, cov: np.ndarray | None = None) -> list[dict]:
    """:func:`friction_curve` of a params.json document (``cov``: override, same names)."""
    names, own = covariance_from_record(doc)
    values = {n: float(doc["parameters"][n]["value"]) for n in FRICTION_PARAMETERS}
    return friction_curve(values, names, own if cov is None else cov)
