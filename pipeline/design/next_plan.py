"""What ``eer next`` starts from: the fit's parameters, covariance, residual model and targets.

Read from a params.json through :mod:`pipeline.fit_record` (no calibration code):

- the rig fit's free parameters (``correlation.names``), their values, bounds,
  ``stderr`` and ``stderr_ess`` [their units] and ``correlation``: the reported
  covariance is ``corr * outer(stderr, stderr)``, and the campaign's information is its
  inverse;
- ``fit.residual_model`` (scales, weights, decimation, autocorrelation times, ``s2``,
  the forward-difference steps), so that a candidate's information means what the
  fit's does;
- the targets: ``--target`` names, or by default the parameters ``identified: false``
  whose reason is not a model error only (:func:`classify_reason`).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import ParameterError
from pipeline.information import safe_inv

#: reason phrases of the fit (pipeline.calibrate.trust, direct_checks) that say a
#: parameter stands in for a model error: more runs of the same model cannot fix that
MODEL_ERROR_PHRASES = (
    "compensates a model error",
    "subsets disagree by more than the value",
    "compensate for others",
    "trades this gain against",
    "does not represent the stall",
)
#: reason phrases that say the data do not pin a parameter down (more runs can)
DATA_PHRASES = (
    "do not pin it down",
    "constrain their combination",
    "bound",
    "model fails next to",
    "no standard error",
)


def classify_reason(reason: str) -> str:
    """``"model-error"`` when every cause in ``reason`` that makes a parameter not
    identified is a model error (:data:`MODEL_ERROR_PHRASES`) and none says the data
    fall short (:data:`DATA_PHRASES`); else ``"data"``."""
    text = reason or ""
    model = any(p in text for p in MODEL_ERROR_PHRASES)
    data = any(p in text for p in DATA_PHRASES)
    return "model-error" if model and not data else "data"


@dataclass(frozen=True)
class NextProblem:
    """The campaign's information and the targets (parameter units throughout).

    Attributes
    ----------
    names : list of str
        The rig fit's free parameters, in the covariance's order.
    values, lower, upper, stderr, stderr_ess, steps : ndarray
        Fitted values, bounds, reported and autocorrelation-only standard errors, and
        forward-difference steps [parameter units].
    cov : ndarray
        The reported covariance ``corr * outer(stderr, stderr)``.
    inflation : ndarray
        ``stderr / stderr_ess`` [-]: how much the reported errors exceed those of the
        residuals' information alone (the run bootstrap, input noise, subset spread).
    ci95 : dict
        ``name -> (lo, hi)`` now [unit]: the file's ``ci95``, else +-1.96 stderr.
    targets : list of str
    excluded : dict
        ``name -> reason`` of the not-identified parameters left out.
    optimistic : dict
        ``name -> why`` for targets whose interval is non-linear or bounded.
    model : dict
        ``FitRecord.residual_model``.
    """

    names: list
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    stderr: np.ndarray
    stderr_ess: np.ndarray
    steps: np.ndarray
    cov: np.ndarray
    inflation: np.ndarray
    ci95: dict
    targets: list
    excluded: dict
    optimistic: dict
    model: dict

    @property
    def info(self) -> np.ndarray:
        """The campaign's information, the inverse of :attr:`cov` [1/unit^2]."""
        return safe_inv(self.cov)

    @property
    def target_index(self) -> list[int]:
        """Indices of the targets in :attr:`names`."""
        return [self.names.index(t) for t in self.targets]


def _covariance(record) -> tuple[list, np.ndarray]:
    """``(names, corr)`` of the rig fit, or ParameterError when the file has none."""
    corr = record.doc.get("correlation")
    names = corr.get("names") if isinstance(corr, dict) else None
    matrix = corr.get("matrix") if isinstance(corr, dict) else None
    if not names or matrix is None:
        raise ParameterError(
            f"{record.source}: no covariance (no 'correlation' of the free parameters; "
            "eer next needs a params.json written by eer fit)"
        )
    try:
        m = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (len(names), len(names)):
        raise ParameterError(
            f"{record.source}: 'correlation.matrix' is not {len(names)} x {len(names)}"
        )
    return list(names), m


def _steps(record, names, values, lower, upper, model) -> np.ndarray:
    """The fit's forward-difference steps: ``residual_model.steps``, else its rule
    ``rel_step * max(|value|, abs_floor, 1 % of the span)`` [parameter units]."""
    given = model.get("steps") or {}
    fd = model.get("fd") or {}
    rel, floor = float(fd.get("rel_step", 1e-3)), float(fd.get("abs_floor", 1e-12))
    span = upper - lower
    rule = rel * np.maximum(np.maximum(np.abs(values), floor), 0.01 * span)
    rule = np.where(rule > 0, rule, rel * span)
    out = np.array([float(given.get(n, h) or h) for n, h in zip(names, rule, strict=True)])
    return np.where(np.isfinite(out) & (out > 0), out, rule)


