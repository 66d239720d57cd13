"""One fit stage, shared by the rig fit (``fitting``) and the supply stage (``supply``).

A stage is, in this order:

1. start and bounds (:func:`start_and_bounds`): each free parameter's configured
   start, else the start set's value, clipped into its bounds;
2. the fit (:func:`run_stage`): lmfit ``least_squares`` of an :class:`Objective` from
   that start, at most ``max_nfev`` evaluations, with a progress bar;
3. the uncertainty at the optimum (``pipeline.calibrate.trust.uncertainty.estimate``) and the
   identifiability flags (:meth:`StageFit.flag`).

:class:`StageFit` is the result of either stage. Both stages build their objective and
evaluators themselves (the rig fit's global stage and run subsets come before its
local stage; the supply stage has its own runs), so neither imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.objective import Objective, minimize
from pipeline.calibrate.trust.uncertainty import Uncertainty, estimate, flags_of_fit
from pipeline.config import nearest_key
from pipeline.errors import FitError, ParameterError
from pipeline.progress import progress_bar


def start_and_bounds(cfg: FitConfig, base, where: str = "fit.free"):
    """Start values and bounds of ``cfg.free`` [parameter units] on parameter set ``base``.

    Returns
    -------
    (start, lower, upper) : ndarray
        The start is the configured ``value``, else ``base``'s, clipped into the bounds.

    Raises
    ------
    ParameterError
        A free parameter is not a parameter of the model (the nearest valid name given).
    """
    known = list(base.names)
    unknown = [n for n in cfg.names if n not in known]
    if unknown:
        near = [nearest_key(n, known) for n in unknown]
        hint = "; ".join(f"{n}: did you mean {m}?" for n, m in zip(unknown, near, strict=True) if m)
        raise ParameterError(
            f"{where}: {', '.join(unknown)} not parameters of the model "
            f"{'(' + hint + ') ' if hint else ''}(valid: {', '.join(known)})"
        )
    base_vals = dict(base.values())
    start = np.array(
        [p.value if p.value is not None else base_vals[p.name] for p in cfg.free], dtype=float
    )
    lower = np.array([p.min for p in cfg.free])
    upper = np.array([p.max for p in cfg.free])
    return np.clip(start, lower, upper), lower, upper


@dataclass
class StageFit:
    """Outcome of one fit stage (the rig fit's local stage, or the supply stage).

    Attributes
    ----------
    names : list of str
        Free parameters, in fit order.
    start, lower, upper, values : ndarray
        Start, bounds and optimum [parameter units].
    out : lmfit.MinimizerResult
        lmfit's result (``nfev``, ``success``, ``message``).
    r, jac : ndarray
        Scaled residuals [-] and their Jacobian at the optimum.
    uncertainty : Uncertainty
        Standard errors and correlation at the optimum.
    rms : ndarray
        Residual RMS per signal at the optimum [signal units].
    at_bound : list of bool
    flags : list of dict
        Identifiability flags (``fit.flags``).
    fixed : dict
        Parameters set for this stage (the supply stage's ``set``) [their units].
    record : dict
        The stage's record for params.json (the supply stage's ``fit.supply_stage``).
    """

    names: list[str]
    start: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    values: np.ndarray
    out: object
    r: np.ndarray
    jac: np.ndarray
    uncertainty: Uncertainty
    rms: np.ndarray
    at_bound: list[bool] = field(default_factory=list)
    flags: list[dict] = field(default_factory=list)
    fixed: dict[str, float] = field(default_factory=dict)
    record: dict = field(default_factory=dict)

    @property
    def stderr(self) -> np.ndarray:
        """Standard errors of ``values`` [parameter units]."""
        return np.asarray(self.uncertainty.stderr, dtype=float)

    def flag(self, cfg: FitConfig) -> list[dict]:
        """Set (and return) ``at_bound`` and the flags from the current ``uncertainty``."""
        self.at_bound, self.flags = flags_of_fit(
            self.names, self.values, self.lower, self.upper, self.uncertainty, cfg.flags
        )
        return self.flags


def run_stage(
    objective: Objective,
    cfg: FitConfig,
    start: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_nfev: int,
    bootstrap: int,
    seed: int,
    max_lag: int | None,
    title: str,
    quiet: bool = True,
    label: str = "",
    restart: bool = False,
) -> StageFit:
    """Fit ``objective`` from ``start``, then its uncertainty and flags at the optimum.

    Parameters
    ----------
    objective : Objective
        The stage's objective (its evaluator open).
    cfg : FitConfig
        The stage's configuration (free parameters, ``local`` tolerances, ``flags``).
    start, lower, upper : ndarray
        From :func:`start_and_bounds` (or a later start inside the bounds).
    max_nfev : int
        Evaluation budget of the least-squares fit.
    bootstrap, seed, max_lag : int, int, int or None
        ``estimate``'s run bootstrap (:mod:`pipeline.calibrate.trust.uncertainty`), its
        seed and the ACF lag limit.
    title : str
        Progress-bar title.
    quiet : bool
        No progress bar.
    label : str
        Prefix of the error messages (``"supply stage: "``).
    restart : bool
        Start again with fresh forward differences where the least-squares fit stops by
        a tolerance early (``objective.minimize``; ``local.restart_min_nfev``).

    Raises
    ------
    FitError
        The model fails at the fitted values, or they are not finite.
    """
    with progress_bar(title, max_nfev, quiet) as advance:
        objective.advance = advance
        out = minimize(objective, cfg, start, max_nfev, restart=restart)
    objective.advance = None
    values = np.array([out.params[n].value for n in cfg.names])
    r = objective.residual_at(values)
    if r is None or not np.all(np.isfinite(values)):
        raise FitError(f"{label}model fails at the fitted values: {objective.last_error}")
    jac = objective.jacobian_at(values)
    series, snames, run_of = objective.resid.layout()
    uncertainty = estimate(
        jac, r, series, snames, run_of, n_bootstrap=bootstrap, seed=seed, max_lag=max_lag
    )
    rms = objective.resid.rms_by_signal(objective.sims_at(values))
    fit = StageFit(list(cfg.names), start, lower, upper, values, out, r, jac, uncertainty, rms)
    fit.flag(cfg)
    return fit
