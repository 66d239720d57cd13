"""The joint fit of shared rig parameters to a campaign (lmfit ``Minimizer``).

Stages:

1. global: seeded Sobol starts inside the bounds (log-spaced where configured) plus
   the start set itself, screened on a spread subset of runs at coarse decimation;
   short local least-squares fits from the best few; the best of those wins, so one
   bad start does not decide the result;
2. discrepancy: each signal's residual scale becomes sqrt(accuracy^2 + rms^2) at the
   global optimum (optional);
3. Jacobian check: forward differences at two step sizes must agree (otherwise the
   step is raised, then the check is reported as failed);
4. local: lmfit ``least_squares`` (trust-region reflective, bounds) on every fit run,
   with a Jacobian of explicit forward differences, evaluated in parallel;
5. uncertainty and identifiability (``pipeline.calibrate.uncertainty``);
6. supply (``pipeline.calibrate.supply``): with the measured p_s as the replay's
   boundary in stages 1-5 (``fit.supply: measured``), the regulator model is fitted
   afterwards on p_s, the rig parameters held.
"""

from __future__ import annotations

import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field

import lmfit
import numpy as np
from scipy.stats import qmc

from pipeline.calibrate import adapter, uncertainty
from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.problem import (
    Evaluator,
    EvaluatorPool,
    Residuals,
    RunFitData,
    RunSubset,
    prepare_run,
)
from pipeline.errors import FitError, ModelError, ParameterError
from pipeline.progress import progress_bar

#: sensor-gain parameters and the run-table signal each one scales (pipeline.model)
SENSOR_GAINS = {"g_pa": "p_a", "g_pb": "p_b", "g_pt": "p_t"}


@dataclass
class FitResult:
    """Outcome of ``fit_campaign``; ``success`` False never reaches a params file as success."""

    names: list[str]
    values: np.ndarray
    start: np.ndarray
    params: object  # fitted ParameterSet
    base: object  # start ParameterSet
    unc: uncertainty.Uncertainty | None
    flags: list[dict]
    stats: dict
    runs_fit: list[str]
    runs_holdout: list[str]
    scales: dict[str, float]
    jacobian_check: dict
    multistart: list[dict]
    at_bound: list[bool]
    timings: dict = field(default_factory=dict)
    success: bool = True
    message: str = ""
    failed_runs: list[dict] = field(default_factory=list)
    supply: object = None  # supply.SupplyFit of the second stage, or None

    @property
    def writable(self) -> bool:
        """Converged, or stopped at the evaluation limit with that explicitly allowed."""
        return self.success or self.stats.get("status") == "stopped-at-nfev-limit"


def _sobol_starts(cfg: FitConfig, n: int, seed: int) -> np.ndarray:
    if n <= 0:
        return np.empty((0, len(cfg.free)))
    d = len(cfg.free)
    sampler = qmc.Sobol(d, scramble=True, seed=seed)
    u = sampler.random(1 << max(0, int(np.ceil(np.log2(n)))))[:n]
    out = np.empty_like(u)
    for i, p in enumerate(cfg.free):
        if p.log and p.min > 0:
            out[:, i] = np.exp(np.log(p.min) + u[:, i] * (np.log(p.max) - np.log(p.min)))
        else:
            out[:, i] = p.min + u[:, i] * (p.max - p.min)
    return out


def _spread_subset(items: list[RunFitData], k: int) -> list[int]:
    """``k`` runs spread over the operating points (sorted by ps, pb, vt, every n-th)."""
    if k <= 0 or k >= len(items):
        return list(range(len(items)))
    order = sorted(
        range(len(items)),
        key=lambda i: (
            float(items[i].meta.supply_pressure_bar),
            float(items[i].meta.critical_pressure_bar),
            float(items[i].meta.tank_volume_l),
        ),
    )
    picks = np.linspace(0, len(order) - 1, k).round().astype(int)
    return sorted({order[i] for i in picks})