def _pick_targets(record, names, stderr, asked) -> tuple[list, dict]:
    """``(targets, excluded)``; ParameterError for a bad ``--target``."""
    params = record.parameters
    if asked:
        for t in asked:
            if t not in params:
                near = difflib.get_close_matches(t, names, n=1, cutoff=0.5)
                hint = f"; did you mean {near[0]}?" if near else ""
                raise ParameterError(f"--target {t}: unknown parameter{hint}")
            if t not in names:
                stage = " (a supply-stage parameter: eer next predicts the rig fit's)" if (
                    params[t].stage == "supply" and params[t].vary) else ""
                raise ParameterError(
                    f"--target {t}: not a free parameter of the rig fit{stage}; free: "
                    + ", ".join(names)
                )
            se = stderr[names.index(t)]
            if not (math.isfinite(se) and se > 0):
                raise ParameterError(f"--target {t}: no finite standard error in {record.source}")
        return list(dict.fromkeys(asked)), {}
    targets, excluded = [], {}
    for n in names:
        p = params.get(n)
        if p is None or p.identified is not False:
            continue
        if classify_reason(p.reason) == "model-error":
            excluded[n] = "compensates a model error: more runs cannot fix that (" + p.reason + ")"
        else:
            targets.append(n)
    for n, p in params.items():  # the supply stage's flags: not this prediction's
        if p.vary and p.stage == "supply" and p.identified is False:
            excluded[n] = ("a supply-stage (regulator) parameter: eer next predicts the rig "
                           "fit's parameters only")
    if not targets:
        raise ParameterError(
            f"{record.source}: no target: no free parameter of the rig fit is flagged not "
            "identified for want of data (give --target NAME,...)"
        )
    return targets, excluded


def _optimistic(record, name: str, v: float, se: float, lo: float, hi: float,
                bounds: tuple[float, float]) -> str:
    """Why the linear prediction of ``name`` is optimistic, or ''."""
    entry = record.doc.get("parameters", {}).get(name, {})
    method = str(entry.get("ci_method") or "")
    why = []
    if lo <= bounds[0] or hi >= bounds[1]:
        why.append("its interval reaches a bound")
    below, above = v - lo, hi - v
    wald = 1.96 * se
    if "profile" in method and wald > 0 and (
        max(below, above) > 1.3 * min(below, above) or not 0.77 < (below + above) / (2 * wald) < 1.3
    ):
        why.append("its profile is not the linearised (Wald) interval")
    # the Wald floor is the linearised interval itself (more runs shrink it); the other
    # widenings (subset spread, weight sensitivity, direct checks) are model errors
    widened = [m for m in method.split("+")[1:] if m != "wald-floor"]
    if widened:
        why.append(f"its interval was widened ({'+'.join(widened)}), which more runs need "
                   "not shrink")
    return "; ".join(why)


def next_problem(record, targets: list[str] | None = None) -> NextProblem:
    """The :class:`NextProblem` of a params.json record.

    Parameters
    ----------
    record : FitRecord
    targets : list of str, optional
        ``--target`` names (default: the not-identified ones, see the module docstring).

    Raises
    ------
    ParameterError
        No covariance, an unknown or not-free target, a target without a finite
        standard error, no target at all.
    """
    names, corr = _covariance(record)
    params = record.parameters
    missing = [n for n in names if n not in params or params[n].value is None]
    if missing:
        raise ParameterError(f"{record.source}: correlation names {missing} have no value")
    values = np.array([params[n].value for n in names], dtype=float)
    lower = np.array([-np.inf if params[n].min is None else params[n].min for n in names])
    upper = np.array([np.inf if params[n].max is None else params[n].max for n in names])
    stderr = np.array([np.nan if params[n].stderr is None else params[n].stderr for n in names])
    ess = [record.doc["parameters"][n].get("stderr_ess") for n in names]
    stderr_ess = np.array([s if isinstance(s, int | float) and s else np.nan for s in ess], float)
    asked = [t.strip() for t in (targets or []) if t.strip()]
    chosen, excluded = _pick_targets(record, names, stderr, asked)
    bad = [n for n, s in zip(names, stderr, strict=True) if not (math.isfinite(s) and s > 0)]
    if bad:
        raise ParameterError(
            f"{record.source}: no covariance: free parameter(s) {', '.join(bad)} have no "
            "finite standard error"
        )
    cov = np.nan_to_num(corr) * np.outer(stderr, stderr)
    np.fill_diagonal(cov, stderr**2)
    model = record.residual_model
    if not model.get("signals"):
        raise ParameterError(f"{record.source}: no fit record of the residuals (fit.signal_scale)")
    inflation = np.where(np.isfinite(stderr_ess) & (stderr_ess > 0), stderr / stderr_ess, 1.0)
    ci = {}
    optimistic = {}
    for i, n in enumerate(names):
        given = params[n].ci95
        if given and given[0] is not None and given[1] is not None:
            ci[n] = (float(given[0]), float(given[1]))
        else:
            ci[n] = (values[i] - 1.96 * stderr[i], values[i] + 1.96 * stderr[i])
        if n in chosen:
            why = _optimistic(record, n, values[i], stderr[i], *ci[n], (lower[i], upper[i]))
            if why:
                optimistic[n] = why
    steps = _steps(record, names, values, lower, upper, model)
    return NextProblem(
        names, values, lower, upper, stderr, stderr_ess, steps, cov, inflation, ci,
        chosen, excluded, optimistic, model,
    )
