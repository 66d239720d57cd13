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

import logging
import time

import numpy as np

from pipeline.calibrate.config import FitConfig
from pipeline.calibrate.evaluators import make_evaluator
from pipeline.calibrate.objective import Objective, fd_steps
from pipeline.calibrate.problem import Residuals, prepare_run, spread_subset
from pipeline.calibrate.stage import StageFit, run_stage, start_and_bounds
from pipeline.errors import FitError

_log = logging.getLogger(__name__)


#: the supply stage's result: a :class:`~pipeline.calibrate.stage.StageFit` whose
#: ``record`` is params.json's ``fit.supply_stage`` and ``fixed`` its ``set``
SupplyFit = StageFit


def fit_supply(
    fit_runs,
    rig_params,
    scfg: FitConfig,
    log_line=None,
    *,
    quiet: bool = True,
    scheduler=None,
    on_batch=None,
) -> StageFit:
    """Fit the supply-line parameters ``scfg.free`` on the runs' measured p_s.

    The stages of ``pipeline.calibrate.stage``: start and bounds, the fit (at most
    ``scfg.local.max_nfev`` evaluations), then the standard errors (ACF-ESS only: no
    run bootstrap, no lag limit) and the flags.

    Parameters
    ----------
    fit_runs : list of Run
        The fit runs (a spread subset of ``scfg.runs`` of them is used; 0 = all).
    rig_params : ParameterSet
        The rig stage's result; its values stay fixed.
    scfg : FitConfig
        The ``fit.supply_stage`` section (free parameters, signal p_s, ``fixed``:
        parameters set for this stage, e.g. ``regulator: 1``).
    log_line : callable, optional
        Progress messages (default: this module's logger, INFO).
    quiet : bool
        No progress bar.
    scheduler : str or None
        Dask scheduler address of the evaluator (None: the default, local workers).
    on_batch : callable or None
        ``on_batch(n)`` after every batch of ``n`` simulations (the fit's progress bar).

    Returns
    -------
    StageFit

    Raises
    ------
    FitError
        The model fails at the start, or the fit ends with non-finite values.
    """
    log_line = log_line or _log.info
    t0 = time.perf_counter()
    fixed = {k: float(v) for k, v in scfg.fixed.items()}
    base = rig_params.with_values(fixed) if fixed else rig_params
    start, lower, upper = start_and_bounds(scfg, base, "fit.supply_stage.free")
    sig = tuple(s.name for s in scfg.signals)
    items = [prepare_run(r, sig, scfg.decimate) for r in fit_runs]
    n_runs = scfg.runs
    if 0 < n_runs < len(items):
        items = [items[i] for i in spread_subset(items, n_runs)]
    res = Residuals(
        items, list(sig), [s.sigma for s in scfg.signals], [s.weight for s in scfg.signals]
    )
    with make_evaluator(
        items, base, scfg.names, scfg.solver.kwargs(), scfg.workers, scheduler=scheduler
    ) as evaluator:
        evaluator.on_batch = on_batch  # the fit's progress bar counts these simulations too
        objective = Objective(
            evaluator, res, range(len(items)), scfg.names, fd_steps(scfg, start), lower, upper
        )
        objective.label = "supply"
        objective.log = log_line
        r0 = objective.residual_at(start)
        if r0 is None:
            raise FitError(
                f"supply stage: the model fails at the start values: {objective.last_error}"
            )
        fit = run_stage(
            objective, scfg, start, lower, upper,
            max_nfev=scfg.local.max_nfev, bootstrap=0, seed=0, max_lag=None,
            title="eer fit: supply stage", quiet=quiet, label="supply stage: the ",
        )
        rms0 = res.rms_by_signal(objective.sims_at(start))
    for f in fit.flags:
        f["stage"] = "supply"
    fit.fixed = fixed
    fit.record = {
        "free": scfg.names,
        "set": fixed,
        "start": start.tolist(),
        "values": fit.values.tolist(),
        "stderr": list(fit.uncertainty.stderr),
        "stderr_method": "acf-ess",
        "correlation": {
            "names": scfg.names,
            "matrix": np.asarray(fit.uncertainty.correlation).tolist(),
        },
        "flags": fit.flags,
        "at_bound": fit.at_bound,
        "runs": [it.run_id for it in items],
        "signals": list(sig),
        "residual_rms_start": dict(zip(sig, map(float, rms0), strict=True)),
        "residual_rms": dict(zip(sig, map(float, fit.rms), strict=True)),
        "nfev": int(fit.out.nfev),
        "success": bool(fit.out.success),
        "message": str(fit.out.message),
        "time_s": time.perf_counter() - t0,
    }
    log_line(
        "supply stage: p_s RMS "
        + ", ".join(
            f"{s} {a:.4g} -> {b:.4g} Pa" for s, a, b in zip(sig, rms0, fit.rms, strict=True)
        )
    )
    return fit
