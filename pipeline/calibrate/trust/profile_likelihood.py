"""Profile-likelihood intervals of the fitted parameters (``ci95``, ``identified``).

For each free parameter the cost is minimised over the other parameters with that one
held at values on either side of the optimum (warm-started refits, :mod:`refit`), on a
few runs spread over the campaign, cut to their first cycles. The 95 % interval is
where the rise of that profile stays below a threshold.

The threshold is calibrated, not textbook. The residual samples are autocorrelated and
the profile runs on a subset of the data, so ``Delta chi^2 <= 3.84`` would give an
interval far too narrow. In the linearised problem the profile of parameter i on the
profile's data is ``Delta chi^2 = (theta_i - theta_hat_i)^2 / C_ii`` with ``C =
(J^T J)^-1`` of those data; the threshold ``3.84 sigma_i^2 / C_ii``, ``sigma_i`` the
honest standard error of the whole fit (autocorrelation, run bootstrap, numerical
error), therefore reproduces ``+-1.96 sigma_i`` exactly where the problem is linear,
and where it is not, the real profile bends the interval: asymmetric, open towards a
bound, or unbounded where the profile is flat. (It is the magnitude adjustment of a
composite likelihood, Chandler and Bate 2007, applied per parameter.) The profile is
centred on the profile data's own optimum, found by one refit of all parameters, and its
offsets are applied to the fitted value.

Parameters with ``log: true`` are profiled in log space (positive, spanning decades).
A parameter is ``identified: false`` when it ends at a bound, when its profile stays
below the threshold up to a bound or over five standard errors (flat), or when the
refits fail; the reason says which in words.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.calibrate.trust.refit import conditional_start, refit
from pipeline.calibrate.trust.uncertainty import safe_inv

#: chi-square quantile of one degree of freedom at 95 % [-]
CHI2_95 = 3.841458820694124
#: z of a two-sided 95 % interval [-]
Z_95 = 1.959963984540054
#: the profile is searched up to this many standard errors on each side
MAX_SIGMAS = 5.0


@dataclass
class ParameterProfile:
    """The profile of one parameter and the interval read from it.

    ``points`` are ``(value [parameter unit], delta_chi2 / threshold [-])``: 1 is the
    interval's edge.
    """

    name: str
    value: float
    ci95: tuple[float, float]
    identified: bool
    reason: str
    threshold: float
    points: list[tuple[float, float]] = field(default_factory=list)
    nfev: int = 0

    def record(self) -> dict:
        """JSON-ready record (``fit.profiles`` of params.json)."""
        return {
            "value": self.value,
            "ci95": list(self.ci95),
            "identified": self.identified,
            "reason": self.reason,
            "threshold": self.threshold,
            "points": [list(p) for p in self.points],
            "nfev": self.nfev,
        }


def _to_u(v, is_log):
    return np.log(v) if is_log else v


def _from_u(u, is_log):
    return float(np.exp(u)) if is_log else float(u)


def profile_parameters(
    objective,
    jac: np.ndarray,
    values: np.ndarray,
    stderr: np.ndarray,
    names: list[str],
    lower: np.ndarray,
    upper: np.ndarray,
    is_log: list[bool],
    at_bound: list[bool],
    max_nfev: int = 4,
    centre_nfev: int = 8,
    advance=None,
) -> list[ParameterProfile]:
    """Profile every parameter of ``names`` on ``objective``'s runs.

    Parameters
    ----------
    objective : Objective
        Residuals of the profile's runs.
    jac : ndarray, shape (n, p)
        Jacobian of those residuals at ``values`` [1/parameter unit].
    values : ndarray, shape (p,)
        The fitted values [parameter units].
    stderr : ndarray, shape (p,)
        Their honest standard errors from the whole fit [parameter units].
    names : list of str
        Parameter names.
    lower, upper : ndarray, shape (p,)
        Bounds [parameter units].
    is_log : list of bool
        Profile in log space (positive parameters spanning decades).
    at_bound : list of bool
        Whether each fitted value ended at a bound.
    max_nfev : int
        Evaluations of each profile refit.
    centre_nfev : int
        Evaluations of the refit of all parameters that centres the profiles.
    advance : callable or None
        Called after each refit (progress).

    Returns
    -------
    list of ParameterProfile
    """
    values = np.asarray(values, dtype=float)
    p = values.size
    centre = refit(objective, values, jac, np.arange(p), lower, upper, centre_nfev)
    vc, cost_c = centre.values, centre.cost
    if advance is not None:
        advance()
    cov = safe_inv(jac.T @ jac)  # of the profile's data, parameter units
    out = []
    for i, name in enumerate(names):
        prof = _profile_one(
            objective, jac, vc, cost_c, cov, i, values, stderr, lower, upper,
            is_log=bool(is_log[i]), nfev=max_nfev, advance=advance,
        )
        prof.name = name
        if at_bound[i]:
            prof.identified = False
            prof.reason = f"the fitted value sits at its bound ({values[i]:.6g})"
        out.append(prof)
    return out


def _profile_one(
    objective, jac, vc, cost_c, cov, i, values, stderr, lower, upper, *, is_log: bool, nfev: int,
    advance,
):
    """The profile of parameter ``i`` around the profile data's optimum ``vc`` (cost
    ``cost_c``, covariance ``cov``) by refits of at most ``nfev`` evaluations; its
    interval is applied to the fitted ``values`` [parameter units]."""
    se = float(stderr[i])
    theta = float(values[i])
    c_ii = float(cov[i, i])
    if not (np.isfinite(se) and se > 0 and np.isfinite(c_ii) and c_ii > 0):
        return ParameterProfile(
            "", theta, (float(lower[i]), float(upper[i])), False,
            "no standard error: the data do not constrain it", float("nan"),
        )
    threshold = CHI2_95 * se**2 / c_ii
    free = np.array([k for k in range(vc.size) if k != i])
    uc = _to_u(vc[i], is_log)
    u_lo, u_hi = _to_u(lower[i], is_log), _to_u(upper[i], is_log)
    # one standard error in the profile's coordinate
    du = se / vc[i] if is_log else se
    points: list[tuple[float, float]] = []
    total_nfev = 0
    reasons = []

    def q_at(u):
        nonlocal total_nfev
        th = _from_u(u, is_log)
        start = conditional_start(vc, cov, i, th, lower, upper)
        fit = refit(objective, start, jac, free, lower, upper, nfev)
        total_nfev += fit.nfev
        if advance is not None:
            advance()
        q = max(fit.cost - cost_c, 0.0) / threshold if np.isfinite(fit.cost) else np.inf
        points.append((th, float(q)))
        return q

    edges = {}
    for side, bound in ((-1, u_lo), (1, u_hi)):
        room = abs(bound - uc)
        d1 = min(Z_95 * du, room)
        if d1 <= 0:
            edges[side] = 0.0
            reasons.append(f"the {'lower' if side < 0 else 'upper'} bound is at the optimum")
            continue
        q1 = q_at(uc + side * d1)
        if not np.isfinite(q1):
            edges[side] = d1
            reasons.append("the model fails next to the optimum")
            continue
        if 0.25 <= q1 <= 4.0:
            edges[side] = d1 / np.sqrt(max(q1, 1e-12)) if q1 > 0 else d1
            edges[side] = min(edges[side], room)
            if q1 < 1 and edges[side] >= room:
                reasons.append(_reach(side, bound, is_log))
            continue
        # strongly nonlinear or flat: one more point at the quadratic estimate of the edge
        guess = d1 / np.sqrt(q1) if q1 > 0 else MAX_SIGMAS * du
        d2 = min(max(guess, 0.2 * du), MAX_SIGMAS * du, room)
        q2 = q_at(uc + side * d2) if abs(d2 - d1) > 1e-3 * du else q1
        if not np.isfinite(q2):
            edges[side] = d1
            continue
        # sqrt(q) is linear in the offset where the profile is quadratic: interpolate
        s1, s2 = np.sqrt(q1), np.sqrt(q2)
        if s2 >= 1.0 or s1 >= 1.0:
            (da, sa), (db, sb) = sorted([(d1, s1), (d2, s2)])
            edge = da + (1.0 - sa) * (db - da) / (sb - sa) if sb != sa else db
            edges[side] = float(np.clip(edge, 0.0, max(da, db)))
        else:  # below the threshold at both points: open towards the bound or flat
            edges[side] = room if d2 >= room - 1e-12 else d2
            if d2 >= room - 1e-12:
                reasons.append(_reach(side, bound, is_log))
            else:
                reasons.append(
                    f"flat profile: below the 95 % threshold {MAX_SIGMAS:g} standard errors "
                    f"{'below' if side < 0 else 'above'} the value"
                )
    # the profile's offsets, applied to the fitted value (not the profile data's optimum)
    u_fit = _to_u(values[i], is_log)
    lo = max(_from_u(u_fit - edges[-1], is_log), float(lower[i]))
    hi = min(_from_u(u_fit + edges[1], is_log), float(upper[i]))
    return ParameterProfile(
        "", theta, (lo, hi), not reasons, "; ".join(reasons) or "profile rises on both sides",
        float(threshold), points, total_nfev,
    )


def _reach(side, bound_u, is_log) -> str:
    which = "lower" if side < 0 else "upper"
    return f"the 95 % interval reaches the {which} bound ({_from_u(bound_u, is_log):.6g})"
