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
from contextlib import ExitStack
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from pipeline.calibrate import adapter, boundary_noise, trust, uncertainty
from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.evaluators import open_evaluators
from pipeline.calibrate.objective import (
    Objective,
    check_jacobian,
    fd_steps,
    minimize,
    seeded_objective,
)
from pipeline.calibrate.params_file import STATUS_NFEV
from pipeline.calibrate.problem import (
    RunSubset,
    prepare_run,
    spread_subset,
)
from pipeline.errors import FitError, ParameterError
from pipeline.progress import progress_bar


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
    trust: trust.Trust | None = None  # intervals, identifiability, subset consistency

    @property
    def writable(self) -> bool:
        """Converged, or stopped at the evaluation limit with that explicitly allowed."""
        return self.success or self.stats.get("status") == STATUS_NFEV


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


def _global_stage(ev, start, cfg: FitConfig, lower, upper, say):
    """Stages 1-3 on the screen runs of ``ev``: multi-start, short local fits, Jacobian check.

    A screen run that fails at the start values leaves the screen (FitError when none
    is left). Returns ``(winner, multistart_log, jacobian_check, steps)``: the best end
    point of the local fits, the record of every start, the check's report and the
    forward-difference steps it settled on (they carry over to the local stage).
    """
    ms = cfg.multistart
    ev, _kept, sims0, _failed = _simulatable(ev, start, "start values", "global: screen runs", say)
    # signals scaled by the discrepancy at the start, so the screen is not decided by x
    obj = seeded_objective(ev, start, sims0, cfg, fd_steps(cfg, start), lower, upper)
    cands = np.vstack([start[None, :], _sobol_starts(cfg, ms.n_starts, ms.seed)])
    log: list[dict] = []
    costs = []
    for v, r in zip(
        cands, [obj.residual_at(start), *obj.uncached_residuals(list(cands[1:]))], strict=True
    ):
        c = float(r @ r) if r is not None else np.inf
        costs.append(c)
        log.append({"start": v.tolist(), "screen_cost": c})
    say(f"global: screened {len(cands)} starts on {len(ev.items)} runs")
    # n_local = 0: no local fits on the screen runs, the best screened start goes on
    best = np.argsort(costs)[: ms.n_local]
    winner, winner_cost = cands[int(np.argmin(costs))], np.inf
    for i in best:
        if not np.isfinite(costs[i]):
            continue
        obj.steps = fd_steps(cfg, cands[i])
        out = minimize(obj, cfg, cands[i], ms.local_max_nfev)
        v = np.array([out.params[n].value for n in cfg.names])
        r = obj.residual_at(v)
        c = float(r @ r) if r is not None else np.inf
        log[i].update(local_value=v.tolist(), local_cost=c)
        say(f"global: local fit from start {i}: cost {costs[i]:.4g} -> {c:.4g}")
        if c < winner_cost:
            winner, winner_cost = v, c
    # the Jacobian check runs on the screen runs (cheap, same model and solver)
    jcheck = {"ok": None, "runs": [it.run_id for it in ev.items]}
    obj.steps = fd_steps(cfg, winner)
    if cfg.fd.check:
        jcheck.update(check_jacobian(obj, winner, cfg.fd.check_factor, cfg.fd.check_tol))
        worst = max(jcheck["rel_diff"].items(), key=lambda kv: kv[1])
        say(
            f"jacobian check: {'ok' if jcheck['ok'] else 'NOT ok'}; worst column "
            f"{worst[0]} rel. diff {worst[1]:.3g}; noisy {jcheck['noisy']}"
        )
    return winner, log, jcheck, obj.steps.copy()


def _simulatable(ev, v, where: str, label: str, say):
    """Every run of ``ev`` simulated at ``v`` (``where`` names the point); the ones that
    fail are left out, and ``say`` names them after ``label``.

    Returns ``(evaluator, kept, sims, failed_runs)``: the evaluator of the kept runs,
    their indices in ``ev``, their simulations and one record per run left out.
    FitError when no run is left.
    """
    sims = ev.simulate([v])[0]
    errors = [sm for sm in sims if isinstance(sm, str)]
    kept = [i for i, sm in enumerate(sims) if not isinstance(sm, str)]
    if not errors:
        return ev, kept, sims, []
    if not kept:
        raise FitError(f"no fit run can be simulated at the {where}: {errors[0]}")
    say(f"{label} the model cannot simulate at the {where}: " + "; ".join(errors))
    failed = [
        {"run_id": it.run_id, "reason": f"fails to simulate at the {where}: {sm}"}
        for it, sm in zip(ev.items, sims, strict=True)
        if isinstance(sm, str)
    ]
    return RunSubset(ev, kept), kept, [sims[i] for i in kept], failed


