"""The joint fit of shared rig parameters to a campaign (lmfit ``Minimizer``).

:func:`fit_campaign` runs these stages, in this order:

1. start and bounds (``pipeline.calibrate.stage.start_and_bounds``) on the start set,
   with the values ``fit.direct`` measured (identify.json) held;
2. data: every fit run prepared once (residual signals, decimation), plus the
   multi-start's screen runs, the profiles' runs and the perturbed-boundary sets, all
   on one set of workers (``pipeline.calibrate.evaluators``);
3. global: seeded Sobol starts inside the bounds (log-spaced where configured) plus
   the start set itself, screened on a spread subset of runs at coarse decimation;
   short local fits from the best few; the best of those wins, so one bad start does
   not decide the result; then the Jacobian check (forward differences at two step
   sizes must agree) at the winner. With ``discrepancy: rms`` each signal's residual
   scale is sqrt(accuracy^2 + rms^2) at the start of every objective;
4. local: a fit on ``local.subset_runs`` runs spread over the factorial (the signal
   scales renewed at its optimum), then the shared stage runner
   (``pipeline.calibrate.stage.run_stage``) on every fit run: lmfit ``least_squares``
   (trust-region reflective, bounds, explicit forward differences in parallel), the
   standard errors (``pipeline.calibrate.trust.uncertainty``) and the flags;
5. trust (``pipeline.calibrate.trust.verdicts``): profile-likelihood intervals, boundary noise,
   subset consistency and weight sensitivity; the flags again on the widened errors;
6. supply (``pipeline.calibrate.supply``): with the measured p_s as the replay's
   boundary in stages 3-5 (``fit.supply: measured``), the regulator model is fitted
   afterwards on p_s by the same stage runner, the rig parameters held.

Progress messages go to this module's logger (``logging``, INFO); ``eer fit`` prints
them on stderr, an API user can silence or route them.
"""

from __future__ import annotations

import logging
import time
from contextlib import ExitStack
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from pipeline.calibrate import direct_checks
from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.evaluators import RunSubset, open_evaluators
from pipeline.calibrate.objective import (
    Objective,
    check_jacobian,
    fd_steps,
    minimize,
    seeded_objective,
)
from pipeline.calibrate.problem import (
    FIT_SET,
    PROFILE_SET,
    SCREEN_SET,
    Residuals,
    Role,
    RunSet,
    prepare_run,
    spread_subset,
)
from pipeline.calibrate.stage import StageFit, run_stage, start_and_bounds
from pipeline.calibrate.supply import fit_supply
from pipeline.calibrate.trust import boundary_noise, verdicts
from pipeline.calibrate.trust.uncertainty import Uncertainty
from pipeline.errors import FitError
from pipeline.model import ParameterSet
from pipeline.progress import progress_bar
from pipeline.schema import FIT_STATUS_NFEV

_log = logging.getLogger(__name__)


@dataclass
class FitResult:
    """Outcome of ``fit_campaign``; ``success`` False never reaches a params file as success."""

    names: list[str]
    values: np.ndarray
    start: np.ndarray
    params: object  # fitted ParameterSet
    base: object  # start ParameterSet
    uncertainty: Uncertainty | None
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
    trust: verdicts.Trust | None = None  # intervals, identifiability, subset consistency

    @property
    def writable(self) -> bool:
        """Converged, or stopped at the evaluation limit with that explicitly allowed."""
        return self.success or self.stats.get("status") == FIT_STATUS_NFEV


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


