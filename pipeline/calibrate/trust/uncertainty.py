"""Honest standard errors for a least-squares fit to autocorrelated residuals.

Residuals sampled at hundreds of Hz are strongly autocorrelated (the model error
is smooth), so the textbook covariance ``s^2 (J^T J)^-1`` counts every sample as
independent and understates the standard errors by the square root of the
integrated autocorrelation time. Two corrections are computed here:

* ``acf-ess``: each residual series (one signal of one run) contributes
  ``J_k^T J_k / tau_k`` to the information, ``tau_k`` its integrated
  autocorrelation time (Sokal's automatic window), i.e. its effective sample size
  is ``n_k / tau_k``.
* ``run-bootstrap``: runs are resampled with replacement and one Gauss-Newton step
  from the optimum is taken per resample (a linearised bootstrap over runs, the
  cluster-robust error); it also contains the run-to-run scatter of the model error.

The reported ``stderr`` is the larger of the two for each parameter, with
``stderr_method`` saying which one it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.information import safe_inv


def autocorrelation(r: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation of a series (FFT, mean removed) [-]; rho[0] = 1."""
    r = np.asarray(r, dtype=float)
    r = r[np.isfinite(r)] - np.nanmean(r)
    n = r.size
    if n < 2 or not np.any(r):
        return np.ones(1)
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(r, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n]
    return acf / acf[0]


def integrated_autocorr_time(r: np.ndarray, c: float = 5.0, max_lag: int | None = None) -> float:
    """Integrated autocorrelation time of ``r`` [samples], >= 1.

    ``tau = 1 + 2 sum_{k=1}^{M} rho_k`` with the smallest window ``M >= c tau``
    (Sokal 1997), capped at ``max_lag`` and at ``n / 2``; ``n / tau`` is the
    effective number of independent samples.
    """
    rho = autocorrelation(r)
    n = rho.size
    if n < 4:
        return 1.0
    cap = n // 2 if max_lag is None else min(int(max_lag), n // 2)
    taus = 2.0 * np.cumsum(rho[: cap + 1]) - 1.0
    m = np.arange(taus.size)
    ok = m >= c * taus
    tau = taus[np.argmax(ok)] if np.any(ok) else taus[-1]
    return float(min(max(tau, 1.0), n))


@dataclass
class Uncertainty:
    """Standard errors of the fitted parameters (in their own units) and how they were had."""

    stderr: np.ndarray
    stderr_method: list[str]
    stderr_naive: np.ndarray
    stderr_ess: np.ndarray
    stderr_bootstrap: np.ndarray | None
    covariance: np.ndarray
    correlation: np.ndarray
    tau: dict[str, float]
    n_samples: int
    n_effective: float


def _std_from_cov(cov: np.ndarray) -> np.ndarray:
    d = np.diag(cov).copy()
    d[~np.isfinite(d) | (d < 0)] = np.nan
    return np.sqrt(d)


