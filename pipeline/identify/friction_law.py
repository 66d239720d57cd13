"""The model's friction law fitted to the measured friction map.

The map (:mod:`pipeline.identify.friction_map`) gives the friction magnitude in speed
bins per stroke direction, each with a statistical error (the runs' scatter) and a
systematic one (the pressure gains', the lag's and m_p's uncertainty, common to the
bins of one direction). The law is the model's (:func:`pipeline.model.physics.friction`:
Stribeck curve below u_e, slope mu above), with f_s, f_c, beta, mu and u_s fitted by
weighted least squares to the bins of both directions and delta, u_e from the start
set. The break-away force f_s is bounded from below by the bench's stall holds
(:func:`pipeline.identify.stall_holds.bound`): a piston that stood still under a
force F_hold has f_s >= F_hold. Bins above ~0.02 m/s see the Stribeck drop only in
their lowest bins, so f_s and u_s are often weakly determined; their intervals say so.

The bins' covariance is their statistical error on the diagonal plus the systematic
part: each bin force's sensitivity to the parts of the map's pressure correction (the
gains, m_p, zero offset and lag) times their standard errors, shared by all bins. The
fit is generalised least squares with that covariance, so a gain error, which moves
the two directions' bins apart, is averaged out where the directions overlap instead
of tilting the law; the parameters' covariance is (J^T C^-1 J)^-1, scaled by the
reduced chi-square where that exceeds 1.

 The
chi-square p-value of the law against the bins is reported: p < 0.01 means the law
cannot follow the map within its uncertainties.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd
from scipy.linalg import solve_triangular
from scipy.optimize import least_squares
from scipy.stats import chi2

from pipeline.model.physics import friction

#: the law's fitted parameters, in order
LAW_PARAMETERS = ("f_s", "f_c", "beta", "mu", "u_s")
#: their units
LAW_UNITS = {"f_s": "N", "f_c": "N", "beta": "N s/m", "mu": "N s/m", "u_s": "m/s"}
#: the ones the map determines: the Stribeck velocity u_s (~0.01 m/s) lies below the
#: map's first bin (0.02 m/s), where the seals may stick, so the map sees only the tail
#: (f_s - f_c) exp(-u/u_s) of the drop and cannot tell f_s from u_s; u_s keeps the
#: start set's value and f_s is what the lowest bins and the stall holds say at it
LAW_FREE = ("f_s", "f_c", "beta", "mu")
#: f_s is fitted only where a bin lies below this many u_s: above it the drop's tail
#: (f_s - f_c) exp(-u / u_s) is under 5 % of f_s - f_c, and a free f_s runs to its
#: bound to bend the curve between the lowest bins instead (a 50 N band at 0.05 m/s)
F_S_SEEN_BELOW = 3.0
#: why a parameter of :data:`LAW_FREE` was not fitted (:func:`free_parameters`)
NOT_SEEN = {"f_s": f"no friction-map bin below {F_S_SEEN_BELOW:g} u_s: the map does not "
                   "see the Stribeck drop (f_s keeps its start value in the law)",
            "u_s": f"no friction-map bin below {F_S_SEEN_BELOW:g} u_s, or no break-away "
                   "force to pin the drop's height: the map cannot tell u_s (it keeps the "
                   "start set's value)"}


def free_parameters(bins: pd.DataFrame, start: Mapping[str, float]) -> tuple[str, ...]:
    """The parameters of :data:`LAW_FREE` that the map's ``bins`` (``v_m_s`` [m/s])
    determine: f_s only with a bin below :data:`F_S_SEEN_BELOW` times the start's u_s."""
    v = bins["v_m_s"].to_numpy(dtype=float) if len(bins) else np.array([])
    seen = v.size and float(np.nanmin(v)) < F_S_SEEN_BELOW * float(start["u_s"])
    return LAW_FREE if seen else tuple(n for n in LAW_FREE if n != "f_s")


def magnitude(u: np.ndarray, theta: np.ndarray, fixed: Mapping[str, float]) -> np.ndarray:
    """Friction magnitude of the model's law at speeds ``u`` [m/s] (>= 0) [N].

    ``theta``: f_s, f_c [N], beta, mu [N s/m], u_s [m/s]; ``fixed``: ``delta`` [-],
    ``u_e`` [m/s]."""
    f_s, f_c, beta, mu, u_s = (float(v) for v in theta)
    return np.array(
        [friction(abs(v), f_s, f_c, beta, mu, u_s, fixed["delta"], fixed["u_e"], 0.0) for v in u]
    )


