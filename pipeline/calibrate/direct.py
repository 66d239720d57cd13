"""The fit rests on the direct identification: measured parameters enter it as measured.

Each parameter of ``fit.direct`` that ``identify.json`` measured (pooled over the fit's
own runs, :func:`pipeline.identify.identification.pooled`) is held at its measured
value and leaves the free list; its interval in params.json is the measurement's,
``value +- 1.96 stderr`` (source ``direct``). One measured outside its ``fit.free``
bounds is still held at the measurement (the data say so; the bounds are a prior).
A direct parameter the data could not measure stays free when ``fit.free`` lists it
(source ``fit``, marked with the reason), else it keeps the start set's value
(source ``held``). The fit never fails for a measurement missing.

Held, rather than a prior term: the measurements are at least as precise as what the
dynamic fit could add, so a prior would only add Jacobian columns; and a measured
parameter freed in the dynamic fit could move to absorb model error, which is what
the direct measurement is there to prevent.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from pipeline.identify.identification import pooled


def apply_direct(cfg, doc: dict, fit_ids, log=None):
    """``cfg`` with the direct parameters held at ``doc``'s values over ``fit_ids``.

    Parameters
    ----------
    cfg : FitConfig
    doc : dict
        identify.json's document.
    fit_ids : list of str
        The fit runs' ids (held-out runs stay out of the pooled values).
    log : callable or None
        Takes one line of the fit log.

    Returns
    -------
    FitConfig
        With ``held``, ``direct_values``, ``direct_missing``, ``direct_law`` set and the
        held names out of ``free``.
    """
    pool = pooled(doc, list(fit_ids))
    quantities = pool["quantities"]
    held, values, missing = {}, {}, {}
    for name in cfg.direct:
        q = quantities.get(name)
        if q is not None and q["stderr"] is not None:
            held[name] = float(q["value"])
            values[name] = dict(q)
        else:
            missing[name] = pool["not_measured"].get(name, "not measured by the data")
    # a free parameter that the identification measures starts there (the valves' dead
    # times: the model's delay is an effective one, so they stay free)
    free = [
        replace(p, value=min(max(float(quantities[p.name]["value"]), p.min), p.max))
        if p.name in quantities and p.value is None else p
        for p in cfg.free if p.name not in held
    ]
    if log:

        if held:
            log("held at the direct identification (fit runs): " + ", ".join(
                f"{n} = {v:.5g} +- {values[n]['stderr']:.2g} {values[n]['unit']}"
                for n, v in held.items()))
        for n, why in missing.items():
            fate = "fitted" if n in {p.name for p in free} else "held at the start set's value"
            log(f"not measured directly, {fate}: {n} ({why})")
        for run_id, why in pool["excluded_runs"].items():
            log(f"identification left out {run_id}: {why}")
    law = (pool.get("friction") or {}).get("law")
    return replace(
        cfg, free=free, held={**cfg.held, **held}, direct_values=values,
        direct_missing=missing,
        direct_law=None if law is None else {**law, "fixed": doc["model"]["law_fixed"]},
    )


def identification_for_fit(identify_dir, runs, runs_dir, fit_ids, base_set, log=None) -> dict:
    """identify.json of ``identify_dir``, checked against the fit's runs; where the
    folder has none, the identification is run here (and written there) and the log
    says so."""
    from pipeline.identify.record import check_runs, read_identify
    from pipeline.schema import IDENTIFY_FILE

    path = Path(identify_dir) / IDENTIFY_FILE
    if not path.exists():
        from pipeline.identify.cli import identify_folder

        if log:
            log(f"{path} not found: running the direct identification now")
        return identify_folder(runs_dir, identify_dir, base_set, runs=runs, quiet=True)
    doc = read_identify(identify_dir)
    check_runs(doc, path, fit_ids, runs_dir)
    return doc


#: parameters whose bounds and start scale with the cylinder, and the piston area they
#: scale with: dead volumes and port areas grow with the bore (the packaged bounds are
#: set for the reference cylinder of :data:`pipeline.ingest.meta.RIG_DEFAULTS`)
GEOMETRY_SCALED = {
    "V0_a": "a", "V0_b": "b", "A_sa": "a", "A_sb": "b", "A_ae": "a", "A_bo": "b",
}


def _areas(bore_mm: float, rod_mm: float) -> dict[str, float]:
    import math

    a = math.pi / 4.0 * (1e-3 * bore_mm) ** 2
    return {"a": a, "b": a - math.pi / 4.0 * (1e-3 * rod_mm) ** 2}


def scale_to_geometry(cfg, meta, base, log=None):
    """``cfg`` with the bounds (and the start set's start) of :data:`GEOMETRY_SCALED`
    scaled by the piston area of ``meta``'s cylinder over the reference cylinder's
    (``bore_mm``, ``rod_mm`` of the metadata; unchanged for the reference itself).

    Parameters
    ----------
    cfg : FitConfig
    meta : RunMeta
        A run of the campaign (every run of a campaign has one cylinder).
    base : ParameterSet
        The start set (its values start a parameter without a configured ``value``).
    log : callable or None
    """
    from pipeline.ingest.meta import RIG_DEFAULTS

    ref = _areas(RIG_DEFAULTS["bore_mm"], RIG_DEFAULTS["rod_mm"])
    own = _areas(float(meta.bore_mm), float(meta.rod_mm))
    factor = {k: own[k] / ref[k] for k in ref}
    if all(abs(f - 1.0) < 1e-9 for f in factor.values()):
        return cfg
    values = base.values()
    free = []
    for p in cfg.free:
        side = GEOMETRY_SCALED.get(p.name)
        if side is not None:
            f = factor[side]
            start = p.value if p.value is not None else values[p.name] * f
            p = replace(p, min=p.min * f, max=p.max * f, value=min(max(start, p.min * f),
                                                                    p.max * f))
        free.append(p)
    if log:
        log(f"cylinder {meta.bore_mm:g}/{meta.rod_mm:g} mm: bounds of "
            f"{', '.join(n for n in GEOMETRY_SCALED if n in cfg.names)} scaled by the piston "
            f"areas (x{factor['a']:.3g} side a, x{factor['b']:.3g} side b)")
    return replace(cfg, free=free)


def prepare_config(cfg, runs, holdout, identify_dir=None, runs_dir=None, log=None):
    """What ``eer fit`` applies to its configuration before fitting, in one place (the
    CLI, the benchmarks and the tests fit the same problem).

    The bounds scaled to the cylinder (:func:`scale_to_geometry`), then ``fit.direct``
    held at the identification (:func:`apply_direct`): identify.json of
    ``identify_dir`` checked against the runs of ``runs_dir``
    (:func:`identification_for_fit`), or, without ``identify_dir``, the identification
    of ``runs`` made here in memory.

    Returns
    -------
    (FitConfig, dict or None)
        The configuration and the identification document (None when ``fit.direct`` is
        empty and no folder was given).
    """
    from pipeline.identify.run_identify import identify_campaign
    from pipeline.model.params import ParameterSet

    base = ParameterSet.from_file_or_name(cfg.start_set)
    cfg = scale_to_geometry(cfg, runs[0].meta, base, log)
    fit_ids = [r.meta.run_id for r in runs if r.meta.run_id not in set(holdout or ())]
    doc = None
    if identify_dir is not None:
        doc = identification_for_fit(identify_dir, runs, runs_dir, fit_ids, cfg.start_set, log)
    elif cfg.direct:
        doc = identify_campaign(runs, base)
    if cfg.direct and doc is not None:
        cfg = apply_direct(cfg, doc, fit_ids, log)
    return cfg, doc
