"""Warm-started refits from a fitted optimum, for profiles and subset checks.

A profile point (one parameter held at a value, the others re-optimised) and a refit on
a subset of the runs both start next to the optimum, where the fit's own Jacobian is
still a good one. :func:`refit` therefore runs scipy's trust-region least squares with
that Jacobian (its rows of the runs refitted), updated by Broyden's rank-one formula
from every accepted step: each evaluation costs one simulation of the refitted runs and
no new finite differences.

:func:`conditional_start` is the linear prediction of the re-optimised values when one
parameter moves (the regression of the others on it under the covariance), so a
profile refit starts where the linearised problem has its optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

#: residual returned where the model fails, so the optimiser steps back
FAILED_RESIDUAL = 1e3


@dataclass
class Refit:
    """Outcome of :func:`refit`: the full vector, its cost and the evaluations used."""

    values: np.ndarray
    cost: float
    nfev: int
    success: bool
    message: str


def refit(
    objective,
    start: np.ndarray,
    jac: np.ndarray,
    free: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_nfev: int,
    tol: float = 1e-6,
) -> Refit:
    """Minimise ``objective``'s cost over the parameters ``free``, the others held.

    Parameters
    ----------
    objective : Objective
        Residuals of the refitted runs (``residual_at(v)``, None where the model fails).
    start : ndarray, shape (p,)
        Full parameter vector to start from; entries outside ``free`` are held
        [parameter units].
    jac : ndarray, shape (n, p)
        Jacobian of the objective's residuals near ``start`` [1/parameter unit].
    free : ndarray of int
        Indices of the parameters that vary.
    lower, upper : ndarray, shape (p,)
        Bounds [parameter units].
    max_nfev : int
        Most evaluations (each one simulation of the objective's runs).
    tol : float
        ``ftol`` and ``xtol`` of scipy's ``least_squares``.

    Returns
    -------
    Refit
        The best vector evaluated, with its cost ``r @ r`` (inf where every
        evaluation failed).
    """
    start = np.asarray(start, dtype=float)
    free = np.asarray(free, dtype=int)
    lo, hi = lower[free], upper[free]
    w0 = np.clip(start[free], lo, hi)
    best = {"cost": np.inf, "v": start.copy()}
    n_ref = [jac.shape[0]]

    def full(w):
        v = start.copy()
        v[free] = w
        return v

    def fun(w):
        v = full(w)
        r = objective.residual_at(v)
        if r is None:
            return np.full(n_ref[0], FAILED_RESIDUAL)
        cost = float(r @ r)
        if cost < best["cost"]:
            best.update(cost=cost, v=v)
        return r

    state = {"j": np.array(jac[:, free], dtype=float), "w": None, "r": None}

    def jacobian(w):
        r = fun(w)  # cached by the objective: no second simulation
        if state["w"] is not None:
            dw = w - state["w"]
            if np.any(dw):
                j = state["j"]
                state["j"] = j + np.outer(r - state["r"] - j @ dw, dw) / float(dw @ dw)
        state["w"], state["r"] = np.array(w, dtype=float), r
        return state["j"]

    if free.size == 0:
        fun(w0)
        return Refit(best["v"], best["cost"], 1, np.isfinite(best["cost"]), "nothing to vary")
    out = least_squares(
        fun,
        w0,
        jac=jacobian,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        max_nfev=int(max_nfev),
        ftol=tol,
        xtol=tol,
        gtol=1e-10,
    )
    return Refit(best["v"], best["cost"], int(out.nfev), bool(out.success), str(out.message))


def conditional_start(
    center: np.ndarray, cov: np.ndarray, i: int, value: float, lower, upper
) -> np.ndarray:
    """The other parameters' linearised optimum with parameter ``i`` held at ``value``.

    ``center + cov[:, i] / cov[i, i] * (value - center[i])``, clipped to the bounds:
    the regression of the others on parameter ``i`` under the covariance ``cov``
    [parameter units].
    """
    v = np.asarray(center, dtype=float).copy()
    c = np.asarray(cov, dtype=float)
    if np.isfinite(c[i, i]) and c[i, i] > 0:
        slope = np.where(np.isfinite(c[:, i]), c[:, i] / c[i, i], 0.0)
        v = v + slope * (value - center[i])
    v[i] = value
    return np.clip(v, lower, upper)