def _global_stage(evaluator, start, cfg: FitConfig, lower, upper, log_line):
    """Stages 1-3 on the screen runs of ``evaluator``: multi-start, short local fits,
    Jacobian check.

    A screen run that fails at the start values leaves the screen (FitError when none
    is left). Returns ``(ranked, multistart_log, jacobian_check, steps)``: the end
    points of the local fits, best first (``ranked[0]`` the winner), the record of every
    start, the check's report and the forward-difference steps it settled on (they
    carry over to the local stage).
    """
    ms = cfg.multistart
    evaluator, _kept, sims0, _failed = _simulatable(
        evaluator, start, "start values", "global: screen runs", log_line
    )
    # signals scaled by the discrepancy at the start, so the screen is not decided by x
    objective = seeded_objective(evaluator, start, sims0, cfg, fd_steps(cfg, start), lower, upper)
    cands = np.vstack([start[None, :], _sobol_starts(cfg, ms.n_starts, ms.seed)])
    log: list[dict] = []
    costs = []
    for v, r in zip(
        cands,
        [objective.residual_at(start), *objective.uncached_residuals(list(cands[1:]))],
        strict=True,
    ):
        c = float(r @ r) if r is not None else np.inf
        costs.append(c)
        log.append({"start": v.tolist(), "screen_cost": c})
    log_line(f"global: screened {len(cands)} starts on {len(evaluator.items)} runs")
    # n_local = 0: no local fits on the screen runs, the best screened start goes on
    best = np.argsort(costs)[: ms.n_local]
    winner, winner_cost = cands[int(np.argmin(costs))], np.inf
    ends: list[tuple[float, np.ndarray]] = []
    for i in best:
        if not np.isfinite(costs[i]):
            continue
        objective.steps = fd_steps(cfg, cands[i])
        out = minimize(objective, cfg, cands[i], ms.local_max_nfev)
        v = np.array([out.params[n].value for n in cfg.names])
        r = objective.residual_at(v)
        c = float(r @ r) if r is not None else np.inf
        log[i].update(local_value=v.tolist(), local_cost=c)
        log_line(f"global: local fit from start {i}: cost {costs[i]:.4g} -> {c:.4g}")
        if np.isfinite(c):
            ends.append((c, v))
        if c < winner_cost:
            winner, winner_cost = v, c
    ranked = [winner] + [v for _c, v in sorted(ends, key=lambda e: e[0]) if v is not winner]
    # the Jacobian check runs on the screen runs (cheap, same model and solver)
    jcheck = {"ok": None, "runs": [it.run_id for it in evaluator.items]}
    objective.steps = fd_steps(cfg, winner)
    if cfg.fd.check:
        jcheck.update(check_jacobian(objective, winner, cfg.fd.check_factor, cfg.fd.check_tol))
        worst = max(jcheck["rel_diff"].items(), key=lambda kv: kv[1])
        log_line(
            f"jacobian check: {'ok' if jcheck['ok'] else 'NOT ok'}; worst column "
            f"{worst[0]} rel. diff {worst[1]:.3g}; noisy {jcheck['noisy']}"
        )
    return ranked, log, jcheck, objective.steps.copy()


def _simulatable(evaluator, v, where: str, label: str, log_line):
    """Every run of ``evaluator`` simulated at ``v`` (``where`` names the point); the ones that
    fail are left out, and ``log_line`` names them after ``label``.

    Returns ``(evaluator, kept, sims, failed_runs)``: the evaluator of the kept runs,
    their indices in ``evaluator``, their simulations and one record per run left out.
    FitError when no run is left.
    """
    sims = evaluator.simulate([v])[0]
    errors = [sm for sm in sims if isinstance(sm, str)]
    kept = [i for i, sm in enumerate(sims) if not isinstance(sm, str)]
    if not errors:
        return evaluator, kept, sims, []
    if not kept:
        raise FitError(f"no fit run can be simulated at the {where}: {errors[0]}")
    log_line(f"{label} the model cannot simulate at the {where}: " + "; ".join(errors))
    failed = [
        {"run_id": it.run_id, "reason": f"fails to simulate at the {where}: {sm}"}
        for it, sm in zip(evaluator.items, sims, strict=True)
        if isinstance(sm, str)
    ]
    return RunSubset(evaluator, kept), kept, [sims[i] for i in kept], failed


