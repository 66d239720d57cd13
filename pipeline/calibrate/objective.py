"""The fit's objective: scaled residuals of a set of runs and their Jacobian, for lmfit.

:class:`Objective` evaluates the residual vector at a parameter vector (cached with
the simulations behind it), its forward-difference Jacobian with every column
simulated in parallel (the sensor-gain columns exact, without a simulation), and
Broyden updates between full Jacobians; :func:`minimize` runs lmfit's trust-region
least squares on it; :func:`check_jacobian` compares Jacobians at two step sizes.
"""

from __future__ import annotations

import lmfit
import numpy as np

from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.evaluators import Evaluator
from pipeline.calibrate.problem import Residuals
from pipeline.errors import ModelError

#: sensor-gain parameters and the run-table signal each one scales (pipeline.model)
SENSOR_GAINS = {"g_pa": "p_a", "g_pb": "p_b", "g_pt": "p_t"}
#: sensor zero offsets [Pa] and the signal each one shifts
SENSOR_OFFSETS = {"o_pa": "p_a", "o_pb": "p_b", "o_pt": "p_t"}


class Objective:
    """Residual and forward-difference Jacobian for lmfit, over a set of runs.

    Parameters
    ----------
    evaluator : Evaluator, RunSubset or DaskEvaluator
        Simulates the runs (``simulate(vectors, runs)``).
    resid : Residuals
        Scaled residuals of the evaluator's runs; after its ``scale`` changes,
        :meth:`rescaled` recomputes the cached residual.
    runs : sequence of int
        This objective's runs (indices into the evaluator's).
    names : list of str
        The free parameters, in the order of the vectors.
    steps : ndarray
        Forward-difference steps [parameter units].
    lower, upper : ndarray
        Bounds [parameter units]; a step that would cross the upper bound is taken
        backwards.
    """

    def __init__(self, evaluator: Evaluator, resid: Residuals, runs, names, steps, lower, upper):
        self.evaluator = evaluator
        self.resid = resid
        self.runs = list(runs)
        self.names = list(names)
        self.steps = np.asarray(steps, dtype=float)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.nfev = 0
        self.n_fail = 0
        self.last_error = ""
        self._cache: dict[bytes, np.ndarray] = {}
        self._raw: dict[bytes, list] = {}  # the simulated signals behind the cached residual
        # sensor gains act on one output signal only: their Jacobian columns are exact
        # from the simulation at the point itself (no perturbed simulation)
        self.gain_signal = {
            i: SENSOR_GAINS[n]
            for i, n in enumerate(self.names)
            if n in SENSOR_GAINS and SENSOR_GAINS[n] in resid.signals
        }
        # ... and so do the zero offsets; a gain's column needs its signal's offset:
        # the free value's index, or the held value [Pa]
        self.offset_signal = {
            i: SENSOR_OFFSETS[n]
            for i, n in enumerate(self.names)
            if n in SENSOR_OFFSETS and SENSOR_OFFSETS[n] in resid.signals
        }
        base = getattr(evaluator, "base_params", None)
        self._held = dict(base.values()) if base is not None else {}
        self._n_ref = None
        self.refresh_every = 1
        self.log = None
        self.advance = None
        self.label = "local"
        self.n_jac = 0
        self.n_broyden = 0
        self._j_last = None
        self._x_last = None
        self._r_last = None
        self._since_full = 0
        self.best_cost = np.inf  # the lowest cost evaluated in the current minimisation
        self.costs: list[float] = []  # the cost of every evaluation (None: model failed)
        self.best_v = None

    def _vec(self, params) -> np.ndarray:
        return np.array([params[n].value for n in self.names], dtype=float)

    def uncached_residuals(self, vectors) -> list[np.ndarray | None]:
        """Residual vectors at several free-value vectors (simulated together, not
        cached; None for a point where the model failed)."""
        return self._residuals(self.evaluator.simulate(vectors, self.runs))

    def _residuals(self, sims) -> list[np.ndarray | None]:
        """Residual vectors of simulated runs (None for a failed simulation)."""
        out = []
        for s in sims:
            try:
                out.append(self.resid.vector(s, self.runs))
            except ModelError as exc:
                self.last_error = str(exc)
                out.append(None)
        return out

    def residual_at(self, v: np.ndarray) -> np.ndarray | None:
        """Residual vector at free values ``v`` (cached), None when the model failed."""
        key = np.asarray(v, dtype=float).tobytes()
        if key not in self._cache:
            self.seed(v, self.evaluator.simulate([v], self.runs)[0])
        return self._cache[key]

    def sims_at(self, v: np.ndarray) -> list:
        """The simulated signals of the objective's runs at ``v``, cached with its residual
        (entries as :meth:`Evaluator.simulate` gives them; a str for a failed run)."""
        self.residual_at(v)
        return self._raw[np.asarray(v, dtype=float).tobytes()]

    def seed(self, v: np.ndarray, sims: list) -> None:
        """Take ``sims`` (the objective's runs simulated at ``v``) as the cached point."""
        key = np.asarray(v, dtype=float).tobytes()
        self._raw = {key: sims}
        self._cache = {key: self._residuals([sims])[0]}

    def scale_to_discrepancy(self, sims: list) -> None:
        """Raise each signal's scale to sqrt(accuracy^2 + rms^2), rms that of the residuals
        of ``sims`` (the objective's runs simulated at one point), and recompute the
        cached residual."""
        res = self.resid
        res.scale = np.sqrt(res.sigma**2 + res.rms_by_signal(sims, self.runs) ** 2)
        self.rescaled()

    def rescaled(self) -> None:
        """Recompute the cached residual after the residual scales changed (no simulation)."""
        self._cache = {k: self._residuals([s])[0] for k, s in self._raw.items()}

    def __call__(self, params):
        self.nfev += 1
        r = self.residual_at(self._vec(params))
        if r is None:
            # keep the optimiser away from parameter regions where the model fails
            self.n_fail += 1
            self.costs.append(None)
            n = self._n_ref or 1
            return np.full(n, 1e3)
        self._n_ref = r.size
        cost = float(r @ r)
        self.costs.append(cost)
        if cost < self.best_cost:
            self.best_cost, self.best_v = cost, self._vec(params)
        if self.log is not None:
            self.log(f"{self.label} evaluation {self.nfev}: cost {cost:.6g}")
        if self.advance is not None:
            self.advance()
        return r

    def jacobian_at(
        self, v: np.ndarray, steps: np.ndarray | None = None, columns=None
    ) -> np.ndarray:
        """Forward differences (backward at an upper bound), all columns in parallel.

        ``columns`` (indices) limits the simulations to those columns; the others are
        returned as zeros.
        """
        steps = self.steps if steps is None else steps
        v = np.asarray(v, dtype=float)
        wanted = range(v.size) if columns is None else sorted(set(columns))
        pts, hs, idx = [], [], []
        for i in wanted:
            if i in self.gain_signal or i in self.offset_signal:
                continue
            h = steps[i]
            if v[i] + h > self.upper[i]:
                h = -h
            w = v.copy()
            w[i] += h
            pts.append(w)
            hs.append(h)
            idx.append(i)
        base = self.residual_at(v)
        res = self.uncached_residuals(pts)
        if base is None or any(r is None for r in res):
            raise ModelError(f"model failed while differentiating: {self.last_error}")
        out = np.zeros((base.size, v.size))
        for i, r, h in zip(idx, res, hs, strict=True):
            out[:, i] = (r - base) / h
        raw = self._raw.get(v.tobytes())
        for i in wanted:
            if i in self.gain_signal:
                sig = self.gain_signal[i]
                out[:, i] = self.resid.gain_column(raw, self.runs, sig, v[i], self._offset(v, sig))
            elif i in self.offset_signal:
                out[:, i] = self.resid.offset_column(raw, self.runs, self.offset_signal[i])
        return out

    def _offset(self, v: np.ndarray, signal: str) -> float:
        """The zero offset of ``signal``'s sensor at ``v`` [Pa]: free, or held."""
        name = next(o for o, sig in SENSOR_OFFSETS.items() if sig == signal)
        if name in self.names:
            return float(v[self.names.index(name)])
        return float(self._held.get(name, 0.0))

    def jac(self, params):
        """lmfit ``Dfun``: Jacobian of the residuals [n_resid x n_free].

        With ``refresh_every`` > 1, full forward differences are taken every that many
        calls and in between the Jacobian is updated by Broyden's rank-one formula
        from the step just taken (one model evaluation instead of n_free); the
        Jacobian used for the uncertainty is always a fresh full one.
        """
        v = self._vec(params)
        self.n_jac += 1
        try:
            r = self.residual_at(v)
            if (
                self.refresh_every > 1
                and self._j_last is not None
                and r is not None
                and self._since_full < self.refresh_every - 1
            ):
                dx = v - self._x_last
                if np.any(dx):
                    dr = r - self._r_last
                    j = self._j_last
                    j = j + np.outer(dr - j @ dx, dx) / float(dx @ dx)
                    self._since_full += 1
                    self.n_broyden += 1
                    self._j_last, self._x_last, self._r_last = j, v, r
                    return j
            j = self.jacobian_at(v)
            self._since_full = 0
            self._j_last, self._x_last, self._r_last = j, v, r
            return j
        except ModelError:
            n = self._n_ref or 1
            return np.zeros((n, len(self.names)))


