"""How far the fitted parameters can be trusted: the fit's last stage.

After the local fit and its standard errors (:mod:`uncertainty`):

1. **Errors the residuals cannot see**, added in quadrature to ``stderr``: the noise
   of the measured model input ``p_s`` (:mod:`boundary_noise`) and the Gauss-Newton
   step still open at the final point (a fit stopped by its budget or ``ftol``).
2. **Profile likelihood** of every free parameter on a few runs
   (:mod:`profile_likelihood`): ``ci95`` and ``identified`` with a reason.
3. **Subset consistency** (:mod:`subsets`): refits of the runs grouped by supply
   pressure and by tank volume; where the groups disagree beyond their errors the
   interval is widened by their spread (``ci_method`` says so).
4. **Weight sensitivity**, the **flags** of ``fit.flags`` and the **correlations**.

Each check gives a :class:`Verdict` per parameter it has a word on; :func:`fold` is the
one place that combines them (a later check widens the interval, appends to the
method, can take identification away and adds its reasons); the reasons become the
one ``reason`` string of params.json only when rendered (:attr:`Trust.reason`).

Every step is configured in ``fit.uncertainty``, ``fit.profile`` and
``fit.consistency`` (defaults.yaml) and recorded in params.json.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from pipeline.calibrate.evaluators import DaskEvaluator, Evaluator, RunSubset
from pipeline.calibrate.objective import Objective
from pipeline.calibrate.problem import Residuals
from pipeline.calibrate.trust import boundary_noise, subsets
from pipeline.calibrate.trust.profile_likelihood import Z_95, profile_parameters
from pipeline.calibrate.trust.uncertainty import Uncertainty, identifiability_flags
from pipeline.errors import ModelError
from pipeline.progress import progress_bar

#: a weighting shift above this many standard errors makes a parameter not identified
MATERIAL = 1.0 / 3.0


@dataclass(frozen=True)
class Verdict:
    """One check's word on one parameter, or (from :func:`fold`) all of them together.

    Attributes
    ----------
    name : str
        The parameter.
    ci : (float, float) or None
        Its 95 % interval after the check [the parameter's unit]; None: unchanged.
    method : str or None
        A first verdict's ``ci_method`` (``"wald"``, ``"profile-likelihood"``); a later
        check's suffix to it (``"+subset-spread"``); None: unchanged.
    identified : bool or None
        None: the check has no word on it; a later check can only take it away.
    reasons : tuple of str
        The check's reasons in words, joined with ``"; "`` when rendered.
    """

    name: str
    ci: tuple[float, float] | None = None
    method: str | None = None
    identified: bool | None = None
    reasons: tuple[str, ...] = ()


def fold(first: Verdict, *later: Verdict) -> Verdict:
    """The verdicts of one parameter in the order of the checks, as one verdict.

    ``first`` (the Wald or the profile verdict) has every field; each later verdict
    replaces the interval if it gives one, appends its method suffix and its reasons,
    and makes the parameter not identified if it says so.
    """
    ci, method, identified, reasons = first.ci, first.method, first.identified, first.reasons
    for v in later:
        if v.name != first.name:
            raise ValueError(f"verdict on {v.name} folded into {first.name}'s")
        if v.ci is not None:
            ci = v.ci
        if v.method:
            method += v.method
        if v.identified is not None:
            identified = identified and v.identified
        reasons += v.reasons
    return Verdict(first.name, ci, method, identified, reasons)


def fold_all(state: dict[str, Verdict], verdicts: Iterable[Verdict]) -> dict[str, Verdict]:
    """``state`` (one verdict per parameter) with ``verdicts`` folded in, in their order."""
    out = dict(state)
    for v in verdicts:
        out[v.name] = fold(out[v.name], v)
    return out


@dataclass
class Trust:
    """Per-parameter verdicts, and the records behind them.

    ``verdicts`` holds one folded :class:`Verdict` per free parameter; ``ci95``,
    ``ci_method``, ``identified`` and ``reason`` render them (params.json's fields).
    """

    verdicts: dict[str, Verdict]
    profiles: dict[str, dict] = field(default_factory=dict)
    splits: list[dict] = field(default_factory=list)
    widening: dict[str, dict] = field(default_factory=dict)
    components: dict[str, list] = field(default_factory=dict)
    weighting: dict = field(default_factory=dict)
    stall_hold: dict | None = None
    end_stop_gains: dict | None = None
    friction_map: dict | None = None

    @property
    def ci95(self) -> dict[str, tuple[float, float]]:
        """95 % interval per parameter [its unit]."""
        return {n: v.ci for n, v in self.verdicts.items()}

    @property
    def ci_method(self) -> dict[str, str]:
        """How each interval was found (``profile-likelihood+subset-spread``...)."""
        return {n: v.method for n, v in self.verdicts.items()}

    @property
    def identified(self) -> dict[str, bool]:
        """Whether the data identify each parameter."""
        return {n: bool(v.identified) for n, v in self.verdicts.items()}

    @property
    def reason(self) -> dict[str, str]:
        """Each parameter's reasons in words, one string (params.json's ``reason``)."""
        return {n: "; ".join(v.reasons) for n, v in self.verdicts.items()}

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

        ``why`` is added to its reasons; ``cover`` ``(lo, hi)`` [its unit], if given,
        widens its ``ci95`` to cover that range, and ``method`` is appended to its
        ``ci_method`` (e.g. ``"+end-stop"``).
        """
        ci = None
        if cover is not None:
            lo, hi = self.verdicts[name].ci
            ci = (min(float(lo), float(cover[0])), max(float(hi), float(cover[1])))
        self.verdicts[name] = fold(self.verdicts[name], Verdict(name, ci, method, False, (why,)))

    def summary_lines(self) -> list[str]:
        """One line in words per parameter that is not identified or was widened."""
        lines = []
        reason, ci_method = self.reason, self.ci_method
        for name, ok in self.identified.items():
            lo, hi = self.ci95[name]
            if not ok:
                why = reason[name].removeprefix("profile rises on both sides; ")
                lines.append(f"{name} is NOT identified by these data: {why}")
            elif "+" in ci_method[name]:
                lines.append(f"{name}: interval widened to [{lo:.4g}, {hi:.4g}]: "
                             + reason[name].split("; ", 1)[-1])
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


@dataclass(frozen=True)
class FitPoint:
    """The fit at its optimum, as the trust stage sees it.

    Attributes
    ----------
    objective : Objective
        The fit's objective over every kept run.
    values, jac, r : ndarray
        Optimum [parameter units], Jacobian and scaled residuals [-] there.
    uncertainty : Uncertainty
        Standard errors of the fit (the trust stage adds to them in place).
    at_bound : list of bool
    lower, upper : ndarray
        Bounds [parameter units].
    """

    objective: Objective
    values: np.ndarray
    jac: np.ndarray
    r: np.ndarray
    uncertainty: Uncertainty
    at_bound: list[bool]
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class TrustRuns:
    """The runs the trust stage simulates.

    Attributes
    ----------
    evaluator : Evaluator, DaskEvaluator or RunSubset
        The runs the fit kept; ``kept`` their indices among the fit runs.
    kept : list of int
    noise : list of Evaluator or DaskEvaluator
        Perturbed-boundary copies of the fit runs (:mod:`boundary_noise`).
    profile : Evaluator or DaskEvaluator
        The profiles' runs; ``profile_runs`` the indices among them to profile on.
    profile_runs : list of int
    """

    evaluator: Evaluator | DaskEvaluator | RunSubset
    kept: list[int]
    noise: list[Evaluator | DaskEvaluator]
    profile: Evaluator | DaskEvaluator
    profile_runs: list[int]


def input_noise_and_convergence(noise, kept, point: FitPoint, log_line) -> dict:
    """Add the boundary-noise and convergence shifts to ``point.uncertainty.stderr`` (in place).

    ``noise`` are evaluators of the perturbed copies of the fit's runs (indices
    ``kept`` are the runs the fit kept). Returns the components [parameter units].
    """
    values, jac, r, uncertainty = point.values, point.jac, point.r, point.uncertainty
    perturbed = []
    for evaluator in noise:
        sims = evaluator.simulate([values], kept)[0]
        try:
            perturbed.append(point.objective.resid.vector(sims))
        except ModelError as exc:
            log_line(f"uncertainty: a perturbed-boundary run failed and is left out: {exc}")
    shifts = boundary_noise.parameter_shifts(jac, r, perturbed)
    se_input = np.sqrt(np.mean(shifts**2, axis=0)) if shifts.size else np.zeros(values.size)
    se_conv = boundary_noise.convergence_shift(jac, r, point.at_bound)
    stat = uncertainty.stderr.copy()
    uncertainty.stderr = np.sqrt(stat**2 + se_input**2 + se_conv**2)
    with np.errstate(invalid="ignore"):
        uncertainty.covariance = uncertainty.correlation * np.outer(
            uncertainty.stderr, uncertainty.stderr
        )
    if perturbed:
        log_line(
            f"uncertainty: boundary noise from {len(perturbed)} perturbed p_s realisations "
            "added to the standard errors"
        )
    return {
        "statistical": stat.tolist(),
        "boundary_noise": se_input.tolist(),
        "convergence": se_conv.tolist(),
        "n_boundary_realisations": len(perturbed),
    }


def wald_verdicts(names: list[str], point: FitPoint) -> dict[str, Verdict]:
    """The first verdict of every parameter: its Wald interval (value +- 1.96 stderr,
    clipped to the bounds), not identified at a bound."""
    out = {}
    for n, v, s, lo, hi, b in zip(names, point.values, point.uncertainty.stderr, point.lower,
                                  point.upper, point.at_bound, strict=True):
        why = f"the fitted value sits at its bound ({v:.6g})" if b else "Wald interval only"
        out[n] = Verdict(n, (max(v - Z_95 * s, lo), min(v + Z_95 * s, hi)), "wald", not b, (why,))
    return out


def profile_verdicts(cfg, point: FitPoint, runs: TrustRuns, wald: dict[str, Verdict],
                     advance) -> tuple[list[Verdict], dict[str, dict], int]:
    """The profile likelihood's first verdicts (they replace the Wald ones), the
    ``fit.trust.profiles`` record and the evaluations used."""
    names, objective, values = list(cfg.names), point.objective, point.values
    lower, upper = point.lower, point.upper
    pev = runs.profile
    resid = objective.resid
    pres = Residuals(pev.items, resid.signals, resid.sigma, resid.weight)
    pres.scale = resid.scale.copy()
    pobj = Objective(pev, pres, runs.profile_runs, names, objective.steps, lower, upper)
    free = {f.name: f for f in cfg.free}
    profs = profile_parameters(
        pobj, pobj.jacobian_at(values), values, point.uncertainty.stderr, names, lower, upper,
        [free[n].log for n in names], point.at_bound,
        max_nfev=cfg.profile.max_nfev,
        centre_nfev=cfg.profile.centre_nfev,
        advance=advance,
    )
    out = []
    for pr in profs:
        ci, method = wald_floor(pr.ci95, wald[pr.name].ci)
        identified, reasons = pr.identified, [pr.reason]
        if method != "profile-likelihood":
            why = ("widened to its Wald interval (value +- 1.96 stderr), which the "
                   "profile's short refits undercut")
            k = names.index(pr.name)
            side = [b for b, edge, bound in (("lower", ci[0], lower[k]),
                                             ("upper", ci[1], upper[k]))
                    if edge == bound]
            if side and pr.identified:
                identified = False
                why += f": it reaches the {side[0]} bound"
            reasons.append(why)
        out.append(Verdict(pr.name, ci, method, identified, tuple(reasons)))
    return out, {pr.name: pr.record() for pr in profs}, sum(pr.nfev for pr in profs)


def subset_verdicts(cfg, point: FitPoint, runs: TrustRuns, ci: dict, advance):
    """Subset consistency: ``(verdicts, splits record, widening record)``."""
    names, objective, values = list(cfg.names), point.objective, point.values
    lower, upper, evaluator = point.lower, point.upper, runs.evaluator
    series, _, run_of = objective.resid.layout()
    res = subsets.split_refits(
        lambda group: Objective(
            evaluator, objective.resid, group, names, objective.steps, lower, upper
        ),
        evaluator.items, point.jac, run_of[series], values, point.uncertainty.stderr, names,
        lower, upper,
        max_nfev=cfg.consistency.max_nfev,
        min_runs=cfg.consistency.min_runs,
        advance=advance,
    )
    widening = subsets.widen(names, values, ci, res, lower, upper, cfg.consistency.p_min)
    out = []
    for n, w in widening.items():
        if not w["widened"]:
            continue
        why = (f"widened by the spread of the {subsets.SPLITS[w['by']]} subsets "
               f"({w['spread']:.3g}, p = {w['p_value']:.2g})")
        identified = None
        if w["spread"] > abs(float(values[names.index(n)])) > 0:
            identified = False
            why += ": the subsets disagree by more than the value itself"
        out.append(Verdict(n, w["ci95"], "+subset-spread", identified, (why,)))
    return out, [s.record() for s in res], widening


def weight_verdicts(cfg, point: FitPoint, ci: dict, boundary_sd) -> tuple[list[Verdict], dict]:
    """Weight sensitivity: ``(verdicts, fit.trust.signal_weighting record)``."""
    names, objective, values = list(cfg.names), point.objective, point.values
    series, snames, _ = objective.resid.layout()
    groups = row_groups(objective.resid, series, snames)
    shifts = subsets.weight_shifts(
        point.jac, point.r, series, snames, point.uncertainty.tau, groups, names,
        extra_sd=np.asarray(boundary_sd),
    )
    z_max = subsets.bonferroni_z(len(groups), cfg.consistency.alpha)
    by_weight = subsets.widen_by_weights(
        names, values, ci, shifts, point.lower, point.upper, z_max
    )
    out = []
    for n, w in by_weight.items():
        if not w["widened"]:
            continue
        reasons = (f"its optimum moves by {w['shift']:.3g} (z = {w['z']:.3g}) when the "
                   f"weight of {w['by']}: widened by that",)
        # a material shift: its value depends on how the analysis weights the data, not
        # on the rig alone (a shift below stderr/3 widens the interval by under 6 % in
        # quadrature: the interval holds it already)
        material = w["shift"] > MATERIAL * point.uncertainty.stderr[names.index(n)]
        if material:
            reasons += ("it compensates a model error",)
        out.append(Verdict(n, w["ci95"], "+weight-sensitivity",
                           False if material else None, reasons))
    return out, {"shifts": shifts, "widening": by_weight, "z_max": z_max}


def flag_verdicts(cfg, point: FitPoint) -> list[Verdict]:
    """The flags of ``fit.flags`` (:func:`uncertainty.identifiability_flags`): a value the
    data do not pin down, or one correlated with another beyond ``corr_max``, is not
    identified."""
    names, values, uncertainty = list(cfg.names), point.values, point.uncertainty
    corr_max, rel_max = cfg.flags.corr_max, cfg.flags.rel_stderr_max
    out = []
    for f in identifiability_flags(
        names, values, uncertainty.stderr, uncertainty.correlation, rel_max, corr_max
    ):
        if f["reason"] in ("rel_stderr", "stderr_undefined"):
            out.append(Verdict(f["parameter"], identified=False, reasons=(
                f"its standard error is {f.get('rel_stderr', np.nan):.0%} of its value "
                f"(above fit.flags.rel_stderr_max = {rel_max:g}): the data do not pin it down",
            )))
    p = len(names)
    for i, n in enumerate(names):
        c = np.where(np.arange(p) == i, 0.0, np.nan_to_num(uncertainty.correlation[i]))
        j = int(np.argmax(np.abs(c)))
        if abs(c[j]) > corr_max:
            out.append(Verdict(n, identified=False, reasons=(
                f"correlated {c[j]:+.3f} with {names[j]}: the data constrain their "
                "combination, not each",
            )))
    return out


def holding_the_value(names: list[str], values: np.ndarray, ci: dict) -> list[Verdict]:
    """An interval holds its own estimate: a profile edge found at the value itself (a
    flat side, a bound) can come back a rounding below or above it."""
    out = []
    for n, v in zip(names, map(float, values), strict=True):
        lo, hi = ci[n]
        out.append(Verdict(n, (min(float(lo), v), max(float(hi), v))))
    return out


def _intervals(state: dict[str, Verdict]) -> dict[str, tuple[float, float]]:
    """The current interval of every parameter [its unit]."""
    return {n: v.ci for n, v in state.items()}


def _subset_groups(items) -> int:
    """Groups of at least two runs over both splits of the subset check."""
    return sum(
        len([g for g in subsets.group_runs(items, f).values() if len(g) >= 2])
        for f in subsets.SPLITS
    )


def assess(
    cfg, point: FitPoint, runs: TrustRuns, log_line: Callable[[str], None], quiet: bool = True
) -> Trust:
    """Stages 1-4 of this module's docstring; ``point.uncertainty.stderr`` is updated in
    place.

    Parameters
    ----------
    cfg : FitConfig
    point : FitPoint
        The fit at its optimum.
    runs : TrustRuns
        The fit's kept runs, their perturbed copies and the profiles' runs.
    log_line : callable
        Fit log, one line per call.
    quiet : bool
        No progress bar.
    """
    names = list(cfg.names)
    components = input_noise_and_convergence(runs.noise, runs.kept, point, log_line)
    state = wald_verdicts(names, point)
    groups = _subset_groups(runs.evaluator.items)
    do_prof = cfg.profile.enabled and runs.profile_runs
    do_cons = cfg.consistency.enabled and groups >= 2
    total = (1 + 4 * len(names) if do_prof else 0) + (groups if do_cons else 0)
    profiles, splits, widening, weighting = {}, [], {}, {}
    with progress_bar("eer fit: profiles and subset refits", total or None, quiet) as advance:
        if do_prof:
            firsts, profiles, nfev = profile_verdicts(cfg, point, runs, state, advance)
            state.update({v.name: v for v in firsts})
            log_line(
                f"profiles: {len(firsts)} parameters on {len(runs.profile_runs)} runs, "
                f"{nfev} evaluations"
            )
        if do_cons:
            amend, splits, widening = subset_verdicts(cfg, point, runs, _intervals(state), advance)
            state = fold_all(state, amend)
            log_line(f"subset consistency: {groups} group refits")
        if cfg.consistency.weights:
            amend, weighting = weight_verdicts(
                cfg, point, _intervals(state), components["boundary_noise"]
            )
            state = fold_all(state, amend)
    state = fold_all(state, flag_verdicts(cfg, point))
    state = fold_all(state, holding_the_value(names, point.values, _intervals(state)))
    trust = Trust(state, profiles, splits, widening, components, weighting)
    for line in trust.summary_lines():
        log_line(line)
    return trust
