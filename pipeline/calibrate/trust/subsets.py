"""Do subsets of the campaign agree on the parameters? Refits split by operating point.

A model that is right for the rig gives the same parameters from the runs at 5 bar as
from those at 7 bar, and from the 2 L tank as from the 5 L one. Where the model is wrong,
the fit makes its parameters compensate, and they compensate differently at different
operating points: the subset values then disagree by more than their errors, which no
standard error of the joint fit can show.

For each split (by supply pressure and by tank volume) every group of runs is refitted
from the joint optimum with all parameters free (:func:`refit.refit`: the joint fit's
Jacobian rows of those runs, Broyden-updated). A group's standard error is the joint
one scaled by the group's share of the information, ``sigma_g,i = sigma_i
sqrt(C_g,ii / C_ii)`` with ``C = (J^T J)^-1``; since the group's runs are part of the
joint fit, the difference of the two estimates has variance ``sigma_g^2 - sigma^2``
(nested estimators, Hausman 1978), floored at a quarter of ``sigma_g^2``. The statistic
``chi2 = sum_g z_g^2`` with ``G - 1`` degrees of freedom tests agreement per split and
parameter; below ``p_min`` (default 0.01) the subsets disagree, and the parameter's
interval is widened by the spread of the group values (their standard deviation times
the 95 % t quantile, in quadrature with the profile's half-widths). Nothing is dropped:
the widening and its size are recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from pipeline.calibrate.trust.refit import refit
from pipeline.calibrate.trust.uncertainty import safe_inv

#: the operating-point factors the campaign is split by (RunMeta attributes)
SPLITS = {"supply_pressure_bar": "supply pressure", "tank_volume_l": "tank volume"}


@dataclass
class SplitResult:
    """Refits of the groups of one split, and the agreement of each parameter."""

    factor: str
    groups: list[dict] = field(default_factory=list)  # level, runs, values, stderr, nfev
    chi2: dict[str, float] = field(default_factory=dict)
    dof: int = 0
    p_value: dict[str, float] = field(default_factory=dict)
    spread: dict[str, float] = field(default_factory=dict)  # sd of the group values

    def record(self) -> dict:
        """JSON-ready record (``fit.subset_consistency`` of params.json)."""
        return {
            "factor": self.factor,
            "groups": self.groups,
            "chi2": self.chi2,
            "dof": self.dof,
            "p_value": self.p_value,
            "spread": self.spread,
        }


def group_runs(items, factor: str) -> dict[float, list[int]]:
    """Indices of ``items`` (RunFitData) by the value of their metadata ``factor``."""
    groups: dict[float, list[int]] = {}
    for k, it in enumerate(items):
        level = getattr(it.meta, factor, None)
        if level is None:
            continue
        groups.setdefault(round(float(level), 6), []).append(k)
    return dict(sorted(groups.items()))


def split_refits(
    objective_for,
    items,
    jac: np.ndarray,
    run_of_row: np.ndarray,
    values: np.ndarray,
    stderr: np.ndarray,
    names: list[str],
    lower: np.ndarray,
    upper: np.ndarray,
    max_nfev: int = 5,
    min_runs: int = 2,
    advance=None,
) -> list[SplitResult]:
    """Refit every group of every split in :data:`SPLITS`.

    Parameters
    ----------
    objective_for : callable
        ``objective_for(run_indices)`` -> Objective over those runs (same residual
        scales as the joint fit).
    items : list of RunFitData
        The joint fit's runs.
    jac : ndarray, shape (n, p)
        The joint fit's Jacobian at ``values`` [1/parameter unit].
    run_of_row : ndarray of int, shape (n,)
        Run index (into ``items``) of each residual row.
    values, stderr : ndarray, shape (p,)
        Joint estimates and their honest standard errors [parameter units].
    names : list of str
    lower, upper : ndarray
        Bounds [parameter units].
    max_nfev : int
        Evaluations of each group refit.
    min_runs : int
        Groups with fewer runs are not refitted (too little to fit every parameter).
    advance : callable or None
        Called after each group refit (progress).
    """
    p = values.size
    c_all = np.diag(safe_inv(jac.T @ jac))
    out = []
    for factor in SPLITS:
        groups = group_runs(items, factor)
        res = SplitResult(factor)
        zs = []
        vals = []
        for level, runs in groups.items():
            if len(runs) < min_runs:
                continue
            rows = np.isin(run_of_row, runs)
            jg = jac[rows]
            objective = objective_for(runs)
            fit = refit(objective, values, jg, np.arange(p), lower, upper, max_nfev)
            if advance is not None:
                advance()
            c_g = np.diag(safe_inv(jg.T @ jg))
            with np.errstate(invalid="ignore", divide="ignore"):
                se_g = stderr * np.sqrt(c_g / c_all)
                var_d = np.maximum(se_g**2 - stderr**2, 0.25 * se_g**2)
                z = (fit.values - values) / np.sqrt(var_d)
            res.groups.append(
                {
                    "level": level,
                    "runs": [items[k].run_id for k in runs],
                    "values": dict(zip(names, map(float, fit.values), strict=True)),
                    "stderr": dict(zip(names, map(float, se_g), strict=True)),
                    "z": dict(zip(names, map(float, z), strict=True)),
                    "cost": float(fit.cost),
                    "nfev": fit.nfev,
                }
            )
            zs.append(z)
            vals.append(fit.values)
        if len(zs) < 2:
            continue
        zs, vals = np.array(zs), np.array(vals)
        res.dof = len(zs) - 1
        for j, name in enumerate(names):
            zj = zs[:, j]
            if not np.all(np.isfinite(zj)):
                continue
            chi2 = float(np.sum(zj**2))
            res.chi2[name] = chi2
            res.p_value[name] = float(stats.chi2.sf(chi2, res.dof))
            res.spread[name] = float(np.std(vals[:, j], ddof=1))
        out.append(res)
    return out


def widen(
    names: list[str],
    values: np.ndarray,
    ci95: dict[str, tuple[float, float]],
    splits: list[SplitResult],
    lower: np.ndarray,
    upper: np.ndarray,
    p_min: float = 0.01,
) -> dict[str, dict]:
    """Widen the intervals of the parameters on which the subsets disagree.

    Returns per parameter ``{"ci95", "widened", "spread", "by", "p_value"}``: the interval
    after widening (unchanged where every split agrees, p >= ``p_min``), the spread
    added [parameter unit] and the split that decided it.
    """
    out = {}
    for i, name in enumerate(names):
        lo, hi = ci95[name]
        worst = None
        for s in splits:
            pv = s.p_value.get(name)
            if pv is None or pv >= p_min:
                continue
            add = float(stats.t.ppf(0.975, s.dof)) * s.spread[name]
            if worst is None or add > worst[1]:
                worst = (s.factor, add, pv)
        entry = {"ci95": (lo, hi), "widened": False, "spread": 0.0, "by": None,
                 "p_value": min((s.p_value.get(name, 1.0) for s in splits), default=None)}
        if worst is not None:
            v = float(values[i])
            lo_w = v - np.hypot(v - lo, worst[1])
            hi_w = v + np.hypot(hi - v, worst[1])
            entry.update(
                ci95=(max(lo_w, float(lower[i])), min(hi_w, float(upper[i]))),
                widened=True,
                spread=worst[1],
                by=worst[0],
                p_value=worst[2],
            )
        out[name] = entry
    return out


def weight_shifts(
    jac: np.ndarray,
    r: np.ndarray,
    series: np.ndarray,
    series_names: list[str],
    tau: dict[str, float],
    groups: dict[str, np.ndarray],
    names: list[str],
    factors: tuple[float, ...] = (4.0, 0.25),
    extra_sd: np.ndarray | None = None,
) -> list[dict]:
    """How far the optimum moves when the weight of one group of residual rows changes
    (Gauss-Newton, exact for the linearised problem; no simulation).

    For a model that is right, every weighting estimates the same parameters, and the
    shift ``D = theta_W - theta`` is noise of variance ``s^2 sum_k tau_k M_k M_k^T``,
    ``M_k = C_W J_k^T W_k - C J_k^T`` over residual series k (``tau_k`` its integrated
    autocorrelation time, ``C = (J^T J)^-1``, ``C_W = (J^T W J)^-1``). Where the model
    is wrong, the parameters compensate the misfit of each signal and each phase of the
    stroke differently, and the shift is far larger than that noise: ``z`` says by
    how much.

    Parameters
    ----------
    jac : ndarray, shape (n, p)
        Jacobian of the scaled residuals at the optimum [1/parameter unit].
    r : ndarray, shape (n,)
        Scaled residuals at the optimum [-].
    series : ndarray of int, shape (n,)
        Residual series of each row; ``series_names[k]`` is ``run_id:signal``.
    tau : dict
        Integrated autocorrelation time of each series [samples].
    groups : dict of str to ndarray of bool, shape (n,)
        The row groups whose weight is moved, one at a time (a signal, a phase).
    names : list of str
        Parameter names.
    factors : tuple of float
        Weight factors on the information of a group.
    extra_sd : ndarray, shape (p,), optional
        Scatter of the estimates from a source the residuals do not hold, added in
        quadrature to the shift's noise [parameter units]: the measured boundary's
        noise moves each weighting's optimum differently (:mod:`boundary_noise`).

    Returns
    -------
    list of dict
        ``{"group", "factor", "shift": {name: D [unit]}, "z": {name: z [-]}}``.
    """
    n, p = jac.shape
    s2 = float(r @ r) / max(n - p, 1)
    c0 = safe_inv(jac.T @ jac)
    t = np.array([tau.get(nm, 1.0) for nm in series_names])
    rows = [np.flatnonzero(series == k) for k in range(len(series_names))]
    step0 = c0 @ (jac.T @ r)
    out = []
    for label, sel in groups.items():
        sel = np.asarray(sel, dtype=bool)
        if not sel.any() or sel.all():
            continue
        for f in factors:
            w = np.where(sel, f, 1.0)
            cw = safe_inv(jac.T @ (jac * w[:, None]))
            d = -(cw @ (jac.T @ (w * r))) + step0
            var = np.zeros((p, p))
            for k, idx in enumerate(rows):
                jk, wk = jac[idx], w[idx]
                m = cw @ (jk * wk[:, None]).T - c0 @ jk.T  # p x n_k
                var += t[k] * (m @ m.T)
            sd = np.sqrt(np.clip(np.diag(var) * s2, 0.0, None))
            if extra_sd is not None:
                sd = np.hypot(sd, np.nan_to_num(np.asarray(extra_sd, dtype=float)))
            with np.errstate(invalid="ignore", divide="ignore"):
                z = np.where(sd > 0, d / sd, 0.0)
            out.append(
                {
                    "group": label,
                    "factor": f,
                    "shift": dict(zip(names, map(float, d), strict=True)),
                    "z": dict(zip(names, map(float, z), strict=True)),
                }
            )
    return out


def bonferroni_z(n_groups: int, alpha: float = 0.01) -> float:
    """Two-sided z threshold of family-wise level ``alpha`` over ``n_groups`` groups
    (the two factors of one group move the optimum in mirror: one test per group)."""
    return float(stats.norm.isf(alpha / (2.0 * max(n_groups, 1))))


def widen_by_weights(
    names: list[str],
    values: np.ndarray,
    ci95: dict[str, tuple[float, float]],
    shifts: list[dict],
    lower: np.ndarray,
    upper: np.ndarray,
    z_max: float,
) -> dict[str, dict]:
    """Widen the intervals of parameters whose optimum moves with a weighting by more
    than ``z_max`` of its noise (:func:`bonferroni_z`): by the largest such shift,
    in quadrature with the half-widths. Returns per parameter the interval, whether it
    was widened, the shift added [parameter unit] and the weighting that moved it."""
    out = {}
    for i, name in enumerate(names):
        lo, hi = ci95[name]
        worst = None
        for sh in shifts:
            z, d = sh["z"][name], abs(sh["shift"][name])
            if np.isfinite(z) and abs(z) > z_max and (worst is None or d > worst[0]):
                worst = (d, f"{sh['group']} x{sh['factor']:g}", z)
        entry = {"ci95": (lo, hi), "widened": False, "shift": 0.0, "by": None, "z": None}
        if worst is not None:
            v = float(values[i])
            entry.update(
                ci95=(
                    max(v - np.hypot(v - lo, worst[0]), float(lower[i])),
                    min(v + np.hypot(hi - v, worst[0]), float(upper[i])),
                ),
                widened=True,
                shift=worst[0],
                by=worst[1],
                z=float(worst[2]),
            )
        out[name] = entry
    return out
