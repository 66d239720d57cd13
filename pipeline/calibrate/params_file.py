"""``params.json``: the fitted parameter set with its uncertainty and the fit's record.

The file is a model parameter set (``schema``, ``name``, ``parameters``; loadable by
``ParameterSet.load``) with more keys, see docs/contracts.md and docs/calibration.md.
Only a successful fit is written; a failed one raises ``FitError`` before anything
reaches the disk. This module is the writer; the one reader is
:func:`pipeline.fit_record.read_fit_record` (a typed ``FitRecord``).
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__, fp_env
from pipeline.atomic import write_text
from pipeline.errors import FitError
from pipeline.fit_record import read_fit_record  # noqa: F401  (the reader: pipeline.fit_record)
from pipeline.formatting import json_safe
from pipeline.schema import FIT_STATUS_OK as STATUS_OK

_log = logging.getLogger(__name__)


def params_document(result, cfg) -> dict[str, Any]:
    """Build the params.json structure from a ``FitResult`` and its ``FitConfig``."""
    if not getattr(result, "writable", result.success):
        raise FitError(f"refusing to write a parameter file for a failed fit: {result.message}")
    doc = result.params.to_dict()
    doc["name"] = "eer-fit"
    uncertainty = result.uncertainty
    params = doc.setdefault("parameters", {})
    free = {p.name: p for p in cfg.free}
    direct = getattr(cfg, "direct_values", {}) or {}
    missing = getattr(cfg, "direct_missing", {}) or {}
    for name, entry in params.items():
        if name in direct:
            entry.update(vary=False, **_direct_fields(direct[name]))
            continue
        if name not in free:
            entry.update(vary=False, source="held", ci95=[entry["value"], entry["value"]],
                         identified=False)
            entry.setdefault("stderr", None)
            entry["reason"] = (f"not measured directly ({missing[name]}); held at the start "
                               "set's value" if name in missing
                               else "held at the start set's value (not fitted, not measured)")
            continue
        i = result.names.index(name)
        entry.update(
            value=float(result.values[i]),
            vary=True,
            min=free[name].min,
            max=free[name].max,
            start=float(result.start[i]),
            stderr=uncertainty.stderr[i],
            stderr_method=uncertainty.stderr_method[i],
            stderr_naive=uncertainty.stderr_naive[i],
            stderr_ess=uncertainty.stderr_ess[i],
            stderr_bootstrap=(
                None if uncertainty.stderr_bootstrap is None
                else uncertainty.stderr_bootstrap[i]
            ),
            at_bound=bool(result.at_bound[i]),
            provenance=f"eer fit {__version__} on {len(result.runs_fit)} runs",
            source="fit",
            **_trust_fields(result, name),
        )
        if name in missing:
            entry["reason"] = f"not measured directly ({missing[name]}), fitted; " + str(
                entry.get("reason", ""))
    sup = getattr(result, "supply", None)
    if sup is not None:
        sfree = {p.name: p for p in cfg.supply_stage.free}
        for name, value in sup.fixed.items():
            params[name].update(value=float(value), provenance="eer fit: supply_stage.set",
                                source="held", ci95=[float(value), float(value)],
                                identified=False, reason="set for the supply stage")
        for i, name in enumerate(sup.names):
            params[name].update(
                value=float(sup.values[i]),
                vary=True,
                min=sfree[name].min,
                max=sfree[name].max,
                start=float(sup.record["start"][i]),
                stderr=float(sup.stderr[i]),
                stderr_method="acf-ess",
                stage="supply",
                at_bound=bool(sup.record["at_bound"][i]),
                **_wald_fields(
                    float(sup.values[i]), float(sup.stderr[i]), sfree[name],
                    bool(sup.record["at_bound"][i]),
                    [f for f in sup.flags if f.get("parameter") == name],
                ),
                provenance=f"eer fit {__version__} supply stage on {len(sup.record['runs'])} runs",
                source="fit",
            )
    doc["fit"] = {
        **result.stats,
        "status": result.stats.get("status", STATUS_OK),
        "free": result.names,
        "signal_scale": result.scales,
        "residual_model": residual_model(result, cfg),
        "tau_median": float(np.median(list(uncertainty.tau.values()))) if uncertainty.tau else None,
        "autocorr_time": uncertainty.tau,
        "stderr_note": (
            "stderr = max(acf-ess, run-bootstrap) per parameter; acf-ess divides each "
            "residual series' information by its integrated autocorrelation time; "
            "run-bootstrap is a linearised bootstrap over runs (one Gauss-Newton step)"
        ),
        "jacobian_check": result.jacobian_check,
        "timings_s": dict(getattr(result, "timings", {}) or {}),
        "multistart": result.multistart,
        # the floating-point paths of this fit (pipeline.fp_env): pinned or the machine's
        "fp_environment": fp_env.record(),
    }
    trust = getattr(result, "trust", None)
    if trust is not None:
        doc["fit"]["trust"] = trust.record()
        doc["fit"]["trust_summary"] = trust.summary_lines()
    doc["correlation"] = {"names": result.names, "matrix": uncertainty.correlation}
    law = getattr(cfg, "direct_law", None)
    if law is not None and {"f_s", "f_c", "beta", "mu"} <= set(direct):
        doc["friction_curve"] = friction_curve_of_law(law)
    else:
        doc["friction_curve"] = friction_curve_of_fit(result)
    doc["direct"] = {"held": sorted(direct), "not_measured": dict(missing)}
    doc["flags"] = result.flags
    doc["runs"] = {
        "fit": result.runs_fit,
        "holdout": result.runs_holdout,
        "failed": list(result.failed_runs),
    }
    doc["failed_runs"] = list(result.failed_runs)
    doc["config"] = cfg.raw
    doc["software_version"] = __version__
    return json_safe(doc)


def _direct_fields(q: dict) -> dict[str, Any]:
    """A parameter held at its direct measurement: value, stderr, a normal 95 % interval."""
    v, se = float(q["value"]), float(q["stderr"])
    return {
        "value": v,
        "stderr": se,
        "stderr_method": "direct (identify.json)",
        "ci95": [v - 1.959963984540054 * se, v + 1.959963984540054 * se],
        "ci_method": "direct measurement, normal",
        "identified": bool(math.isfinite(se) and se > 0),
        "source": "direct",
        "reason": f"measured directly on {q['n_runs']} fit runs (runs 16-84 %: "
                  f"{q['p16']:.4g} to {q['p84']:.4g} {q['unit']})",
        "direct": dict(q),
        "provenance": f"eer identify {__version__}, held by eer fit",
    }


def friction_curve_of_law(law: dict) -> list[dict[str, Any]]:
    """``friction_curve`` rows of the friction law held at its direct identification:
    the law and its 95 % band from the map fit's covariance
    (:func:`pipeline.identify.friction_law.law_band`)."""
    from pipeline.calibrate.friction_curve import CURVE_SPEEDS
    from pipeline.identify.friction_law import law_band

    return law_band(CURVE_SPEEDS, law, law["fixed"])


def residual_model(result, cfg) -> dict[str, Any]:
    """``fit.residual_model``: how the rig fit's residuals were built, so that another
    step can form the same information matrix (``eer next``).

    ``signals``: per residual signal its sensor accuracy ``sigma`` and final ``scale``
    [signal unit] and ``weight`` [-] (residual = weight (sim - meas) / scale);
    ``decimate``: every that many 1 kHz samples entered; ``tau``: per signal the median
    over the fit runs of the residuals' integrated autocorrelation time [decimated
    samples]; ``s2``: the residual variance the covariance is scaled by (``redchi``)
    [-]; ``fd``: the forward-difference ``rel_step`` and ``abs_floor``, ``steps`` the
    steps the Jacobian check left per free parameter [its unit]; ``solver``: the
    replay's tolerances; ``supply``: ``measured`` or ``model`` during the replay.
    """
    uncertainty = result.uncertainty
    steps = [float(h) for h in (result.jacobian_check or {}).get("steps_used") or []]
    by_signal: dict[str, list[float]] = {}
    for key, tau in (uncertainty.tau or {}).items():
        by_signal.setdefault(key.rsplit(":", 1)[-1], []).append(float(tau))
    return {
        "signals": {
            s.name: {
                "sigma": float(s.sigma),
                "scale": float(result.scales.get(s.name, s.sigma)),
                "weight": float(s.weight),
            }
            for s in cfg.signals
        },
        "decimate": int(cfg.decimate),
        "tau": {k: float(np.median(v)) for k, v in by_signal.items()},
        "s2": float(result.stats.get("redchi", 1.0)),
        "fd": {"rel_step": float(cfg.fd.rel_step), "abs_floor": float(cfg.fd.abs_floor)},
        "steps": dict(zip(result.names, steps, strict=True)) if len(steps) == len(result.names)
        else {},
        "solver": dict(cfg.solver.kwargs()),
        "supply": str(cfg.supply),
    }


def _trust_fields(result, name: str) -> dict[str, Any]:
    """``ci95``, ``ci_method``, ``identified`` and ``reason`` of a fitted rig parameter."""
    trust = getattr(result, "trust", None)
    if trust is None:
        return {}
    return {
        "ci95": list(trust.ci95[name]),
        "ci_method": trust.ci_method[name],
        "identified": bool(trust.identified[name]),
        "reason": trust.reason[name],
    }


def _wald_fields(value: float, se: float, free, at_bound: bool, flags: list) -> dict[str, Any]:
    """The same fields for a supply-stage parameter: a Wald interval +-1.96 stderr within
    the bounds; not identified at a bound, without a finite stderr, or flagged."""
    if not math.isfinite(se):
        lo, hi = free.min, free.max
    else:
        lo, hi = max(value - 1.96 * se, free.min), min(value + 1.96 * se, free.max)
    why = []
    if at_bound:
        why.append(f"the fitted value sits at its bound ({value:.6g})")
    if not math.isfinite(se):
        why.append("no standard error: the data do not constrain it")
    for f in flags:
        if f.get("reason") == "rel_stderr":
            why.append(f"relative standard error {f['rel_stderr']:.2g}")
    return {
        "ci95": [lo, hi],
        "ci_method": "wald (supply stage)",
        "identified": not why,
        "reason": "; ".join(why) or "Wald interval of the supply stage",
    }
def friction_curve_of_fit(result) -> list[dict[str, Any]]:
    """``friction_curve`` rows of a fit: |F_f| at 0.02-0.5 m/s with the 95 % band from the
    fit's intervals and correlations (:mod:`pipeline.calibrate.friction_curve`), widened
    to cover the measured friction map where the trust stage found the curve contradicted
    by it (:func:`pipeline.calibrate.direct_checks.widen_curve`)."""
    from pipeline.calibrate.direct_checks import widen_curve
    from pipeline.calibrate.friction_curve import covariance_from_stderr, friction_curve

    cov = covariance_from_stderr(interval_sigma(result), result.uncertainty.correlation)
    rows = friction_curve(dict(result.params.values()), result.names, cov)
    trust = getattr(result, "trust", None)
    return widen_curve(rows, None if trust is None else trust.friction_map)


def interval_sigma(result) -> np.ndarray:
    """Per free parameter the larger of ``stderr`` and the half-width of its ``ci95`` over
    1.96 [parameter units] (:func:`pipeline.calibrate.direct_checks.curve_sigma`)."""
    from pipeline.calibrate.direct_checks import curve_sigma

    trust = getattr(result, "trust", None)
    if trust is None:
        return np.asarray(result.uncertainty.stderr, dtype=float).copy()
    return curve_sigma(result.names, result.uncertainty.stderr, trust.ci95)


def write_params(path: str | Path, result, cfg) -> dict[str, Any]:
    """Write params.json atomically; return the document."""
    doc = params_document(result, cfg)
    write_text(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return doc