def _subset_phase(
    objective: Objective, cfg: FitConfig, start, log_line, quiet: bool, t_start: float
):
    """Local fit on ``local.subset_runs`` runs spread over the factorial (a fraction of
    the simulations per Jacobian), then ``objective``'s signal scales re-estimated at its
    optimum, from where the fit on all runs goes on.

    Returns ``(optimum, record)``; ``(start, None)`` when there is no subset to fit.
    """
    items = objective.evaluator.items
    n_sub = cfg.local.subset_runs
    if not 0 < n_sub < len(items):
        return start, None
    sub_runs = spread_subset(items, n_sub)
    sub = Objective(
        objective.evaluator, objective.resid, sub_runs, cfg.names, objective.steps,
        objective.lower, objective.upper,
    )
    sub.refresh_every, sub.log, sub.label = objective.refresh_every, log_line, "subset"
    sub_nfev = cfg.local.subset_max_nfev
    with progress_bar("eer fit: local, run subset", sub_nfev, quiet) as advance:
        sub.advance = advance
        out = minimize(sub, cfg, start, sub_nfev, restart=True)
    optimum = np.array([out.params[n].value for n in cfg.names])
    if cfg.discrepancy == "rms":
        sims = objective.sims_at(optimum)
        if any(isinstance(sm, str) for sm in sims):
            raise FitError(f"model fails at the run-subset optimum: {sims}")
        objective.scale_to_discrepancy(sims)
    record = {
        "runs": [items[i].run_id for i in sub_runs],
        "nfev": int(out.nfev),
        "success": bool(out.success),
        "message": str(out.message),
        "restarts": list(out.restarts),
        "value": optimum.tolist(),
        "time_s": time.perf_counter() - t_start,
    }
    objective.n_fail += sub.n_fail
    objective.n_jac += sub.n_jac
    objective.n_broyden += sub.n_broyden
    log_line(f"local: run subset converged in {out.nfev} evaluations; all runs next")
    return optimum, record


