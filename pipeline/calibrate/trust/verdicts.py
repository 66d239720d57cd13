"""How far the fitted parameters can be trusted: the fit's last stage.

After the local fit and its standard errors (:mod:`uncertainty`):

1. **Errors the residuals cannot see**, added in quadrature to ``stderr``: the noise
   of the measured model input ``p_s`` (:mod:`boundary_noise`) and the Gauss-Newton
   step still open at the final point (a fit stopped by its budget or ``ftol``).
2. **Profile likelihood** of every free parameter on a few runs (:mod:`profile_likelihood`):
   ``ci95`` and ``identified`` with a reason.
3. **Subset consistency** (:mod:`subsets`): refits of the runs grouped by supply
   pressure and by tank volume; where the groups disagree beyond their errors the
   interval is widened by their spread (``ci_method`` says so).

Every step is configured in ``fit.uncertainty``, ``fit.profile`` and
``fit.consistency`` (defaults.yaml) and recorded in params.json.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.calibrate.objective import Objective
from pipeline.calibrate.problem import Residuals
from pipeline.calibrate.trust import boundary_noise, subsets
from pipeline.calibrate.trust.profile_likelihood import Z_95, profile_parameters
from pipeline.calibrate.trust.uncertainty import identifiability_flags
from pipeline.errors import ModelError
from pipeline.progress import progress_bar

#: a weighting shift above this many standard errors makes a parameter not identified
MATERIAL = 1.0 / 3.0


@dataclass
class Trust:
    """Per-parameter intervals and verdicts, and the records behind them."""

    ci95: dict[str, tuple[float, float]]
    ci_method: dict[str, str]
    identified: dict[str, bool]
    reason: dict[str, str]
    profiles: dict[str, dict] = field(default_factory=dict)
    splits: list[dict] = field(default_factory=list)
    widening: dict[str, dict] = field(default_factory=dict)
    components: dict[str, list] = field(default_factory=dict)
    weighting: dict = field(default_factory=dict)
    stall_hold: dict | None = None
    end_stop_gains: dict | None = None
    friction_map: dict | None = None

    def record(self) -> dict:
        """The ``fit.trust`` record of params.json."""
        return {
            "profiles": self.profiles,
            "subset_consistency": self.splits,
            "widening": self.widening,
            "stderr_components": self.components,
            "signal_weighting": self.weighting,
            "stall_hold": self.stall_hold,
            "end_stop_gains": self.end_stop_gains,
            "friction_map": self.friction_map,
        }

    def contradict(self, name: str, why: str, cover=None, method: str | None = None) -> None:
        """Mark ``name`` not identified because a measurement contradicts it (in place).

        ``why`` is appended to its reason; ``cover`` ``(lo, hi)`` [its unit], if given,
        widens its ``ci95`` to cover that range, and ``method`` is appended to its
        ``ci_method`` (e.g. ``"+end-stop"``).
        """
        if cover is not None:
            lo, hi = self.ci95[name]
            self.ci95[name] = (min(float(lo), float(cover[0])), max(float(hi), float(cover[1])))
        if method:
            self.ci_method[name] += method
        self.identified[name] = False
        self.reason[name] += "; " + why

    def summary_lines(self) -> list[str]:
        """One line in words per parameter that is not identified or was widened."""
        lines = []
        for name, ok in self.identified.items():
            lo, hi = self.ci95[name]
            if not ok:
                why = self.reason[name].removeprefix("profile rises on both sides; ")
                lines.append(f"{name} is NOT identified by these data: {why}")
            elif "+" in self.ci_method[name]:
                lines.append(f"{name}: interval widened to [{lo:.4g}, {hi:.4g}]: "
                             + self.reason[name].split("; ", 1)[-1])
        return lines


def stall_hold_check(trust: Trust, names, values, hold: dict | None, name: str = "f_s") -> None:
    """Check the fitted break-away force against the bench's stall holds (in place).

    ``hold`` is :func:`stall_holds.bound` of the fit runs, with the pressure gains the
    fit's model uses: the largest friction force the bench's seals held standing still,
    ``held_n`` +- ``sys_n`` [N]. The break-away force is at least that. If the fitted
    ``name`` (f_s) [N] lies below it by more than 1.96 combined standard uncertainties
    (the hold's ``sys_n`` and the fit's, from the upper half of its ``ci95``), the law
    does not represent the stall: the parameter is ``identified: false``, and its
    ``ci95`` is widened up to cover the hold (``held_n`` + 1.96 ``sys_n``); the reason
    says so. The check is recorded in ``trust.stall_hold`` either way.
    """
    if hold is None or name not in names:
        return
    v = float(values[list(names).index(name)])
    lo, hi = trust.ci95[name]
    se_fit = max(float(hi) - v, 0.0) / Z_95
    se = float(np.hypot(hold["sys_n"], se_fit))
    z = (hold["held_n"] - v) / se if se > 0 else np.inf
    contradicted = bool(z > Z_95)
    trust.stall_hold = {
        **hold,
        "parameter": name,
        "value": v,
        "z": float(z),
        "contradicted": contradicted,
    }
    if not contradicted:
        return
    top = hold["held_n"] + Z_95 * hold["sys_n"]
    trust.contradict(
        name,
        f"the bench held {hold['held_n']:.1f} +- {hold['sys_n']:.1f} N standing still "
        f"({hold['run_id']} at {hold['x_mm']:.1f} mm for {hold['duration_s']:.2f} s, the "
        f"strongest of {hold['n_holds']} stall holds): the break-away force is at least "
        f"that, {z:.1f} standard uncertainties above the fitted {v:.4g} N; the friction "
        f"law does not represent the stall: interval widened up to {top:.4g} N",
        cover=(lo, top),
        method="+stall-hold",
    )


def wald_floor(profile_ci, wald_ci) -> tuple[tuple[float, float], str]:
    """A profile interval no narrower than the Wald interval: ``(ci95, ci_method)``.

    The profile's threshold reproduces the Wald interval (value +- 1.96 honest stderr)
    exactly where the problem is linear (:mod:`profile_likelihood`), and a nonlinear profile may
    widen it on either side. Where it comes back narrower, its refits (a few
    evaluations each, warm-started) did not reach the conditional minimum along a
    valley of the cost, so the rise it measured is too steep: the interval is then
    widened to the Wald interval on that side (method ``profile-likelihood+wald-floor``).
    Both intervals are already clipped to the bounds [the parameter's unit].
    """
    (plo, phi), (wlo, whi) = profile_ci, wald_ci
    ci = (min(float(plo), float(wlo)), max(float(phi), float(whi)))
    if ci == (float(plo), float(phi)):
        return ci, "profile-likelihood"
    return ci, "profile-likelihood+wald-floor"


def row_groups(resid: Residuals, series: np.ndarray, snames: list[str]) -> dict:
    """Groups of residual rows whose weight the consistency check moves: each signal,
    and two phases of the stroke by their energised valve (val2: extension, val1:
    recovery into the tank; bench contract and raw_data/README.md). The retraction
    (val3) is not a group of its own: its rows are nearly the complement of the
    extension's, so moving its weight repeats that test.
    """
    sig_of = np.array([nm.rsplit(":", 1)[1] for nm in snames])[series]
    groups = {f"signal {s}": sig_of == s for s in resid.signals}
    for valve, phase in (("val2", "extension"), ("val1", "recovery")):
        parts = []
        for it in resid.items:
            on = it.valve_table[valve].to_numpy()[it.valid] > 0.5
            parts.append(np.tile(on, len(resid.signals)))
        groups[f"{phase} ({valve} on)"] = np.concatenate(parts)
    return groups


def input_noise_and_convergence(ev_noise, kept, obj, values, jac, r, unc, at_bound, say):
    """Add the boundary-noise and convergence shifts to ``unc.stderr`` (in place).

    ``ev_noise`` are evaluators of the perturbed copies of the fit's runs (indices
    ``kept`` are the runs the fit kept). Returns the components [parameter units].
    """
    perturbed = []
    for ev in ev_noise:
        sims = ev.simulate([values], kept)[0]
        try:
            perturbed.append(obj.resid.vector(sims))
        except ModelError as exc:
            say(f"uncertainty: a perturbed-boundary run failed and is left out: {exc}")
    shifts = boundary_noise.parameter_shifts(jac, r, perturbed)
    se_input = np.sqrt(np.mean(shifts**2, axis=0)) if shifts.size else np.zeros(values.size)
    se_conv = boundary_noise.convergence_shift(jac, r, at_bound)
    stat = unc.stderr.copy()
    unc.stderr = np.sqrt(stat**2 + se_input**2 + se_conv**2)
    with np.errstate(invalid="ignore"):
        unc.covariance = unc.correlation * np.outer(unc.stderr, unc.stderr)
    if perturbed:
        say(
            f"uncertainty: boundary noise from {len(perturbed)} perturbed p_s realisations "
            "added to the standard errors"
        )
    return {
        "statistical": stat.tolist(),
        "boundary_noise": se_input.tolist(),
        "convergence": se_conv.tolist(),
        "n_boundary_realisations": len(perturbed),
    }


def assess(
    cfg,
    evs: dict,
    ev,
    kept: list[int],
    obj: Objective,
    values: np.ndarray,
    jac: np.ndarray,
    r: np.ndarray,
    unc,
    at_bound: list[bool],
    lower: np.ndarray,
    upper: np.ndarray,
    profile_runs: list[int],
    say,
    quiet: bool = True,
) -> Trust:
    """Stages 1-3 of this module's docstring; ``unc.stderr`` is updated in place.

    Parameters
    ----------
    cfg : FitConfig
    evs : dict
        The fit's evaluators by set name (``noise<k>`` and ``profile`` sets included).
    ev : Evaluator or RunSubset
        The evaluator of the runs the fit kept; ``kept`` their indices in ``evs["fit"]``.
    obj : Objective
        The fit's objective over every kept run.
    values, jac, r : ndarray
        Optimum [parameter units], Jacobian and scaled residuals there.
    unc : Uncertainty
        Standard errors of the fit.
    at_bound : list of bool
    lower, upper : ndarray
        Bounds [parameter units].
    profile_runs : list of int
        Indices into ``evs["profile"]``'s runs to profile on (kept runs only).
    say : callable
        Fit log.
    quiet : bool
        No progress bar.
    """
    names = list(cfg.names)
    p = len(names)
    noise_sets = sorted(k for k in evs if k.startswith("noise"))
    components = input_noise_and_convergence(
        [evs[k] for k in noise_sets], kept, obj, values, jac, r, unc, at_bound, say
    )
    wald = {
        n: (max(v - Z_95 * s, lo), min(v + Z_95 * s, hi))
        for n, v, s, lo, hi in zip(names, values, unc.stderr, lower, upper, strict=True)
    }
    ci = dict(wald)
    method = dict.fromkeys(names, "wald")
    identified = {n: not b for n, b in zip(names, at_bound, strict=True)}
    reason = {
        n: (f"the fitted value sits at its bound ({v:.6g})" if b else "Wald interval only")
        for n, v, b in zip(names, values, at_bound, strict=True)
    }
    prof_cfg, cons_cfg = cfg.profile, cfg.consistency
    series, snames, run_of = obj.resid.layout()
    weighting: dict = {}
    run_of_row = run_of[series]
    groups = sum(
        len([g for g in subsets.group_runs(ev.items, f).values() if len(g) >= 2])
        for f in subsets.SPLITS
    )
    do_prof = prof_cfg.enabled and profile_runs
    do_cons = cons_cfg.enabled and groups >= 2
    total = (1 + 4 * p if do_prof else 0) + (groups if do_cons else 0)
    profiles = {}
    splits = []
    widening = {}
    with progress_bar("eer fit: profiles and subset refits", total or None, quiet) as advance:
        if do_prof:
            pev = evs["profile"]
            pres = Residuals(pev.items, obj.resid.signals, obj.resid.sigma, obj.resid.weight)
            pres.scale = obj.resid.scale.copy()
            pobj = Objective(pev, pres, profile_runs, names, obj.steps, lower, upper)
            pjac = pobj.jacobian_at(values)
            free = {f.name: f for f in cfg.free}
            profs = profile_parameters(
                pobj, pjac, values, unc.stderr, names, lower, upper,
                [free[n].log for n in names], at_bound,
                max_nfev=prof_cfg.max_nfev,
                centre_nfev=prof_cfg.centre_nfev,
                advance=advance,
            )
            for pr in profs:
                ci[pr.name], method[pr.name] = wald_floor(pr.ci95, wald[pr.name])
                identified[pr.name] = pr.identified
                reason[pr.name] = pr.reason
                if method[pr.name] != "profile-likelihood":
                    reason[pr.name] += (
                        "; widened to its Wald interval (value +- 1.96 stderr), which the "
                        "profile's short refits undercut"
                    )
                    k = names.index(pr.name)
                    side = [b for b, edge, bound in (("lower", ci[pr.name][0], lower[k]),
                                                     ("upper", ci[pr.name][1], upper[k]))
                            if edge == bound]
                    if side and pr.identified:
                        identified[pr.name] = False
                        reason[pr.name] += f": it reaches the {side[0]} bound"
                profiles[pr.name] = pr.record()
            say(
                f"profiles: {len(profs)} parameters on {len(profile_runs)} runs, "
                f"{sum(pr.nfev for pr in profs)} evaluations"
            )
        if do_cons:
            res = subsets.split_refits(
                lambda runs: Objective(ev, obj.resid, runs, names, obj.steps, lower, upper),
                ev.items, jac, run_of_row, values, unc.stderr, names, lower, upper,
                max_nfev=cons_cfg.max_nfev,
                min_runs=cons_cfg.min_runs,
                advance=advance,
            )
            splits = [s.record() for s in res]
            widening = subsets.widen(
                names, values, ci, res, lower, upper, cons_cfg.p_min
            )
            for n, w in widening.items():
                if w["widened"]:
                    ci[n] = w["ci95"]
                    method[n] += "+subset-spread"
                    reason[n] += (
                        f"; widened by the spread of the {subsets.SPLITS[w['by']]} subsets "
                        f"({w['spread']:.3g}, p = {w['p_value']:.2g})"
                    )
                    v = float(values[names.index(n)])
                    if w["spread"] > abs(v) > 0:
                        identified[n] = False
                        reason[n] += ": the subsets disagree by more than the value itself"
            say(f"subset consistency: {groups} group refits")
        if cons_cfg.weights:
            groups = row_groups(obj.resid, series, snames)
            shifts = subsets.weight_shifts(
                jac, r, series, snames, unc.tau, groups, names,
                extra_sd=np.asarray(components["boundary_noise"]),
            )
            z_max = subsets.bonferroni_z(len(groups), cons_cfg.alpha)
            by_weight = subsets.widen_by_weights(names, values, ci, shifts, lower, upper, z_max)
            for n, w in by_weight.items():
                if not w["widened"]:
                    continue
                ci[n] = w["ci95"]
                method[n] += "+weight-sensitivity"
                reason[n] += (
                    f"; its optimum moves by {w['shift']:.3g} (z = {w['z']:.3g}) when the "
                    f"weight of {w['by']}: widened by that"
                )
                # a material shift: its value depends on how the analysis weights the
                # data, not on the rig alone (a shift below stderr/3 widens the
                # interval by under 6 % in quadrature: the interval holds it already)
                if w["shift"] > MATERIAL * unc.stderr[names.index(n)]:
                    identified[n] = False
                    reason[n] += "; it compensates a model error"
            weighting = {"shifts": shifts, "widening": by_weight, "z_max": z_max}
    corr_max, rel_max = cfg.flags.corr_max, cfg.flags.rel_stderr_max
    # the flags of fit.flags (uncertainty.identifiability_flags): a value the data do not
    # pin down is not identified
    for f in identifiability_flags(names, values, unc.stderr, unc.correlation, rel_max,
                                   corr_max):
        if f["reason"] in ("rel_stderr", "stderr_undefined"):
            n = f["parameter"]
            identified[n] = False
            reason[n] += (
                f"; its standard error is {f.get('rel_stderr', np.nan):.0%} of its value "
                f"(above fit.flags.rel_stderr_max = {rel_max:g}): the data do not pin it down"
            )
    for i, n in enumerate(names):
        c = np.where(np.arange(p) == i, 0.0, np.nan_to_num(unc.correlation[i]))
        j = int(np.argmax(np.abs(c)))
        if abs(c[j]) > corr_max:
            identified[n] = False
            reason[n] += (
                f"; correlated {c[j]:+.3f} with {names[j]}: the data constrain their "
                "combination, not each"
            )
    # an interval holds its own estimate: a profile edge found at the value itself (a flat
    # side, a bound) can come back a rounding below or above it
    for i, n in enumerate(names):
        v = float(values[i])
        lo, hi = ci[n]
        ci[n] = (min(float(lo), v), max(float(hi), v))
    trust = Trust(
        ci, method, identified, reason, profiles, splits, widening, components, weighting
    )
    for line in trust.summary_lines():
        say(line)
    return trust