class _Objective:
    """Residual and forward-difference Jacobian for lmfit, over a set of runs."""

    def __init__(self, evaluator: Evaluator, resid: Residuals, runs, names, steps, lower, upper):
        self.ev = evaluator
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
        self.best_v = None

    def _vec(self, params) -> np.ndarray:
        return np.array([params[n].value for n in self.names], dtype=float)

    def _eval_many(self, vectors) -> list[np.ndarray | None]:
        return self._residuals(self.ev.simulate(vectors, self.runs))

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
            self.seed(v, self.ev.simulate([v], self.runs)[0])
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

    def rescaled(self) -> None:
        """Recompute the cached residual after the residual scales changed (no simulation)."""
        self._cache = {k: self._residuals([s])[0] for k, s in self._raw.items()}

    def __call__(self, params):
        self.nfev += 1
        r = self.residual_at(self._vec(params))
        if r is None:
            # keep the optimiser away from parameter regions where the model fails
            self.n_fail += 1
            n = self._n_ref or 1
            return np.full(n, 1e3)
        self._n_ref = r.size
        cost = float(r @ r)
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
            if i in self.gain_signal:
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
        res = self._eval_many(pts)
        if base is None or any(r is None for r in res):
            raise ModelError(f"model failed while differentiating: {self.last_error}")
        out = np.zeros((base.size, v.size))
        for i, r, h in zip(idx, res, hs, strict=True):
            out[:, i] = (r - base) / h
        raw = self._raw.get(v.tobytes())
        for i in wanted:
            if i in self.gain_signal:
                out[:, i] = self.resid.gain_column(raw, self.runs, self.gain_signal[i], v[i])
        return out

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


def _minimize(obj: _Objective, cfg: FitConfig, start: np.ndarray, max_nfev: int):
    params = lmfit.Parameters()
    for p, v in zip(cfg.free, start, strict=True):
        params.add(p.name, value=float(np.clip(v, p.min, p.max)), min=p.min, max=p.max)
    mini = lmfit.Minimizer(obj, params)
    loc = cfg.local
    obj.best_cost, obj.best_v = np.inf, None
    out = mini.least_squares(
        jac=obj.jac,
        max_nfev=int(max_nfev),
        ftol=float(loc.get("ftol", 1e-8)),
        xtol=float(loc.get("xtol", 1e-8)),
        gtol=float(loc.get("gtol", 1e-8)),
        x_scale="jac",
    )
    # lmfit stops at max_nfev inside the objective and reports the point it was then
    # evaluating, often a trial step the trust region was about to reject: take the
    # best point evaluated instead (at convergence that is the accepted one anyway)
    v = np.array([out.params[n].value for n in obj.names])
    r = obj.residual_at(v)
    if obj.best_v is not None and (r is None or obj.best_cost < float(r @ r)):
        for n, b in zip(obj.names, obj.best_v, strict=True):
            out.params[n].value = float(b)
    return out


def _steps(cfg: FitConfig, v: np.ndarray) -> np.ndarray:
    """Forward-difference steps: ``rel_step`` times |value|, at least times 1 % of the span.

    The floor keeps parameters that start at or cross zero (a sensor gain error, a
    pressure offset) from getting a step of round-off size.
    """
    rel = float(cfg.fd.get("rel_step", 1e-3))
    floor = float(cfg.fd.get("abs_floor", 1e-12))
    spans = np.array([p.max - p.min for p in cfg.free])
    h = rel * np.maximum(np.maximum(np.abs(v), floor), 0.01 * spans)
    return np.where(h > 0, h, rel * spans)