def fit_campaign(
    runs,
    cfg: FitConfig,
    holdout: list[str] | None = None,
    quiet: bool = True,
    log=None,
    *,
    scheduler: str | None = None,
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
        No progress bars.
    log : callable or None
        ``log(str)`` also receives every progress message (older callers); the
        messages always go to the ``pipeline.calibrate.fitting`` logger (INFO).
    scheduler : str or None
        Dask scheduler address of the evaluators (None: the default, local workers).

    Raises
    ------
    FitError
        No run to fit, the model fails at the start, or the fit does not converge.
    ParameterError
        A free parameter is not a parameter of the model.
    """
    # one bar for the whole fit, advanced by every batch of simulations (multi-start,
    # Jacobian check, local stage, trust refits, supply stage); a stage's own bar
    # relabels it (pipeline.progress)
    with progress_bar("eer fit: simulations", None, quiet) as on_batch:
        with ExitStack() as stack:  # the worker processes, closed however the fit ends
            return _fit_campaign(
                runs, cfg, holdout, quiet, _Clock(log), stack, scheduler, on_batch
            )


class _Clock:
    """The fit's log (``log_line``: seconds since the start, then the message) and timings."""

    def __init__(self, log=None):
        self.t0 = time.perf_counter()
        self.log = log
        self.timings: dict[str, float] = {}

    def log_line(self, msg: str) -> None:
        line = f"[{time.perf_counter() - self.t0:6.1f} s] {msg}"
        _log.info(line)
        if self.log is not None:
            self.log(line)

    def since(self, key: str, t: float) -> None:
        """Record ``timings[key]``: seconds since ``t``."""
        self.timings[key] = time.perf_counter() - t


def _fit_campaign(
    runs, cfg: FitConfig, holdout, quiet, clock: _Clock, stack, scheduler, on_batch=None
):
    log_line = clock.log_line
    holdout = list(holdout or [])
    fit_runs = [r for r in runs if r.meta.run_id not in holdout]
    if not fit_runs:
        raise FitError("no run left to fit (all held out or none given)")

    # 1. start and bounds --------------------------------------------------------------
    base = ParameterSet.from_file_or_name(cfg.start_set)
    if cfg.held:  # fit.direct: values measured by eer identify (calibrate.direct)
        base = base.with_values(cfg.held)
    start, lower, upper = start_and_bounds(cfg, base)

    # 2. the data, once, and one set of workers for every set of runs --------------------
    sets, profile_pick = _run_sets(fit_runs, cfg)
    clock.since("prepare_s", clock.t0)
    evs = stack.enter_context(
        open_evaluators(
            sets, base, cfg.names, cfg.solver.kwargs(), cfg.workers, scheduler=scheduler
        )
    )
    for run_set_evaluator in evs.values():
        run_set_evaluator.on_batch = on_batch

    # 3. global stage: multi-start, short local fits, Jacobian check ----------------------
    t = time.perf_counter()
    ranked, multistart_log, jcheck, steps = _global_stage(
        evs[SCREEN_SET], start, cfg, lower, upper, log_line
    )
    local_best = ranked[0]
    clock.since("global_s", t)

    # 4. local stage on every fit run: run subset, then the shared stage runner ---------
    t = time.perf_counter()
    evaluator, kept, sims, failed_runs = _simulatable(
        evs[FIT_SET], local_best, "global-stage optimum", "local: left out, fit runs", log_line
    )
    fit_runs = [fit_runs[i] for i in kept]
    objective, fit, subset_log = _local_stage(
        evaluator, local_best, sims, steps, cfg, lower, upper, log_line, quiet,
        alternatives=ranked[1 : cfg.multistart.chains],
    )
    fit.start = start  # the fit's start is the configured one, not the subset optimum
    clock.since("local_s", t)

    # 5. trust: intervals, identifiability, subset consistency; then the flags ----------
    t = time.perf_counter()
    point = verdicts.FitPoint(
        objective, fit.values, fit.jac, fit.r, fit.uncertainty, fit.at_bound, lower, upper
    )
    trusted = verdicts.assess(
        cfg, point, _trust_runs(evs, evaluator, kept, profile_pick), log_line, quiet
    )
    checked = set(direct_checks.GAINS) | {"f_s", "f_c", "beta", "mu"}
    if checked <= set(cfg.direct_values):
        log_line("direct checks: the gains and the friction law are held at their direct "
            "measurement (identify.json); nothing fitted to compare")
    else:
        ref = direct_checks.end_stop_reference(fit_runs)  # the force sensor's measurements
        held_se = {  # a gain held at its direct measurement has its error
            g: cfg.direct_values[g]["stderr"] for g in direct_checks.GAINS
            if g in cfg.direct_values
        }
        hold = _stall_hold(fit_runs, cfg.names, fit.values, fit.uncertainty.stderr, base, held_se)
        verdicts.stall_hold_check(trusted, cfg.names, fit.values, hold)
        if hold is not None:
            log_line(
                f"stall holds: {hold['n_holds']} in the fit runs; the strongest held "
                f"{hold['held_n']:.1f} +- {hold['sys_n']:.1f} N standing still "
                f"({hold['run_id']} at {hold['x_mm']:.1f} mm)"
            )
        _direct_checks(trusted, ref, cfg.names, fit.values, fit.uncertainty, base, log_line)
    clock.since("trust_s", t)
    fit.flag(cfg)  # trust widened the standard errors
    stats = _stats(fit, objective, evaluator.n_sim, cfg, subset_log)
    clock.since("total_s", clock.t0)
    fitted = base.with_values(_named(fit))
    success, message = _status(fit, stats, cfg)
    stack.close()  # the fit's workers; the supply stage starts its own

    # 6. supply stage: the regulator on the measured p_s, the rig parameters held -------
    supply_fit, flags = None, fit.flags
    if cfg.supply_stage is not None:
        t = time.perf_counter()
        supply_fit = fit_supply(
            fit_runs, fitted, cfg.supply_stage, log_line, quiet=quiet, scheduler=scheduler,
            on_batch=on_batch,
        )
        fitted = fitted.with_values({**supply_fit.fixed, **_named(supply_fit)})
        stats["supply_stage"] = supply_fit.record
        flags = flags + supply_fit.flags
        clock.since("supply_s", t)
        clock.since("total_s", clock.t0)
    return FitResult(
        names=cfg.names,
        values=fit.values,
        start=start,
        params=fitted,
        base=base,
        uncertainty=fit.uncertainty,
        flags=flags,
        stats=stats,
        runs_fit=[it.run_id for it in evaluator.items],
        runs_holdout=holdout,
        scales=dict(zip(objective.resid.signals, map(float, objective.resid.scale), strict=True)),
        jacobian_check=jcheck,
        multistart=multistart_log,
        at_bound=fit.at_bound,
        timings=clock.timings,
        success=success,
        message=message,
        failed_runs=failed_runs,
        supply=supply_fit,
        trust=trusted,
    )


def _named(fit: StageFit) -> dict[str, float]:
    """A stage's optimum by parameter name [parameter units]."""
    return dict(zip(fit.names, map(float, fit.values), strict=True))


def _local_stage(
    evaluator, v, sims, steps, cfg: FitConfig, lower, upper, log_line, quiet: bool, alternatives=()
):
    """Stage 4 on the runs of ``evaluator`` from the global optimum ``v`` (``sims``: the runs
    simulated there): the run-subset phase, then :func:`run_stage` on every run.

    ``alternatives`` are further end points of the global stage (``multistart.chains``):
    each goes through its own run-subset phase too, and the chain whose subset optimum
    has the lowest cost over every fit run, on common signal scales
    (:func:`_choose_chain`), goes on; with ``fit.local.finish_chains`` > 1 that many
    go on, each over every fit run, and the lowest at the end is the fit
    (:func:`_finish_chains`, the basin check).

    Returns ``(objective, fit, subset_log)``.
    """
    t = time.perf_counter()
    objective = seeded_objective(evaluator, v, sims, cfg, steps, lower, upper)
    objective.log = log_line
    local_start, subset_log = _subset_phase(objective, cfg, v, log_line, quiet, t)
    if subset_log is not None and len(alternatives):
        chains = [(objective, local_start, subset_log, v)]
        for k, w in enumerate(alternatives, start=2):
            sims_w = evaluator.simulate([w])[0]
            if any(isinstance(sm, str) for sm in sims_w):
                log_line(f"local: chain {k} left out: a fit run fails at its start")
                continue
            log_line(f"local: chain {k}, from the global stage's end point {k}")
            obj_w = seeded_objective(evaluator, w, sims_w, cfg, steps, lower, upper)
            obj_w.log = log_line
            start_w, log_w = _subset_phase(obj_w, cfg, w, log_line, quiet, time.perf_counter())
            chains.append((obj_w, start_w, log_w, w))
        if cfg.local.finish_chains > 1 and len(chains) > 1:
            return _finish_chains(chains, cfg, lower, upper, log_line, quiet)
        objective, local_start, subset_log = _choose_chain(chains, log_line)
    elif cfg.local.finish_chains > 1:
        log_line("local: no basin check (fit.local.finish_chains): one chain only (no run-subset "
            "phase with these runs, or one global end point)")
    return objective, _all_runs_phase(objective, cfg, local_start, lower, upper, quiet), subset_log


def _all_runs_phase(objective, cfg: FitConfig, start, lower, upper, quiet: bool, label: str = ""):
    """The local stage over every fit run from ``start``: :func:`run_stage` with
    ``fit.local.max_nfev`` and the uncertainty settings."""
    uncertainty = cfg.uncertainty
    return run_stage(
        objective, cfg, start, lower, upper,
        max_nfev=cfg.local.max_nfev, bootstrap=uncertainty.bootstrap, seed=uncertainty.seed,
        max_lag=uncertainty.max_lag, title="eer fit: local least-squares", quiet=quiet,
        label=label, restart=True,
    )


def _finish_chains(chains, cfg: FitConfig, lower, upper, log_line, quiet: bool):
    """The basin check (``fit.local.finish_chains`` > 1): the best ``finish_chains``
    chains by their subset optimum's cost over every fit run (:func:`_choose_chain`'s
    ranking) each go on over all fit runs, and the one that ends lowest on common signal
    scales is the fit.

    The subset optimum's cost does not foretell where the all-runs phase ends: on the
    sample campaign a chain that was 35 % lower there ended 8 % higher over all runs,
    in another optimum (docs/calibration.md, "The basin check"). Each finished chain
    costs a whole all-runs phase. Returns ``(objective, fit, subset_log)`` like
    :func:`_local_stage`; ``subset_log["chains"]`` records each chain's ``finished``
    (its final cost on common scales, evaluations, status).
    """
    _obj, _opt, log = _choose_chain(chains, log_line, verdict="; it ranks first")
    ranked = np.argsort([c["cost_common"] for c in log["chains"]])[: cfg.local.finish_chains]
    finished, failed = [], []
    for k in ranked:
        o, start, _lg, _w = chains[k]
        log_line(f"local: chain {k + 1} goes on over all fit runs (basin check)")
        try:
            fit_k = _all_runs_phase(o, cfg, start, lower, upper, quiet,
                                    label=f"chain {k + 1}: ")
        except FitError as exc:  # the model fails at this chain's end point: the others go on
            log_line(f"local: chain {k + 1} left out of the basin check: {exc}")
            failed.append(exc)
            continue
        finished.append((int(k), o, fit_k))
    if not finished:
        raise failed[0]
    costs, _rms = _common_costs([(o, f.values) for _k, o, f in finished])
    best = int(np.argmin(costs))
    for (k, _o, f), c in zip(finished, costs, strict=True):
        log_line(
            f"local: chain {k + 1} ends at cost {c:.6g} over all fit runs (common scales) "
            f"after {f.out.nfev} evaluations" + ("; it is the fit" if k == finished[best][0] else "")
        )
        log["chains"][k]["finished"] = {"cost_common": c, "nfev": int(f.out.nfev),
                                        "success": bool(f.out.success),
                                        "value": list(map(float, f.values))}
    k_best, objective, fit = finished[best]
    _merge_counts(objective, [o for _k, o, _f in finished])
    for k, rec in enumerate(log["chains"]):
        rec["chosen"] = k == k_best
    chosen = chains[k_best][2]
    return objective, fit, {**chosen, "chains": log["chains"]}


def _common_costs(points):
    """Costs and per-signal RMS residuals of ``points`` (``(objective, parameter
    vector)`` pairs over the same runs) on common signal scales: per signal
    sqrt(accuracy^2 + the smallest RMS residual of the points)."""
    sims = [o.sims_at(v) for o, v in points]
    ref = points[0][0].resid
    rms = np.array([ref.rms_by_signal(sm) for sm in sims])
    common = Residuals(ref.items, ref.signals, ref.sigma, ref.weight)
    common.scale = np.sqrt(ref.sigma**2 + rms.min(axis=0) ** 2)
    return [float(r @ r) for r in map(common.vector, sims)], rms


def _merge_counts(objective, objectives) -> None:
    """Add the failure, Jacobian and Broyden counts of ``objectives`` to ``objective``'s."""
    for o in objectives:
        if o is not objective:
            objective.n_fail += o.n_fail
            objective.n_jac += o.n_jac
            objective.n_broyden += o.n_broyden


def _choose_chain(chains, log_line, verdict: str = "; it goes on"):
    """The chain of :func:`_local_stage` whose subset optimum fits every run best.

    ``chains`` are ``(objective, optimum, subset_log, start)``; each objective holds the
    simulations of every fit run at its optimum (its signal scales were renewed there).
    Each chain's own scales weigh its own misfit, so the costs are compared on common
    ones: per signal sqrt(accuracy^2 + the smallest RMS residual of the chains).
    ``verdict`` ends the winner's log line. Returns ``(objective, optimum,
    subset_log)`` of the winner; its log gets ``chains``, one record per chain.
    """
    costs, rms = _common_costs([(o, opt) for o, opt, _log, _w in chains])
    signals = chains[0][0].resid.signals
    best = int(np.argmin(costs))
    for k, c in enumerate(costs, start=1):
        log_line(f"local: chain {k} ends at cost {c:.6g} over all fit runs (common scales)"
            + (verdict if k - 1 == best else ""))
    objective, optimum, log, _w = chains[best]
    _merge_counts(objective, [o for o, *_ in chains])
    log = dict(log)
    log["chains"] = [
        {"start": list(map(float, w)), "value": list(map(float, opt)), "nfev": lg["nfev"],
         "cost_common": c, "rms": dict(zip(signals, map(float, rm), strict=True)),
         "chosen": k == best}
        for k, ((_o, opt, lg, w), c, rm) in enumerate(zip(chains, costs, rms, strict=True))
    ]
    return objective, optimum, log


def _stall_hold(fit_runs, names, values, stderr, base, held_se=None) -> dict | None:
    """:func:`stall_holds.bound` of the fit runs, read with the fit's pressure gains (and
    zero offsets, where the fit has them).

    A fitted gain comes with its standard error, a gain held at a measurement with the
    measurement's (``held_se``: name -> standard error [-]); a gain held otherwise leaves
    the readings' uncertainty to the sensor accuracy (``stall_holds``). None without a
    hold.
    """
    from pipeline.identify.stall_holds import bound, campaign_holds

    fitted = dict(zip(names, values, strict=True))
    se = dict(zip(names, stderr, strict=True)) | dict(held_se or {})
    start = dict(base.values())
    from pipeline.identify.end_stops import Geometry, offset_force_n

    value = {g: float(fitted.get(g, start.get(g, 0.0))) for g in ("g_pa", "g_pb", "o_pa", "o_pb")}
    gains = {g: value[g] for g in ("g_pa", "g_pb")}
    if all(g in se and np.isfinite(se[g]) for g in ("g_pa", "g_pb")):
        gains |= {"se_g_pa": float(se["g_pa"]), "se_g_pb": float(se["g_pb"])}
    if fit_runs and (value["o_pa"] or value["o_pb"]):  # the fit's zero offsets, as a force
        gains["stop_offset_n"] = offset_force_n(
            Geometry.of(fit_runs[0].meta), value["g_pa"], value["g_pb"], value["o_pa"],
            value["o_pb"],
        )
    return bound(campaign_holds(fit_runs, gains))


def _direct_checks(trusted, ref, names, values, uncertainty, base, log_line) -> None:
    """The fitted gains and friction curve against the force sensor's direct
    measurements on the fit runs (``ref``: :func:`direct_checks.end_stop_reference`;
    :mod:`direct_checks`; ``trusted`` in place)."""
    if ref is None:
        log_line("direct checks: no fit run has a force channel at both end stops; none made")
        return
    trusted.end_stop_gains = direct_checks.gain_check(
        trusted, names, values, uncertainty.stderr, ref["gains"]
    )
    for g, c in trusted.end_stop_gains["gains"].items():
        log_line(
            f"{g}: fitted {100 * c['fitted']:.3g} +- {100 * c['se_fitted']:.2g} %, end stops "
            f"{100 * c['measured']:.3g} +- {100 * c['se_measured']:.2g} % (z = {c['z']:.1f})"
        )
    law = dict(base.with_values(dict(zip(names, map(float, values), strict=True))).values())
    sigma = direct_checks.curve_sigma(names, uncertainty.stderr, trusted.ci95)
    rec = direct_checks.map_check(trusted, names, law, sigma, uncertainty.correlation, ref["map"])
    trusted.friction_map = rec
    if rec is not None:
        n_bad = sum(r["contradicted"] for r in rec["rows"])
        log_line(
            f"friction curve against the measured map (end-stop gains): {n_bad} of "
            f"{len(rec['rows'])} bins beyond |z| {rec['z_crit']:.2f}; largest offset "
            f"{rec['max_offset_n']:+.1f} N"
            + (f"; flagged {', '.join(rec['flagged'])}" if rec["flagged"] else "")
        )


def _run_sets(fit_runs, cfg: FitConfig):
    """The prepared runs of every evaluator set: ``fit`` (all fit runs), ``screen``
    (the multi-start's subset), ``profile`` (the profiles' subset) and ``noise`` k
    (perturbed boundaries), keyed by :class:`RunSet`. Returns ``(sets, profile_pick)``, the
    latter the profile
    runs' indices among the fit runs."""
    sig = tuple(s.name for s in cfg.signals)
    measured = cfg.supply == "measured"
    ms, prof = cfg.multistart, cfg.profile

    def prepared(i, decimate, cycles):
        return prepare_run(fit_runs[i], sig, decimate, cycles, supply=measured)

    items = [prepare_run(r, sig, cfg.decimate, supply=measured) for r in fit_runs]
    screen = [
        prepared(i, ms.screen_decimate, ms.screen_cycles or None)
        for i in spread_subset(items, ms.screen_runs)
    ]
    profile_pick = spread_subset(items, prof.runs)
    profile = [prepared(i, prof.decimate, prof.cycles or None) for i in profile_pick]
    noise = boundary_noise.perturbed_items(
        items, cfg.uncertainty.boundary_noise, cfg.uncertainty.seed
    )
    sets = {FIT_SET: items, SCREEN_SET: screen, PROFILE_SET: profile}
    sets.update({RunSet(Role.NOISE, k): v for k, v in enumerate(noise)})
    return sets, profile_pick


def _trust_runs(evs, evaluator, kept, profile_pick) -> verdicts.TrustRuns:
    """The trust stage's runs: the kept fit runs (``evaluator``, indices ``kept``), the
    perturbed-boundary sets in their order, and the profile runs among the kept ones."""
    noise_sets = sorted((k for k in evs if k.role is Role.NOISE), key=lambda k: k.index)
    profile_runs = [j for j, i in enumerate(profile_pick) if i in kept]
    return verdicts.TrustRuns(
        evaluator, kept, [evs[k] for k in noise_sets], evs[PROFILE_SET], profile_runs
    )


def _stats(fit: StageFit, objective: Objective, n_sim: int, cfg: FitConfig, subset_log) -> dict:
    """params.json's ``fit`` statistics of the rig fit's local stage."""
    r, out = fit.r, fit.out
    n, p = r.size, len(fit.values)
    chisqr = float(r @ r)
    return {
        "chisqr": chisqr,
        "redchi": chisqr / max(n - p, 1),
        "aic": float(n * np.log(chisqr / n) + 2 * p),
        "bic": float(n * np.log(chisqr / n) + np.log(n) * p),
        "ndata": int(n),
        "n_effective": float(fit.uncertainty.n_effective),
        "nvarys": int(p),
        "nfev": int(out.nfev),
        "n_simulations": int(n_sim),
        "n_model_failures": int(objective.n_fail),
        "n_jacobians": int(objective.n_jac),
        "n_jacobians_broyden": int(objective.n_broyden),
        "success": bool(out.success),
        "message": str(out.message),
        "restarts": list(out.restarts),
        "method": "lmfit.Minimizer.least_squares (trf, forward differences)",
        "decimate": cfg.decimate,
        "residual_rms": dict(zip(objective.resid.signals, map(float, fit.rms), strict=True)),
        "local_subset": subset_log,
        # the all-runs phase, evaluation by evaluation: how far from converged it stopped
        "cost_history": list(objective.costs),
    }


def _status(fit: StageFit, stats: dict, cfg: FitConfig) -> tuple[bool, str]:
    """``(success, message)``; sets ``stats["status"]``. FitError when not usable."""
    out = fit.out
    finite = bool(np.all(np.isfinite(fit.values)) and np.isfinite(stats["chisqr"]))
    success = bool(out.success) and finite
    message = str(out.message)
    status = "success" if success else "failed"
    if not success and finite and "function evaluations" in message:
        # stopped by the evaluation budget: usable only if the config says so, and marked
        if cfg.local.accept_nfev_limit:
            status = FIT_STATUS_NFEV
        else:
            raise FitError(
                f"fit did not converge within local.max_nfev = {out.nfev} evaluations: {message}"
            )
    elif not success:
        raise FitError(f"fit did not converge: {message} (nfev {out.nfev})")
    stats["status"] = status
    return success, message