def minimize(
    objective: Objective, cfg: FitConfig, start: np.ndarray, max_nfev: int, restart: bool = False
):
    """lmfit ``least_squares`` (trf, bounds, ``x_scale='jac'``) of ``objective`` from ``start``.

    Tolerances from ``cfg.local`` (``ftol``, ``xtol``, ``gtol``); at most ``max_nfev``
    evaluations. Returns lmfit's result with the best point evaluated as its values.

    With ``restart``, a minimisation that stops by a tolerance while at least
    ``cfg.local.restart_min_nfev`` evaluations of the budget are left starts again from
    its optimum with a fresh forward-difference Jacobian, as long as that lowers the cost
    by more than ``ftol``: with Broyden updates (``fd.refresh_every`` > 1) a poor
    Jacobian can shrink the trust region until ``xtol`` stops it far from the optimum
    (2026-12-24: a 36-run fit stopped so after 27 of 40 evaluations, at 9.6 times the
    cost of the fit from another start). ``out.restarts`` lists the restarts'
    ``{"nfev", "cost_before", "cost_after"}``; ``out.nfev`` counts every evaluation. A
    restart that runs out of evaluations within ``ftol`` of the point where the
    tolerances were met leaves that point the result (converged): its change is below
    the tolerances.
    """
    out = _least_squares(objective, cfg, start, max_nfev)
    out.restarts = []
    used = int(out.nfev)
    min_left = int(cfg.local.restart_min_nfev) if restart else 0
    while min_left > 0 and out.success and max_nfev - used >= min_left:
        v = np.array([out.params[n].value for n in objective.names])
        r = objective.residual_at(v)
        if r is None:
            break
        before, left = float(r @ r), max_nfev - used
        objective._j_last = None  # the next Jacobian is a full forward-difference one
        nxt = _least_squares(objective, cfg, v, left)
        used += int(nxt.nfev)
        w = np.array([nxt.params[n].value for n in objective.names])
        r = objective.residual_at(w)
        after = float(r @ r) if r is not None else np.inf
        nxt.restarts = [*out.restarts, {"nfev": int(nxt.nfev), "cost_before": before,
                                        "cost_after": after}]
        if objective.log is not None:
            objective.log(
                f"{objective.label}: stopped by {out.message!r} with {left} evaluations left; "
                f"restarted with fresh differences: cost {before:.6g} -> {after:.6g}"
            )
        if not after < before or (
            not nxt.success and not after < before * (1.0 - float(cfg.local.ftol))
        ):
            # no better, or stopped by the budget within ftol of the converged point: the
            # tolerances were met there, and the restart's change is below them
            out.restarts = nxt.restarts
            break
        out = nxt

        if not after < before * (1.0 - float(cfg.local.ftol)):
            break
    out.nfev = used
    return out


