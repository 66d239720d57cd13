"""The error that the noise of a measured model input puts on the fitted parameters.

With ``fit.supply: measured`` the logged supply pressure ``p_s`` is the supply line's
boundary in the replay: the model is driven by a noisy measurement. That noise is not
in the residuals' error model (an errors-in-variables problem), and through the
nonlinear nozzle flows it shifts the optimum. On synthetic runs with the bench's
0.42 kPa sensor noise on ``p_s``, the effective area ``A_ae`` came back 3.6 of its
residual-based standard errors off; without the noise on ``p_s``, within one.

The shift is measured, not assumed: the boundary is perturbed by ``k`` fresh
realisations of white noise of the standard deviation measured on each run's own
``p_s`` (:func:`noise_sd`), every run is simulated again at the optimum, and one
Gauss-Newton step ``delta_k = -(J^T J)^-1 J^T (r_k - r)`` gives the parameters' shift
for each. The RMS over the realisations holds both the scatter and the systematic
(Jensen) shift that one more dose of noise causes, i.e. what the dose already in the
data may have done; it is added in quadrature to the standard errors.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.calibrate.trust.uncertainty import safe_inv

#: the boundary columns of a run's valve table that are measurements [Pa abs]
BOUNDARY_COLUMNS = ("p_s",)


def noise_sd(y: np.ndarray) -> float:
    """White-noise standard deviation of a logged signal [its unit].

    ``1.4826 median(|diff y|) / sqrt(2)``: the first differences of white noise of
    standard deviation s have standard deviation ``s sqrt(2)``; the median ignores the
    steps and transients of the signal itself.
    """
    d = np.diff(np.asarray(y, dtype=float))
    d = d[np.isfinite(d)]
    if d.size < 2:
        return 0.0
    return float(1.4826 * np.median(np.abs(d)) / np.sqrt(2.0))


def perturbed_items(items, k: int, seed: int) -> list[list]:
    """``k`` copies of the fit's runs (RunFitData) with fresh noise on their measured
    boundary columns; an empty list where the runs have none (supply modelled)."""
    cols = [c for c in BOUNDARY_COLUMNS if items and c in items[0].valve_table.columns]
    if not cols or k <= 0:
        return []
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(k)):
        copies = []
        for it in items:
            table = it.valve_table.copy()
            for c in cols:
                y = table[c].to_numpy(dtype=float)
                table[c] = y + rng.normal(0.0, noise_sd(y), y.size)
            copies.append(dataclasses.replace(it, valve_table=table))
        out.append(copies)
    return out


def parameter_shifts(jac: np.ndarray, r0: np.ndarray, perturbed: list[np.ndarray]) -> np.ndarray:
    """Gauss-Newton shifts of the optimum, one row per perturbed residual vector.

    Parameters
    ----------
    jac : ndarray, shape (n, p)
        Jacobian at the optimum [1/parameter unit].
    r0 : ndarray, shape (n,)
        Residuals at the optimum with the logged boundary.
    perturbed : list of ndarray, shape (n,)
        Residuals at the optimum with perturbed boundaries.

    Returns
    -------
    ndarray, shape (k, p)
        ``-(J^T J)^-1 J^T (r_k - r0)`` [parameter units].
    """
    if not perturbed:
        return np.zeros((0, jac.shape[1]))
    c = safe_inv(jac.T @ jac)
    return np.array([-c @ (jac.T @ (r - r0)) for r in perturbed])


def convergence_shift(jac: np.ndarray, r: np.ndarray, at_bound) -> np.ndarray:
    """The Gauss-Newton step still open at the final point [parameter units].

    Zero at an exact optimum; a fit stopped by its evaluation budget, or by ``ftol``
    on a shallow valley, is this far from its own optimum. Parameters at a bound get
    0 (the step would leave the box).
    """
    step = -safe_inv(jac.T @ jac) @ (jac.T @ r)
    return np.where(np.asarray(at_bound, dtype=bool), 0.0, np.abs(step))