def _jacobian(u, theta, fixed) -> np.ndarray:
    cols = []
    for k, v in enumerate(theta):
        h = 1e-6 * max(abs(v), 1e-3)
        up, dn = np.array(theta, dtype=float), np.array(theta, dtype=float)
        up[k] += h
        dn[k] -= h
        cols.append((magnitude(u, up, fixed) - magnitude(u, dn, fixed)) / (2 * h))
    return np.column_stack(cols)


def _bin_covariance(bins, b, se, sensitivity) -> np.ndarray:
    """The bins' covariance [N^2]: statistical on the diagonal, plus the systematic part
    (sensitivities times the correction's errors, or ``sys_n`` fully correlated within a
    direction)."""
    if sensitivity is not None:
        keep = (np.isfinite(bins["force_n"]) & (bins["se_n"] > 0)).to_numpy()
        g = (np.asarray(sensitivity["matrix"], dtype=float)[keep]
             * np.asarray(sensitivity["stderr"], dtype=float))
    else:
        g = np.column_stack([
            np.where(b["direction"].to_numpy() == d, b["sys_n"].to_numpy(float), 0.0)
            for d in pd.unique(b["direction"])
        ])
    return np.diag(se**2) + g @ g.T


def fit_law(
    bins: pd.DataFrame, fixed: Mapping[str, float], start: Mapping[str, float],
    f_s_min: float | None = None, free: tuple[str, ...] = LAW_FREE,
    sensitivity: Mapping | None = None,
) -> dict | None:
    """Fit the law to pooled map bins.

    Parameters
    ----------
    bins : DataFrame
        Columns ``direction``, ``v_m_s`` (speed of the bin's samples) [m/s],
        ``force_n``, ``se_n`` (statistical) and ``sys_n`` (systematic) [N].
    fixed : mapping
        ``delta`` [-] and ``u_e`` [m/s] of the model's law.
    start : mapping
        Start values of :data:`LAW_PARAMETERS` [SI].
    f_s_min : float or None
        Lower bound on f_s from the stall holds [N].
    free : tuple of str
        The fitted ones among :data:`LAW_PARAMETERS`; the others keep ``start``.
    sensitivity : mapping or None
        The bins' systematic part: ``matrix`` (bins x k) of each bin force's sensitivity
        to the k parts of the map's pressure correction [N per unit] and their standard
        errors ``stderr`` (k) [unit], propagated exactly through the linear estimator;
        None: ``sys_n``, fully correlated within a direction, instead.

    Returns
    -------
    dict or None
        ``values`` and ``stderr`` (name -> [SI]; 0 for the held ones), ``covariance``
        (5 x 5, the order of :data:`LAW_PARAMETERS`), ``free``, ``misfit`` (the bins'
        speeds ``v_m_s`` and the law minus the bin ``residual_n`` [N]), ``chi2``, ``dof``,
        ``p_value``, ``n_bins``, ``at_bound`` (names at a bound); None with fewer bins
        than free parameters + 1.
    """
    b = bins[np.isfinite(bins["force_n"]) & (bins["se_n"] > 0)]
    if len(b) <= len(free):
        return None
    u = b["v_m_s"].to_numpy(dtype=float)
    y = b["force_n"].to_numpy(dtype=float)
    se = b["se_n"].to_numpy(dtype=float)
    idx = [LAW_PARAMETERS.index(n) for n in free]
    full = np.array([float(start[n]) for n in LAW_PARAMETERS])
    if "f_s" not in free:  # held, but never below what the stall holds show
        full[0] = max(full[0], f_s_min or 0.0)
    lo_all = np.array([max(0.0, f_s_min or 0.0), 0.0, 0.0, 0.0, 1e-4])
    hi_all = np.array([5e3, 5e3, 5e4, 5e4, 0.1])
    lower, upper = lo_all[idx], hi_all[idx]
    x0 = np.clip(full[idx], lower + 1e-9, upper - 1e-9)

    def expand(th):
        out = full.copy()
        out[idx] = th
        return out

    chol = np.linalg.cholesky(_bin_covariance(bins, b, se, sensitivity))

    def whitened(th):
        return solve_triangular(chol, magnitude(u, expand(th), fixed) - y, lower=True)

    res = least_squares(
        whitened, x0, bounds=(lower, upper), x_scale=np.maximum(np.abs(x0), 1e-3),
        xtol=1e-12, ftol=1e-12,
    )
    theta = expand(res.x)
    jac_w = solve_triangular(chol, _jacobian(u, theta, fixed)[:, idx], lower=True)
    resid = whitened(res.x)
    chisq = float(resid @ resid)
    misfit = magnitude(u, theta, fixed) - y
    dof = max(len(b) - len(idx), 1)
    cov_free = np.linalg.pinv(jac_w.T @ jac_w) * max(1.0, chisq / dof)
    cov = np.zeros((len(LAW_PARAMETERS), len(LAW_PARAMETERS)))
    cov[np.ix_(idx, idx)] = cov_free
    at_bound = [
        n for n, v, lo, hi in zip(free, res.x, lower, upper, strict=True)
        if math.isclose(v, lo, rel_tol=1e-6, abs_tol=1e-9) or math.isclose(v, hi, rel_tol=1e-6)
    ]
    return {
        "values": dict(zip(LAW_PARAMETERS, map(float, theta), strict=True)),
        "stderr": dict(zip(LAW_PARAMETERS, map(float, np.sqrt(np.diag(cov))), strict=True)),
        "covariance": cov.tolist(),
        "free": list(free),
        "misfit": {"v_m_s": u.tolist(), "residual_n": misfit.tolist()},
        "chi2": chisq,
        "dof": int(dof),
        "p_value": float(chi2.sf(chisq, dof)),
        "n_bins": len(b),
        "at_bound": at_bound,
    }