def _least_squares(objective: Objective, cfg: FitConfig, start: np.ndarray, max_nfev: int):
    """One lmfit ``least_squares`` run of :func:`minimize` (the best point evaluated)."""
    params = lmfit.Parameters()
    for p, v in zip(cfg.free, start, strict=True):
        params.add(p.name, value=float(np.clip(v, p.min, p.max)), min=p.min, max=p.max)
    mini = lmfit.Minimizer(objective, params)
    loc = cfg.local
    objective.best_cost, objective.best_v = np.inf, None
    # lmfit's own covariance and correlations of the result (not used: the stage runner
    # computes the uncertainty) divide by zero where the trust region's Jacobian is singular
    with np.errstate(invalid="ignore", divide="ignore"):
        out = mini.least_squares(
            jac=objective.jac,
            max_nfev=int(max_nfev),
            ftol=float(loc.ftol),
            xtol=float(loc.xtol),
            gtol=float(loc.gtol),
            x_scale="jac",
        )
    # lmfit stops at max_nfev inside the objective and reports the point it was then
    # evaluating, often a trial step the trust region was about to reject: take the
    # best point evaluated instead (at convergence that is the accepted one anyway)
    v = np.array([out.params[n].value for n in objective.names])
    r = objective.residual_at(v)
    if objective.best_v is not None and (r is None or objective.best_cost < float(r @ r)):
        for n, b in zip(objective.names, objective.best_v, strict=True):
            out.params[n].value = float(b)
    return out