def estimate(
    jac: np.ndarray,
    resid: np.ndarray,
    series: np.ndarray,
    series_names: list[str],
    run_of_series: np.ndarray,
    n_bootstrap: int = 200,
    seed: int = 0,
    max_lag: int | None = None,
) -> Uncertainty:
    """Standard errors from the Jacobian and residuals at the optimum.

    Parameters
    ----------
    jac : ndarray, shape (n, p)
        d(residual)/d(parameter) of the scaled residuals [1/parameter unit].
    resid : ndarray, shape (n,)
        Scaled residuals at the optimum [-].
    series : ndarray of int, shape (n,)
        Index of the residual series (one signal of one run) of each element.
    series_names : list of str
        Name of each series (``run_id:signal``).
    run_of_series : ndarray of int
        Run index of each series (the bootstrap resamples runs).
    n_bootstrap : int
        Number of bootstrap resamples over runs (0 = none).
    seed : int
        Seed of the bootstrap.
    max_lag : int or None
        Largest lag of the autocorrelation window [samples].
    """
    n, p = jac.shape
    dof = max(n - p, 1)
    s2 = float(resid @ resid) / dof
    info = jac.T @ jac
    cov_naive = s2 * safe_inv(info)

    tau = {}
    info_ess = np.zeros((p, p))
    n_eff = 0.0
    for k, name in enumerate(series_names):
        sel = series == k
        if not np.any(sel):
            continue
        t_k = integrated_autocorr_time(resid[sel], max_lag=max_lag)
        tau[name] = t_k
        jk = jac[sel]
        info_ess += jk.T @ jk / t_k
        n_eff += sel.sum() / t_k
    cov_ess = s2 * safe_inv(info_ess)
    se_naive = _std_from_cov(cov_naive)
    se_ess = _std_from_cov(cov_ess)

    se_boot = None
    cov = cov_ess
    if n_bootstrap and n_bootstrap > 1:
        runs = np.unique(run_of_series)
        a_run = []
        g_run = []
        run_elem = run_of_series[series]
        for r in runs:
            sel = run_elem == r
            jr = jac[sel]
            a_run.append(jr.T @ jr)
            g_run.append(jr.T @ resid[sel])
        a_run = np.array(a_run)
        g_run = np.array(g_run)
        rng = np.random.default_rng(seed)
        steps = []
        for _ in range(int(n_bootstrap)):
            counts = np.bincount(rng.integers(0, runs.size, runs.size), minlength=runs.size)
            a = np.tensordot(counts, a_run, axes=1)
            g = counts @ g_run
            steps.append(-safe_inv(a) @ g)
        steps = np.array(steps)
        cov_boot = np.cov(steps, rowvar=False).reshape(p, p)
        se_boot = np.sqrt(np.clip(np.diag(cov_boot), 0, None))

    stderr = se_ess.copy()
    method = ["acf-ess"] * p
    if se_boot is not None:
        for i in range(p):
            if np.isfinite(se_boot[i]) and (not np.isfinite(stderr[i]) or se_boot[i] > stderr[i]):
                stderr[i] = se_boot[i]
                method[i] = "run-bootstrap"
        # correlation from the ESS covariance, rescaled to the reported standard errors
    with np.errstate(invalid="ignore", divide="ignore"):
        d = _std_from_cov(cov)
        corr = cov / np.outer(d, d)
        cov_rep = corr * np.outer(stderr, stderr)
    return Uncertainty(
        stderr=stderr,
        stderr_method=method,
        stderr_naive=se_naive,
        stderr_ess=se_ess,
        stderr_bootstrap=se_boot,
        covariance=cov_rep,
        correlation=corr,
        tau=tau,
        n_samples=n,
        n_effective=n_eff,
    )


def identifiability_flags(
    names: list[str],
    values: np.ndarray,
    stderr: np.ndarray,
    corr: np.ndarray,
    rel_stderr_max: float = 0.5,
    corr_max: float = 0.95,
    at_bound: list[bool] | None = None,
) -> list[dict]:
    """Flags of poorly identified parameters.

    Returns a list of ``{"parameter", "reason", ...}``: ``rel_stderr`` (stderr/|value|
    above ``rel_stderr_max``), ``stderr_undefined``, ``correlation`` (``with`` the
    partner and the value, for |corr| above ``corr_max``), ``at_bound``.
    """
    flags = []
    for i, name in enumerate(names):
        se = stderr[i]
        if not np.isfinite(se):
            flags.append({"parameter": name, "reason": "stderr_undefined"})
        else:
            rel = se / abs(values[i]) if values[i] != 0 else np.inf
            if rel > rel_stderr_max:
                flags.append({"parameter": name, "reason": "rel_stderr", "rel_stderr": float(rel)})
        if at_bound and at_bound[i]:
            flags.append({"parameter": name, "reason": "at_bound"})
    p = len(names)
    for i in range(p):
        for j in range(i + 1, p):
            c = corr[i, j]
            if np.isfinite(c) and abs(c) > corr_max:
                flags.append(
                    {
                        "parameter": names[i],
                        "reason": "correlation",
                        "with": names[j],
                        "corr": float(c),
                    }
                )
    return flags


def flags_of_fit(names, values, lower, upper, uncertainty: Uncertainty, flags_cfg):
    """Which parameters ended at a bound, and the identifiability flags of a fit.

    Parameters
    ----------
    names : list of str
    values, lower, upper : ndarray
        Fitted values and their bounds [parameter units].
    uncertainty : Uncertainty
        The fit's standard errors and correlation.
    flags_cfg : pipeline.calibrate.config.Flags
        ``rel_stderr_max`` and ``corr_max`` [-] (the ``fit.flags`` section).

    Returns
    -------
    (list of bool, list of dict)
        ``at_bound`` per parameter (within 1e-6 of the span) and the flags.
    """
    span = np.asarray(upper) - np.asarray(lower)
    at_bound = [
        bool(abs(v - lo) <= 1e-6 * s or abs(hi - v) <= 1e-6 * s)
        for v, lo, hi, s in zip(values, lower, upper, span, strict=True)
    ]
    flags = identifiability_flags(
        list(names),
        values,
        uncertainty.stderr,
        uncertainty.correlation,
        float(flags_cfg.rel_stderr_max),
        float(flags_cfg.corr_max),
        at_bound,
    )
    return at_bound, flags