def check_jacobian(obj: _Objective, v: np.ndarray, factor: float, tol: float) -> dict:
    """Compare forward-difference Jacobians at steps h and factor*h, column by column.

    A column whose relative difference exceeds ``tol`` is noise (solver noise larger
    than the parameter's effect) or strongly nonlinear; its step is raised by
    ``factor`` and the check repeated once. Returns the report (also stored in
    params.json).
    """
    h = obj.steps.copy()
    j1 = obj.jacobian_at(v, h)
    j2 = obj.jacobian_at(v, h * factor)
    report = {"steps": h.tolist(), "factor": factor, "tol": tol}

    def rel_diff(a, b):
        na = np.linalg.norm(a, axis=0)
        nb = np.linalg.norm(b, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.linalg.norm(a - b, axis=0) / np.maximum(np.maximum(na, nb), 1e-300)

    d = rel_diff(j1, j2)
    report["rel_diff"] = dict(zip(obj.names, map(float, d), strict=True))
    report["zero_columns"] = [
        n for n, c in zip(obj.names, np.linalg.norm(j1, axis=0), strict=True) if c == 0
    ]
    bad = d > tol
    if np.any(bad):
        h2 = np.where(bad, h * factor, h)
        # the other columns of j3 are j2's (the same point and step): not simulated again
        j3 = j2.copy()
        cols = np.flatnonzero(bad)
        j3[:, cols] = obj.jacobian_at(v, h2 * factor, columns=cols)[:, cols]
        d2 = rel_diff(j2, j3)
        report["raised"] = [n for n, b in zip(obj.names, bad, strict=True) if b]
        report["rel_diff_after"] = dict(zip(obj.names, map(float, d2), strict=True))
        obj.steps = h2
        bad = bad & (d2 > tol)
    report["noisy"] = [n for n, b in zip(obj.names, bad, strict=True) if b]
    report["ok"] = not np.any(bad) and not report["zero_columns"]
    report["steps_used"] = obj.steps.tolist()
    return report


def _seeded_objective(ev, v, sims, cfg: FitConfig, steps, lower, upper) -> _Objective:
    """The objective over all of ``ev``'s runs, with ``sims`` (those runs simulated at
    ``v``) as its cached point and, with ``discrepancy: rms``, each signal's scale
    raised to sqrt(accuracy^2 + rms^2) of the residual at ``v``."""
    res = Residuals(
        ev.items,
        [s.name for s in cfg.signals],
        [s.sigma for s in cfg.signals],
        [s.weight for s in cfg.signals],
    )
    obj = _Objective(ev, res, range(len(ev.items)), cfg.names, steps, lower, upper)
    obj.seed(v, sims)
    if cfg.discrepancy == "rms":
        res.scale = np.sqrt(res.sigma**2 + res.rms_by_signal(sims) ** 2)
        obj.rescaled()
    obj.refresh_every = int(cfg.fd.get("refresh_every", 1))
    return obj


def make_evaluator(items, base, names, solver, workers):
    """The run simulator of the fit: a local process pool, or the Dask cluster when a
    scheduler is configured (``EER_SCHEDULER``, set by ``eer run --scheduler``)."""
    from pipeline.parallel import scheduler_address

    if scheduler_address():
        from pipeline.dask_evaluator import DaskEvaluator

        return DaskEvaluator(items, base, names, solver, workers)
    return Evaluator(items, base, names, solver, workers)


@contextmanager
def open_evaluators(sets: dict, base, names, solver, workers):
    """Evaluators of several named sets of runs that share one set of workers.

    Locally that is one :class:`EvaluatorPool` (worker processes start once per fit,
    not once per stage); with a Dask scheduler, one ``DaskEvaluator`` per set on the
    cluster. Yields a dict: set name -> evaluator.
    """
    from pipeline.parallel import scheduler_address

    if scheduler_address():
        evs = {k: make_evaluator(v, base, names, solver, workers) for k, v in sets.items()}
        try:
            yield evs
        finally:
            for ev in evs.values():
                ev.close()
        return
    with EvaluatorPool(sets, base, names, solver, workers) as pool:
        yield {k: pool.evaluator(k) for k in sets}


def fit_campaign(
    runs,
    cfg: FitConfig,
    holdout: list[str] | None = None,
    quiet: bool = True,
    log=None,
) -> FitResult:
    """Fit the free parameters of ``cfg`` jointly to ``runs`` (``Run`` objects).

    Parameters
    ----------
    runs : list of Run
        The campaign (ingested runs).
    cfg : FitConfig
        Fit configuration.
    holdout : list of str or None
        Run ids kept out of the fit (recorded in the result).
    quiet : bool
        No progress output.
    log : callable or None
        ``log(str)`` for progress messages.

    Raises
    ------
    FitError
        No run to fit, the model fails at the start, or the fit does not converge.
    ParameterError
        A free parameter is not a parameter of the model.
    """
    with ExitStack() as stack:  # the worker processes, closed however the fit ends
        return _fit_campaign(runs, cfg, holdout, quiet, log, stack)


def _fit_campaign(runs, cfg: FitConfig, holdout, quiet, log, stack: ExitStack) -> FitResult:
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if log is not None:
            log(f"[{time.perf_counter() - t0:6.1f} s] {msg}")

    holdout = list(holdout or [])
    fit_runs = [r for r in runs if r.meta.run_id not in holdout]
    if not fit_runs:
        raise FitError("no run left to fit (all held out or none given)")
    base = adapter.load_parameter_set(cfg.start_set)
    known = adapter.parameter_names(base)
    unknown = [n for n in cfg.names if n not in known]
    if unknown:
        raise ParameterError(
            f"fit.free: {', '.join(unknown)} not parameters of the model "
            f"(valid: {', '.join(known)})"
        )
    base_vals = adapter.parameter_values(base)
    start = np.array(
        [p.value if p.value is not None else base_vals[p.name] for p in cfg.free], dtype=float
    )
    lower = np.array([p.min for p in cfg.free])
    upper = np.array([p.max for p in cfg.free])
    start = np.clip(start, lower, upper)
    sig_names = [s.name for s in cfg.signals]
    ms = cfg.multistart
    timings = {}

    # ---- data, once --------------------------------------------------------------------
    measured_supply = cfg.supply == "measured"
    items = [
        prepare_run(r, tuple(sig_names), cfg.decimate, supply=measured_supply) for r in fit_runs
    ]
    screen_items = [
        prepare_run(
            fit_runs[i],
            tuple(sig_names),
            int(ms.get("screen_decimate", cfg.decimate)),
            int(ms.get("screen_cycles", 0)) or None,
            supply=measured_supply,
        )
        for i in _spread_subset(items, int(ms.get("screen_runs", 8)))
    ]
    timings["prepare_s"] = time.perf_counter() - t0
    solver = dict(cfg.solver)
    multistart_log: list[dict] = []
    # one set of workers for every stage (the supply stage has its own runs and set)
    evs = stack.enter_context(
        open_evaluators(
            {"fit": items, "screen": screen_items}, base, cfg.names, solver, cfg.workers
        )
    )

    # ---- global stage ------------------------------------------------------------------
    # A run the model cannot simulate is left out (and recorded), so that one bad run
    # never stops the fit of the others: a screen run that fails at the start values
    # leaves the screen; every run is simulated at the global stage's optimum, and one
    # that fails there leaves the fit.
    t1 = time.perf_counter()
    ev = evs["screen"]
    sims0 = ev.simulate([start])[0]
    ok_s = [j for j, sm in enumerate(sims0) if not isinstance(sm, str)]
    if not ok_s:
        raise FitError(
            f"no fit run can be simulated at the start values: {screen_items[0].run_id}: {sims0[0]}"
        )
    if len(ok_s) < len(screen_items):
        say(
            "global: screen runs the model cannot simulate at the start values: "
            + "; ".join(sm for sm in sims0 if isinstance(sm, str))
        )
        ev = RunSubset(ev, ok_s)
        sims0 = [sims0[j] for j in ok_s]
    # signals scaled by the discrepancy at the start, so the screen is not decided by x
    obj_s = _seeded_objective(ev, start, sims0, cfg, _steps(cfg, start), lower, upper)
    n_starts = int(ms.get("n_starts", 0))
    cands = np.vstack([start[None, :], _sobol_starts(cfg, n_starts, int(ms.get("seed", 0)))])
    costs = []
    for v, r in zip(
        cands, [obj_s.residual_at(start), *obj_s._eval_many(list(cands[1:]))], strict=True
    ):
        c = float(r @ r) if r is not None else np.inf
        costs.append(c)
        multistart_log.append({"start": v.tolist(), "screen_cost": c})
    say(f"global: screened {len(cands)} starts on {len(ev.items)} runs")
    # n_local = 0: no local fits on the screen runs, the best screened start goes on
    best = np.argsort(costs)[: int(ms.get("n_local", 1))]
    local_best, local_cost = cands[int(np.argmin(costs))], np.inf
    for i in best:
        if not np.isfinite(costs[i]):
            continue
        obj_s.steps = _steps(cfg, cands[i])
        out = _minimize(obj_s, cfg, cands[i], int(ms.get("local_max_nfev", 10)))
        v = np.array([out.params[n].value for n in cfg.names])
        r = obj_s.residual_at(v)
        c = float(r @ r) if r is not None else np.inf
        multistart_log[i].update(local_value=v.tolist(), local_cost=c)
        say(f"global: local fit from start {i}: cost {costs[i]:.4g} -> {c:.4g}")
        if c < local_cost:
            local_best, local_cost = v, c
    # the Jacobian check runs on the screen runs (cheap, same model and solver);
    # the steps it settles on carry over to the final fit
    jcheck = {"ok": None, "runs": [it.run_id for it in ev.items]}
    obj_s.steps = _steps(cfg, local_best)
    if cfg.fd.get("check", True):
        jcheck.update(
            check_jacobian(
                obj_s,
                local_best,
                float(cfg.fd.get("check_factor", 4.0)),
                float(cfg.fd.get("check_tol", 0.2)),
            )
        )
        worst = max(jcheck["rel_diff"].items(), key=lambda kv: kv[1])
        say(
            f"jacobian check: {'ok' if jcheck['ok'] else 'NOT ok'}; worst column "
            f"{worst[0]} rel. diff {worst[1]:.3g}; noisy {jcheck['noisy']}"
        )
    steps = obj_s.steps.copy()
    timings["global_s"] = time.perf_counter() - t1

    # ---- final local fit on every fit run ----------------------------------------------
    t2 = time.perf_counter()
    ev = evs["fit"]
    sims = ev.simulate([local_best])[0]
    failed_runs = [
        {"run_id": it.run_id, "reason": f"fails to simulate at the global-stage optimum: {sm}"}
        for it, sm in zip(items, sims, strict=True)
        if isinstance(sm, str)
    ]
    if failed_runs:
        ok = [i for i, sm in enumerate(sims) if not isinstance(sm, str)]
        say(
            f"left out {len(failed_runs)} run(s) the model cannot simulate: "
            + ", ".join(f["run_id"] for f in failed_runs)
        )
        if not ok:
            raise FitError("no fit run can be simulated: " + failed_runs[0]["reason"])
        fit_runs = [fit_runs[i] for i in ok]
        items = [items[i] for i in ok]
        sims = [sims[i] for i in ok]
        ev = RunSubset(ev, ok)
    obj = _seeded_objective(ev, local_best, sims, cfg, steps, lower, upper)
    res = obj.resid
    obj.log = say
    local_start = local_best
    n_sub = int(cfg.local.get("subset_runs", 0) or 0)
    subset_log = None
    if 0 < n_sub < len(items):
        # phase 1 on a spread subset of the runs (a third of the simulations per
        # Jacobian), then the signal scales at its optimum, then all runs from there
        sub_runs = _spread_subset(items, n_sub)
        obj_sub = _Objective(ev, res, sub_runs, cfg.names, steps, lower, upper)
        obj_sub.refresh_every, obj_sub.log, obj_sub.label = obj.refresh_every, say, "subset"
        sub_nfev = int(cfg.local.get("subset_max_nfev", 40))
        with progress_bar("eer fit: local, run subset", sub_nfev, quiet) as advance:
            obj_sub.advance = advance
            out_sub = _minimize(obj_sub, cfg, local_best, sub_nfev)
        local_start = np.array([out_sub.params[n].value for n in cfg.names])
        if cfg.discrepancy == "rms":
            sims = obj.sims_at(local_start)
            if any(isinstance(s, str) for s in sims):
                raise FitError(f"model fails at the run-subset optimum: {sims}")
            res.scale = np.sqrt(res.sigma**2 + res.rms_by_signal(sims) ** 2)
            obj.rescaled()
        subset_log = {
            "runs": [items[i].run_id for i in sub_runs],
            "nfev": int(out_sub.nfev),
            "success": bool(out_sub.success),
            "message": str(out_sub.message),
            "value": local_start.tolist(),
            "time_s": time.perf_counter() - t2,
        }
        obj.n_fail += obj_sub.n_fail
        obj.n_jac += obj_sub.n_jac
        obj.n_broyden += obj_sub.n_broyden
        say(f"local: run subset converged in {out_sub.nfev} evaluations; all runs next")
    max_nfev = int(cfg.local.get("max_nfev", 50))
    with progress_bar("eer fit: local least-squares", max_nfev, quiet) as advance:
        obj.advance = advance
        out = _minimize(obj, cfg, local_start, max_nfev)
    obj.advance = None
    values = np.array([out.params[n].value for n in cfg.names])
    r = obj.residual_at(values)
    if r is None:
        raise FitError(f"model fails at the fitted values: {obj.last_error}")
    jac = obj.jacobian_at(values)
    series, snames, run_of = res.layout()
    timings["local_s"] = time.perf_counter() - t2
    unc = uncertainty.estimate(
        jac,
        r,
        series,
        snames,
        run_of,
        n_bootstrap=int(cfg.uncertainty.get("bootstrap", 0)),
        seed=int(cfg.uncertainty.get("seed", 0)),
        max_lag=cfg.uncertainty.get("max_lag"),
    )
    rms_fit = res.rms_by_signal(obj.sims_at(values))
    n_sim = ev.n_sim
    at_bound, flags = uncertainty.flags_of_fit(cfg.names, values, lower, upper, unc, cfg.flags)
    n = r.size
    p = len(values)
    chisqr = float(r @ r)
    stats = {
        "chisqr": chisqr,
        "redchi": chisqr / max(n - p, 1),
        "aic": float(n * np.log(chisqr / n) + 2 * p),
        "bic": float(n * np.log(chisqr / n) + np.log(n) * p),
        "ndata": int(n),
        "n_effective": float(unc.n_effective),
        "nvarys": int(p),
        "nfev": int(out.nfev),
        "n_simulations": int(n_sim),
        "n_model_failures": int(obj.n_fail),
        "n_jacobians": int(obj.n_jac),
        "n_jacobians_broyden": int(obj.n_broyden),
        "success": bool(out.success),
        "message": str(out.message),
        "method": "lmfit.Minimizer.least_squares (trf, forward differences)",
        "decimate": cfg.decimate,
        "residual_rms": dict(zip(sig_names, map(float, rms_fit), strict=True)),
        "local_subset": subset_log,
    }
    timings["total_s"] = time.perf_counter() - t0
    fitted = adapter.with_values(base, dict(zip(cfg.names, map(float, values), strict=True)))
    finite = bool(np.all(np.isfinite(values)) and np.isfinite(chisqr))
    success = bool(out.success) and finite
    message = str(out.message)
    status = "success" if success else "failed"
    if not success and finite and "function evaluations" in message:
        # stopped by the evaluation budget: usable only if the config says so, and marked
        if bool(cfg.local.get("accept_nfev_limit", False)):
            status = "stopped-at-nfev-limit"
        else:
            raise FitError(
                f"fit did not converge within local.max_nfev = {out.nfev} evaluations: {message}"
            )
    elif not success:
        raise FitError(f"fit did not converge: {message} (nfev {out.nfev})")
    stats["status"] = status
    stack.close()  # the fit's workers; the supply stage starts its own
    supply_fit = None
    if cfg.supply_stage is not None:
        from pipeline.calibrate.supply import fit_supply

        t3 = time.perf_counter()
        supply_fit = fit_supply(fit_runs, fitted, cfg.supply_stage, say)
        fitted = adapter.with_values(
            fitted,
            {
                **supply_fit.fixed,
                **dict(zip(supply_fit.names, map(float, supply_fit.values), strict=True)),
            },
        )
        stats["supply_stage"] = supply_fit.record
        flags = flags + supply_fit.flags
        timings["supply_s"] = time.perf_counter() - t3
        timings["total_s"] = time.perf_counter() - t0
    return FitResult(
        names=cfg.names,
        values=values,
        start=start,
        params=fitted,
        base=base,
        unc=unc,
        flags=flags,
        stats=stats,
        runs_fit=[it.run_id for it in items],
        runs_holdout=holdout,
        scales=dict(zip(sig_names, map(float, res.scale), strict=True)),
        jacobian_check=jcheck,
        multistart=multistart_log,
        at_bound=at_bound,
        timings=timings,
        success=success,
        message=message,
        failed_runs=failed_runs,
        supply=supply_fit,
    )