def fd_steps(cfg: FitConfig, v: np.ndarray) -> np.ndarray:
    """Forward-difference steps: ``rel_step`` times |value|, at least times 1 % of the span.

    The floor keeps parameters that start at or cross zero (a sensor gain error, a
    pressure offset) from getting a step of round-off size.
    """
    rel = float(cfg.fd.rel_step)
    floor = float(cfg.fd.abs_floor)
    spans = np.array([p.max - p.min for p in cfg.free])
    h = rel * np.maximum(np.maximum(np.abs(v), floor), 0.01 * spans)
    return np.where(h > 0, h, rel * spans)


def check_jacobian(objective: Objective, v: np.ndarray, factor: float, tol: float) -> dict:
    """Compare forward-difference Jacobians at steps h and factor*h, column by column.

    A column whose relative difference exceeds ``tol`` is noise (solver noise larger
    than the parameter's effect) or strongly nonlinear; its step is raised by
    ``factor`` and the check repeated once. Returns the report (also stored in
    params.json).
    """
    h = objective.steps.copy()
    j1 = objective.jacobian_at(v, h)
    j2 = objective.jacobian_at(v, h * factor)
    report = {"steps": h.tolist(), "factor": factor, "tol": tol}

    def rel_diff(a, b):
        na = np.linalg.norm(a, axis=0)
        nb = np.linalg.norm(b, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.linalg.norm(a - b, axis=0) / np.maximum(np.maximum(na, nb), 1e-300)

    d = rel_diff(j1, j2)
    report["rel_diff"] = dict(zip(objective.names, map(float, d), strict=True))
    report["zero_columns"] = [
        n for n, c in zip(objective.names, np.linalg.norm(j1, axis=0), strict=True) if c == 0
    ]
    bad = d > tol
    if np.any(bad):
        h2 = np.where(bad, h * factor, h)
        # the other columns of j3 are j2's (the same point and step): not simulated again
        j3 = j2.copy()
        cols = np.flatnonzero(bad)
        j3[:, cols] = objective.jacobian_at(v, h2 * factor, columns=cols)[:, cols]
        d2 = rel_diff(j2, j3)
        report["raised"] = [n for n, b in zip(objective.names, bad, strict=True) if b]
        report["rel_diff_after"] = dict(zip(objective.names, map(float, d2), strict=True))
        objective.steps = h2
        bad = bad & (d2 > tol)
    report["noisy"] = [n for n, b in zip(objective.names, bad, strict=True) if b]
    report["ok"] = not np.any(bad) and not report["zero_columns"]
    report["steps_used"] = objective.steps.tolist()
    return report


def seeded_objective(evaluator, v, sims, cfg: FitConfig, steps, lower, upper) -> Objective:
    """The objective over all of ``evaluator``'s runs, with ``sims`` (those runs simulated at
    ``v``) as its cached point and, with ``discrepancy: rms``, each signal's scale
    raised to sqrt(accuracy^2 + rms^2) of the residual at ``v``."""
    res = Residuals(
        evaluator.items,
        [s.name for s in cfg.signals],
        [s.sigma for s in cfg.signals],
        [s.weight for s in cfg.signals],
    )
    objective = Objective(
        evaluator, res, range(len(evaluator.items)), cfg.names, steps, lower, upper
    )
    objective.seed(v, sims)
    if cfg.discrepancy == "rms":
        objective.scale_to_discrepancy(sims)
    objective.refresh_every = int(cfg.fd.refresh_every)
    return objective
