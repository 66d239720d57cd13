"""Second fit stage: the supply line (regulator and receiver) on the measured p_s.

The rig stage replays the measured supply pressure as a boundary condition, so the
regulator's errors do not leak into the valve areas, heat transfer and friction. Predict
mode needs a supply model, though: the bench controller compares p_s - p_t with the
critical pressure, so the supply's droop during a stroke moves the cycle on which the
tank counts as full. This stage fits the regulator model (``regulator: 1``, see
``pipeline.model.physics.regulator_flows``) with the rig parameters held at their
fitted values: replay of the logged valves, the modelled supply line, residual p_s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipeline.calibrate import adapter, uncertainty
from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.objective import Objective, fd_steps, minimize
from pipeline.calibrate.problem import Residuals, prepare_run, spread_subset
from pipeline.errors import FitError


@dataclass
class SupplyFit:
    """Outcome of :func:`fit_supply`: values, ESS standard errors and the fit's record."""

    names: list[str]
    values: np.ndarray
    stderr: np.ndarray
    fixed: dict[str, float]
    record: dict
    flags: list[dict]


def fit_supply(fit_runs, rig_params, scfg: FitConfig, say=None) -> SupplyFit:
    """Fit the supply-line parameters ``scfg.free`` on the runs' measured p_s.

    Parameters
    ----------
    fit_runs : list of Run
        The fit runs (a spread subset of ``scfg.runs`` of them is used).
    rig_params : ParameterSet
        The rig stage's result; its values stay fixed.
    scfg : FitConfig
        The ``fit.supply_stage`` section (free parameters, signal p_s, ``set``:
        parameters fixed for this stage, e.g. ``regulator: 1``).
    say : callable, optional
        Progress messages.

    Returns
    -------
    SupplyFit

    Raises
    ------
    FitError
        The model fails at the start, or the fit ends with non-finite values.
    """
    from pipeline.calibrate.evaluators import make_evaluator

    t0 = time.perf_counter()
    fixed = {k: float(v) for k, v in scfg.fixed.items()}
    base = adapter.with_values(rig_params, fixed) if fixed else rig_params
    vals = adapter.parameter_values(base)
    start = np.array([p.value if p.value is not None else vals[p.name] for p in scfg.free])
    lower = np.array([p.min for p in scfg.free])
    upper = np.array([p.max for p in scfg.free])
    start = np.clip(start, lower, upper)
    sig = tuple(s.name for s in scfg.signals)
    items = [prepare_run(r, sig, scfg.decimate) for r in fit_runs]
    n_runs = scfg.runs
    if 0 < n_runs < len(items):
        items = [items[i] for i in spread_subset(items, n_runs)]
    res = Residuals(
        items, list(sig), [s.sigma for s in scfg.signals], [s.weight for s in scfg.signals]
    )
    with make_evaluator(items, base, scfg.names, scfg.solver.kwargs(), scfg.workers) as ev:
        obj = Objective(ev, res, range(len(items)), scfg.names, fd_steps(scfg, start), lower, upper)
        obj.label = "supply"
        obj.log = say
        r0 = obj.residual_at(start)
        if r0 is None:
            raise FitError(f"supply stage: the model fails at the start values: {obj.last_error}")
        out = minimize(obj, scfg, start, scfg.local.max_nfev)
        values = np.array([out.params[n].value for n in scfg.names])
        r = obj.residual_at(values)
        if r is None or not np.all(np.isfinite(values)):
            raise FitError(f"supply stage: the model fails at the fitted values: {obj.last_error}")
        jac = obj.jacobian_at(values)
        series, snames, run_of = res.layout()
        unc = uncertainty.estimate(jac, r, series, snames, run_of, n_bootstrap=0)
        rms = res.rms_by_signal(obj.sims_at(values))
        rms0 = res.rms_by_signal(obj.sims_at(start))
    at_bound, flags = uncertainty.flags_of_fit(scfg.names, values, lower, upper, unc, scfg.flags)
    for f in flags:
        f["stage"] = "supply"
    record = {
        "free": scfg.names,
        "set": fixed,
        "start": start.tolist(),
        "values": values.tolist(),
        "stderr": list(unc.stderr),
        "stderr_method": "acf-ess",
        "correlation": {"names": scfg.names, "matrix": np.asarray(unc.correlation).tolist()},
        "flags": flags,
        "at_bound": at_bound,
        "runs": [it.run_id for it in items],
        "signals": list(sig),
        "residual_rms_start": dict(zip(sig, map(float, rms0), strict=True)),
        "residual_rms": dict(zip(sig, map(float, rms), strict=True)),
        "nfev": int(out.nfev),
        "success": bool(out.success),
        "message": str(out.message),
        "time_s": time.perf_counter() - t0,
    }
    if say:
        say(
            "supply stage: p_s RMS "
            + ", ".join(
                f"{s} {a:.4g} -> {b:.4g} Pa" for s, a, b in zip(sig, rms0, rms, strict=True)
            )
        )
    return SupplyFit(
        list(scfg.names), values, np.asarray(unc.stderr, dtype=float), fixed, record, flags
    )