#: half width of the speed window whose bins' misfit enters the band [m/s]
MISFIT_HALF_WIDTH = 0.06


def _local_misfit(speeds: np.ndarray, misfit: Mapping | None) -> np.ndarray:
    """RMS of the bins' residuals about the law near each speed [N] (0 without bins)."""
    if not misfit:
        return np.zeros(len(speeds))
    v = np.asarray(misfit["v_m_s"], dtype=float)
    r = np.asarray(misfit["residual_n"], dtype=float)
    out = []
    for s in speeds:
        near = np.abs(v - s) <= MISFIT_HALF_WIDTH
        out.append(float(np.sqrt(np.mean(r[near] ** 2 if near.any() else r**2))))
    return np.array(out)


def law_band(

    speeds: np.ndarray, law: Mapping, fixed: Mapping[str, float], z: float = 1.959963984540054
) -> list[dict]:
    """Rows ``{v_m_s, force_n, lo_n, hi_n}`` of the law and its ``z`` band [m/s, N].

    The band's standard uncertainty is the law's (its covariance through the law's
    gradient) and, in quadrature, the RMS misfit of the bins within
    :data:`MISFIT_HALF_WIDTH` of the speed (all bins where none is that near): the
    systematic parts that the generalised least squares separates (a gain error moves
    the two directions apart) and any shape the law cannot follow stay in the band."""
    theta = np.array([law["values"][n] for n in LAW_PARAMETERS])
    cov = np.asarray(law["covariance"], dtype=float)
    u = np.asarray(speeds, dtype=float)
    f = magnitude(u, theta, fixed)
    jac = _jacobian(u, theta, fixed)
    sd = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", jac, cov, jac), 0.0)
                 + _local_misfit(u, law.get("misfit")) ** 2)

    return [
        {"v_m_s": float(v), "force_n": float(m), "lo_n": float(m - z * s), "hi_n": float(m + z * s)}
        for v, m, s in zip(u, f, sd, strict=True)
    ]


def with_measured(law: dict, name: str, stderr: float) -> dict:
    """``law`` with a parameter that was held in its fit (measured elsewhere) given that
    measurement's standard error on the covariance's diagonal [SI]."""
    k = LAW_PARAMETERS.index(name)
    cov = np.array(law["covariance"], dtype=float)
    cov[k, k] = stderr**2
    return {**law, "covariance": cov.tolist(),
            "stderr": {**law["stderr"], name: float(stderr)}}