def _subset_phase(obj: Objective, cfg: FitConfig, start, say, quiet: bool, t_start: float):
    """Local fit on ``local.subset_runs`` runs spread over the factorial (a fraction of
    the simulations per Jacobian), then ``obj``'s signal scales re-estimated at its
    optimum, from where the fit on all runs goes on.

    Returns ``(optimum, record)``; ``(start, None)`` when there is no subset to fit.
    """
    items = obj.ev.items
    n_sub = cfg.local.subset_runs
    if not 0 < n_sub < len(items):
        return start, None
    sub_runs = spread_subset(items, n_sub)
    sub = Objective(obj.ev, obj.resid, sub_runs, cfg.names, obj.steps, obj.lower, obj.upper)
    sub.refresh_every, sub.log, sub.label = obj.refresh_every, say, "subset"
    sub_nfev = cfg.local.subset_max_nfev
    with progress_bar("eer fit: local, run subset", sub_nfev, quiet) as advance:
        sub.advance = advance
        out = minimize(sub, cfg, start, sub_nfev)
    optimum = np.array([out.params[n].value for n in cfg.names])
    if cfg.discrepancy == "rms":
        sims = obj.sims_at(optimum)
        if any(isinstance(sm, str) for sm in sims):
            raise FitError(f"model fails at the run-subset optimum: {sims}")
        obj.scale_to_discrepancy(sims)
    record = {
        "runs": [items[i].run_id for i in sub_runs],
        "nfev": int(out.nfev),
        "success": bool(out.success),
        "message": str(out.message),
        "value": optimum.tolist(),
        "time_s": time.perf_counter() - t_start,
    }
    obj.n_fail += sub.n_fail
    obj.n_jac += sub.n_jac
    obj.n_broyden += sub.n_broyden
    say(f"local: run subset converged in {out.nfev} evaluations; all runs next")
    return optimum, record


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
    if cfg.held:  # fit.hold_direct: values measured by the force sensor (force_outputs)
        base = adapter.with_values(base, cfg.held)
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
            ms.screen_decimate,
            ms.screen_cycles or None,
            supply=measured_supply,
        )
        for i in spread_subset(items, ms.screen_runs)
    ]
    prof = cfg.profile
    profile_pick = spread_subset(items, prof.runs)
    profile_items = [
        prepare_run(
            fit_runs[i],
            tuple(sig_names),
            prof.decimate,
            prof.cycles or None,
            supply=measured_supply,
        )
        for i in profile_pick
    ]
    noise_sets = boundary_noise.perturbed_items(
        items,
        cfg.uncertainty.boundary_noise,
        cfg.uncertainty.seed,
    )
    timings["prepare_s"] = time.perf_counter() - t0
    solver = cfg.solver.kwargs()
    # one set of workers for every stage (the supply stage has its own runs and set)
    sets = {"fit": items, "screen": screen_items, "profile": profile_items}
    sets.update({f"noise{k}": v for k, v in enumerate(noise_sets)})
    evs = stack.enter_context(open_evaluators(sets, base, cfg.names, solver, cfg.workers))

    # ---- global stage ------------------------------------------------------------------
    t1 = time.perf_counter()
    local_best, multistart_log, jcheck, steps = _global_stage(
        evs["screen"], start, cfg, lower, upper, say
    )
    timings["global_s"] = time.perf_counter() - t1

    # ---- final local fit on every fit run ----------------------------------------------
    t2 = time.perf_counter()
    ev, kept, sims, failed_runs = _simulatable(
        evs["fit"], local_best, "global-stage optimum", "local: left out, fit runs", say
    )
    fit_runs = [fit_runs[i] for i in kept]
    items = ev.items
    obj = seeded_objective(ev, local_best, sims, cfg, steps, lower, upper)
    res = obj.resid
    obj.log = say
    local_start, subset_log = _subset_phase(obj, cfg, local_best, say, quiet, t2)
    max_nfev = cfg.local.max_nfev
    with progress_bar("eer fit: local least-squares", max_nfev, quiet) as advance:
        obj.advance = advance
        out = minimize(obj, cfg, local_start, max_nfev)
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
        n_bootstrap=cfg.uncertainty.bootstrap,
        seed=cfg.uncertainty.seed,
        max_lag=cfg.uncertainty.max_lag,
    )
    rms_fit = res.rms_by_signal(obj.sims_at(values))
    at_bound, _ = uncertainty.flags_of_fit(cfg.names, values, lower, upper, unc, cfg.flags)
    t_trust = time.perf_counter()
    trusted = trust.assess(
        cfg, evs, ev, kept, obj, values, jac, r, unc, at_bound, lower, upper,
        [j for j, i in enumerate(profile_pick) if i in kept], say, quiet,
    )
    timings["trust_s"] = time.perf_counter() - t_trust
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
        # the all-runs phase, evaluation by evaluation: how far from converged it stopped
        "cost_history": list(obj.costs),
    }
    timings["total_s"] = time.perf_counter() - t0
    fitted = adapter.with_values(base, dict(zip(cfg.names, map(float, values), strict=True)))
    finite = bool(np.all(np.isfinite(values)) and np.isfinite(chisqr))
    success = bool(out.success) and finite
    message = str(out.message)
    status = "success" if success else "failed"
    if not success and finite and "function evaluations" in message:
        # stopped by the evaluation budget: usable only if the config says so, and marked
        if cfg.local.accept_nfev_limit:
            status = STATUS_NFEV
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
        trust=trusted,
    )
