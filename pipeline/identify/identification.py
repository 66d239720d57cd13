"""The direct identification of a campaign: what the logged data measure alone.

:func:`identify` measures, run by run and with no model fit,

- the pressure gains g_pa, g_pb and the readings' zero offset at the settled end stops
  (:mod:`pipeline.identify.end_stops`; pooled exactly over any set of runs from each
  run's normal equations);
- the load mass and the piston/rod mass m_p from the free motion;
- the pressure sensors' lag behind the force sensor (pooled exactly likewise);
- the friction map per direction (:mod:`pipeline.identify.friction_map`, read with the
  campaign's end-stop gains, lag and m_p), and the model's friction law fitted to it
  (:mod:`pipeline.identify.friction_law`), its break-away force bounded below by the
  stall holds (:mod:`pipeline.identify.stall_holds`);
- the tank's heat transfer h_t from its closed-volume cooling
  (:mod:`pipeline.identify.tank_cooling`).

The document keeps every run's values, so that :func:`pooled` gives the campaign's
values over any subset of its runs (the fit pools over its own fit runs only, so that
held-out runs stay out of it). What could not be measured is named in
``not_measured`` with the reason, and runs left out in ``excluded_runs``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

import numpy as np
import pandas as pd

from pipeline import sensors
from pipeline.identify import (
    break_away,
    end_stops,
    friction_law,
    friction_map,
    stall_holds,
    tank_cooling,
    valve_delays,
)
from pipeline.identify.quantities import Quantity, pool

#: Schema tag of identify.json.
SCHEMA = "eer-identify/1"
#: The parameters of the model that the identification measures (``parameters``).
MODEL_PARAMETERS = ("g_pa", "g_pb", "m_p", "h_t", *friction_law.LAW_PARAMETERS, "d_v2", "d_v3")
#: Their units.
UNITS = {
    "g_pa": "-", "g_pb": "-", "stop_offset_n": "N", "m_p": "kg", "load_mass_kg": "kg",
    "lag_s": "s", "h_t": "W/(m^2 K)", "d_v2": "s", "d_v3": "s", **friction_law.LAW_UNITS,
}
#: a per-run friction bin needs this many samples (the map's own minimum)
MIN_BIN_SAMPLES = friction_map.MIN_SAMPLES
#: samples per independent friction sample (the Savitzky-Golay window correlates them)
BIN_CORRELATION = 31


def _stop_normal(run) -> dict:
    """The run's end-stop least-squares normal equations (X^T X, X^T y, y^T y, n)."""
    pa, pb, force, _ret, _ext = end_stops.stop_samples(run)
    design = np.column_stack([pa, -pb, np.ones(pa.size)])
    return {"xtx": (design.T @ design).tolist(), "xty": (design.T @ force).tolist(),
            "yty": float(force @ force), "n": int(pa.size),
            "abs_force_n": float(np.median(np.abs(force)))}


def _solve_stops(parts: Sequence[Mapping]) -> dict | None:
    """Gains and offset from summed normal equations (:func:`end_stops._stop_fit` on the
    union of the runs' samples, exactly)."""
    if not parts:
        return None
    xtx = sum(np.asarray(p["xtx"]) for p in parts)
    xty = sum(np.asarray(p["xty"]) for p in parts)
    yty = sum(p["yty"] for p in parts)
    n = sum(p["n"] for p in parts)
    coef = np.linalg.solve(xtx, xty)
    sse = max(float(yty - 2 * coef @ xty + coef @ xtx @ coef), 0.0)
    cov = np.linalg.inv(xtx) * sse / max(n - 3, 1)
    gains = 1.0 / coef[:2] - 1.0
    se = np.sqrt(np.diag(cov))[:2] / coef[:2] ** 2
    return {"g_pa": float(gains[0]), "g_pb": float(gains[1]), "se_g_pa": float(se[0]),
            "se_g_pb": float(se[1]), "stop_offset_n": float(coef[2]),
            "se_stop_offset_n": float(math.sqrt(cov[2, 2])), "n": int(n), "n_runs": len(parts)}


def _first_pass(run, kappa: float, k_st: float) -> tuple[dict, dict[str, str]]:
    """What a run measures alone: gains (with normal equations), masses, h_t."""
    rec: dict = {"run_id": run.meta.run_id}
    why: dict[str, str] = {}
    try:
        g = end_stops.end_stop_gains(run)
        rec["stops"] = {**_stop_normal(run), **{k: g[k] for k in (
            "g_pa", "g_pb", "se_g_pa", "se_g_pb", "stop_offset_n", "se_stop_offset_n")}}
        try:
            m = end_stops.motion_inertia(run, g["g_pa"], g["g_pb"], g["stop_offset_n"])
            rec["m_p"] = (m["m_p_kg"], m["se_m_p_kg"])
            rec["load_mass_kg"] = (m["load_mass_kg"], m["se_load_mass_kg"])
        except ValueError as exc:
            why["masses"] = str(exc)
    except ValueError as exc:
        why["gains"] = str(exc)
    h = tank_cooling.tank_h(run, kappa, k_st)
    if h is None:
        why["h_t"] = f"{run.meta.run_id}: no closed-tank phase of at least " \
                     f"{tank_cooling.MIN_PHASE_S} s after a recovery stroke"
    else:
        rec["h_t"] = (h["h_t"], h["se_h_t"])
        rec["h_t_phases"] = h["n_phases"]
    return rec, why


def end_stop_correction(gains: Mapping, rel_force: float, spread: Mapping,
                        m_p: tuple[float, float] | None, lag: Mapping | None) -> dict:
    """The end-stop correction of the friction map and the stall holds.

    Parameters
    ----------
    gains : mapping
        ``g_pa``, ``g_pb``, ``se_g_pa``, ``se_g_pb`` [-] and ``stop_offset_n`` [N] of the
        pooled end-stop fit.
    rel_force : float
        The force sensor's accuracy over the median stop force [-].
    spread : mapping
        ``g_pa``, ``g_pb``: the half 16-84 % spread of the runs' own gains [-].
    m_p : (float, float) or None
        The piston mass and its standard uncertainty [kg] (None: 0).
    lag : mapping or None
        ``lag_s``, ``se_lag_s`` [s] (None: no lag).

    Returns
    -------
    dict
        Gains, offset, m_p and lag with their standard uncertainties; a gain's is its
        runs' spread, ``rel_force`` and the fit's error in quadrature.
    """
    return {
        "g_pa": gains["g_pa"], "g_pb": gains["g_pb"], "stop_offset_n": gains["stop_offset_n"],
        "se_g_pa": math.hypot(spread["g_pa"], rel_force, gains["se_g_pa"]),
        "se_g_pb": math.hypot(spread["g_pb"], rel_force, gains["se_g_pb"]),
        "m_p": m_p[0] if m_p else 0.0, "se_m_p": m_p[1] if m_p else 0.0,
        "lag_s": (lag or {}).get("lag_s", 0.0), "se_lag_s": (lag or {}).get("se_lag_s", 0.0),
    }


def _lag_sums(run, gains) -> dict | None:
    try:
        resid, rate = end_stops.lag_samples(run, gains)
    except ValueError:
        return None
    if resid.size < 10 or not np.any(rate):
        return None
    return {"rr": float(rate @ rate), "re": float(rate @ resid), "ee": float(resid @ resid),
            "n": int(resid.size)}


#: the parts of the map's pressure correction, with the step of each bin's sensitivity
SENSITIVITIES = {"g_pa": 1e-3, "g_pb": 1e-3, "m_p": 0.05, "stop_offset_n": 1.0, "lag_s": 1e-4}


def _bins_at(run, corr: Mapping) -> pd.DataFrame:
    samples = friction_map.friction_samples(
        run, corr["g_pa"], corr["g_pb"], corr["m_p"], corr["se_g_pa"], corr["se_g_pb"],
        corr["se_m_p"], corr["stop_offset_n"], corr["lag_s"], corr["se_lag_s"],
    )
    return friction_map.bin_samples(samples) if len(samples) else pd.DataFrame()


def _run_bins(run, corr: Mapping) -> list[dict]:
    """The run's friction-map bins read with ``corr``, each with its force's sensitivity
    ``d_<name>`` [N per unit] to every part of the correction (:data:`SENSITIVITIES`,
    forward differences; the bins' samples do not move, only their forces)."""
    b = _bins_at(run, corr)
    if not len(b):
        return []
    cols = ["direction", "v_m_s", "v_median_m_s", "force_n", "p16_n", "p84_n", "sys_n", "n"]
    b = b[cols].copy()
    for name, h in SENSITIVITIES.items():
        moved = _bins_at(run, {**corr, name: corr[name] + h})
        b[f"d_{name}"] = (moved["force_n"].to_numpy() - b["force_n"].to_numpy()) / h
    return b.to_dict("records")


def identify(runs, kappa: float, k_st: float, law_fixed: Mapping[str, float],
             law_start: Mapping[str, float], progress: Iterable | None = None) -> dict:
    """The identification document of ``runs`` (``identify.json`` without its file hashes).

    Parameters
    ----------
    runs : list of Run
        The campaign (SI tables, absolute pressures).
    kappa : float
        Ratio of specific heats [-] (the model's, for h_t).
    k_st : float
        Tank wall-area factor [-] (S_t = k_St V_t^(2/3), the model's, for h_t).
    law_fixed, law_start : mapping
        The friction law's fixed ``delta``, ``u_e`` and the start values of
        :data:`friction_law.LAW_PARAMETERS` (the start set's) [SI].
    progress : iterable or None
        A wrapper of ``runs`` that shows progress (e.g. ``pipeline.progress.track``).

    Returns
    -------
    dict
        ``schema``, ``run_ids``, ``per_run`` (run id -> its measurements), ``failed``
        (run id -> reasons), ``model`` (``kappa``, ``k_St``, ``law_fixed``,
        ``law_start``) and the pooled values of every run (:func:`pooled`).
    """
    runs = list(runs)
    per_run, failed = {}, {}
    for run in progress if progress is not None else runs:
        rec, why = _first_pass(run, kappa, k_st)
        per_run[run.meta.run_id] = rec
        if why:
            failed[run.meta.run_id] = why
    doc = {"schema": SCHEMA, "run_ids": [r.meta.run_id for r in runs], "per_run": per_run,
           "failed": failed,
           "model": {"kappa": kappa, "k_St": k_st, "law_fixed": dict(law_fixed),
                     "law_start": dict(law_start)}}
    gains = pooled(doc, doc["run_ids"], stage="first")["correction"]
    measured = [r for r in runs if gains is not None and "stops" in per_run[r.meta.run_id]]
    for run in measured:  # the lag needs the gains only
        per_run[run.meta.run_id]["lag"] = _lag_sums(run, gains)
    # the map's correction with the pooled lag (and its error) that the runs now give
    corr = pooled(doc, doc["run_ids"], stage="first")["correction"]
    for run in measured:
        rec = per_run[run.meta.run_id]
        rec["friction_bins"] = _run_bins(run, corr)
        f_break = break_away.run_break_away(run, corr)
        if f_break is not None:
            rec["f_break"] = f_break
        holds = stall_holds.campaign_holds([run], corr)
        rec["stall_holds"] = holds.to_dict("records")
    lag = _lag_quantity(list(per_run.values()))  # the dead times less the sensors' lag
    for run in runs:
        for name, pair in valve_delays.run_dead_times(run, lag.value if lag else 0.0).items():
            per_run[run.meta.run_id][name] = pair
    doc["correction"] = corr
    doc.update({k: v for k, v in pooled(doc, doc["run_ids"]).items() if k != "correction"})
    return doc


def _pooled_bins(recs: Sequence[Mapping]) -> pd.DataFrame:
    rows = [dict(b, run_id=r["run_id"]) for r in recs for b in r.get("friction_bins") or []]
    if not rows:
        return pd.DataFrame(columns=["direction", "v_m_s", "force_n", "se_n", "sys_n", "n",
                                     "n_runs"])
    frame = pd.DataFrame(rows)
    out = []
    for (direction, v), g in frame.groupby(["direction", "v_m_s"], sort=True):
        n = g["n"].to_numpy(float)
        f = g["force_n"].to_numpy(float)
        half = 0.5 * (g["p84_n"] - g["p16_n"]).to_numpy(float)
        mean = float(np.sum(n * f) / np.sum(n))
        within = float(np.sqrt(np.sum((n * half / np.sqrt(np.maximum(n / BIN_CORRELATION, 1.0)))
                                      ** 2)) / np.sum(n))
        se = within
        if len(g) > 1:
            se = max(se, float(np.std(f, ddof=1) / math.sqrt(len(g))))
        row = {"direction": direction, "v_m_s": float(np.sum(n * g["v_median_m_s"]) /
               np.sum(n)), "v_bin_m_s": float(v), "force_n": mean, "se_n": se,
               "sys_n": float(np.median(g["sys_n"])), "n": int(n.sum()), "n_runs": len(g)}
        for name in SENSITIVITIES:
            if f"d_{name}" in g:
                row[f"d_{name}"] = float(np.sum(n * g[f"d_{name}"]) / np.sum(n))
        out.append(row)
    return pd.DataFrame(out)



def _quantity_of(recs, key: str, unit: str, excluded: dict) -> Quantity | None:
    q, ex = pool({r["run_id"]: tuple(r[key]) for r in recs if key in r}, unit)
    for run_id, reason in ex.items():
        excluded.setdefault(run_id, []).append(f"{key}: {reason}")
    return q


def _gain_quantities(recs, solved, excluded) -> dict[str, Quantity]:
    out = {}
    for g in ("g_pa", "g_pb", "stop_offset_n"):
        per = {r["run_id"]: (r["stops"][g], r["stops"][f"se_{g}"]) for r in recs}
        _q_runs, _ = pool(per, UNITS[g])
        vals = [p[0] for p in per.values()]
        p16, p84 = np.percentile(vals, 16), np.percentile(vals, 84)
        # the runs' scatter as well as the pooled fit's error (neighbouring stop samples
        # are correlated: the runs' values scatter more than their own errors say)
        se = math.hypot(solved[f"se_{g}"], 0.5 * (p84 - p16) / math.sqrt(len(vals)))
        if g != "stop_offset_n":  # and the force sensor's own gain accuracy
            rel_force = sensors.FORCE.accuracy / float(np.median(
                [r["stops"]["abs_force_n"] for r in recs]))
            se = math.hypot(se, rel_force)
        out[g] = Quantity(solved[g], float(se), float(p16), float(p84), len(vals), UNITS[g])
    return out


def _lag_quantity(recs) -> Quantity | None:
    parts = [r["lag"] for r in recs if r.get("lag")]
    if not parts:
        return None
    rr = sum(p["rr"] for p in parts)
    re = sum(p["re"] for p in parts)
    ee = sum(p["ee"] for p in parts)
    n = sum(p["n"] for p in parts)
    lag = re / rr
    se_ls = math.sqrt(max(ee - 2 * lag * re + lag * lag * rr, 0.0) / max(n - 1, 1) / rr)
    own = [p["re"] / p["rr"] for p in parts]
    p16, p84 = (float(np.percentile(own, q)) for q in (16, 84))
    return Quantity(lag, math.hypot(se_ls, 0.5 * (p84 - p16)), p16, p84, len(parts), "s")


def pooled(doc: Mapping, run_ids: Sequence[str], stage: str = "all") -> dict:
    """The campaign's measured values over ``run_ids`` (a subset of ``doc``'s runs).

    Returns
    -------
    dict
        ``quantities`` (name -> :class:`Quantity` as a dict), ``friction`` (the pooled
        bins, the law and the stall-hold bound), ``not_measured`` (name -> reason),
        ``excluded_runs`` (run id -> reason), ``correction`` (the end-stop correction
        of the map: gains, offset, m_p, lag and their uncertainties; None without
        stops), ``pooled_over`` (the run ids).
    """
    recs = [doc["per_run"][k] for k in run_ids if k in doc["per_run"]]
    excluded: dict[str, list[str]] = {}
    q: dict[str, Quantity] = {}
    not_measured: dict[str, str] = {}
    with_stops = [r for r in recs if "stops" in r]
    solved = _solve_stops([r["stops"] for r in with_stops])
    if solved is None:
        for g in ("g_pa", "g_pb", "stop_offset_n"):
            not_measured[g] = "no run has a force channel with settled samples at both end stops"
    else:
        q.update(_gain_quantities(with_stops, solved, excluded))
    why_not = {
        "h_t": "no closed-tank phase after a recovery stroke in any run",
        "d_v2": "no Val2 switch-on followed by a rise of p_a",
        "d_v3": "no Val3 switch-on followed by a rise of p_b",
    }
    for key in ("m_p", "load_mass_kg", "h_t", "d_v2", "d_v3"):
        if stage == "first" and key in ("d_v2", "d_v3"):
            continue
        got = _quantity_of(recs, key, UNITS[key], excluded)
        if got is not None and key in ("d_v2", "d_v3"):
            got = replace(got, stderr=math.hypot(got.stderr, valve_delays.SYSTEMATIC_S))
        if got is None:
            not_measured[key] = why_not.get(
                key, "no run has a force channel with enough free-motion samples")
        else:
            q[key] = got

    lag = _lag_quantity(recs)
    corr = None
    if solved is not None:
        spread = {g: 0.5 * (q[g].p84 - q[g].p16) for g in ("g_pa", "g_pb")}
        rel = sensors.FORCE.accuracy / float(np.median([r["stops"]["abs_force_n"]
                                                        for r in with_stops]))
        lag_d = {"lag_s": lag.value, "se_lag_s": lag.stderr} if lag else None
        m_p = (q["m_p"].value, q["m_p"].stderr) if "m_p" in q else None
        corr = end_stop_correction(solved, rel, spread, m_p, lag_d)
    out = {"correction": corr, "pooled_over": list(run_ids)}
    if stage == "first":
        return out
    if lag is None:
        not_measured["lag_s"] = "no settled end-stop samples with a pressure rate"
    else:
        q["lag_s"] = lag
    fric = _friction(doc, recs, q, not_measured, corr, excluded)

    out.update({
        "quantities": {k: v.as_dict() for k, v in q.items()},
        "friction": fric,
        "not_measured": not_measured,
        "excluded_runs": {k: "; ".join(v) for k, v in excluded.items()},
    })
    return out


def _break_away_quantity(recs, corr, excluded) -> Quantity | None:
    """The break-away force pooled over the runs, with the correction's systematic part
    (the gains' and the offset's errors on the pneumatic force at departure) added in
    quadrature: no average over runs removes it."""
    got = _quantity_of(recs, "f_break", "N", excluded)
    if got is None or corr is None:
        return got
    sys_n = math.hypot(sensors.FORCE.accuracy, got.value * max(corr["se_g_pa"], corr["se_g_pb"]))
    return replace(got, stderr=math.hypot(got.stderr, sys_n))


def _friction(doc, recs, q, not_measured, corr, excluded) -> dict:
    bins = _pooled_bins(recs)
    holds = [h for r in recs for h in r.get("stall_holds") or []]
    bound = stall_holds.bound(pd.DataFrame(holds)) if holds else None
    model = doc["model"]
    sens = None
    if corr is not None and all(f"d_{k}" in bins for k in SENSITIVITIES):
        se = {**{k: corr.get(f"se_{k}", 0.0) for k in SENSITIVITIES},
              "stop_offset_n": q["stop_offset_n"].stderr if "stop_offset_n" in q else 0.0}
        sens = {"matrix": bins[[f"d_{k}" for k in SENSITIVITIES]].to_numpy(float),
                "stderr": np.array([se[k] for k in SENSITIVITIES])}
    free = friction_law.free_parameters(bins, model["law_start"])
    start = dict(model["law_start"])
    f_break = _break_away_quantity(recs, corr, excluded)
    if f_break is not None:  # measured at the stroke starts: the law's drop then gives u_s
        start["f_s"] = f_break.value
        free = tuple(n for n in free if n != "f_s") + (("u_s",) if "f_s" in free else ())
    for n in set(friction_law.LAW_FREE) - set(free) - ({"f_s"} if f_break else set()):
        not_measured[n] = friction_law.NOT_SEEN[n]
    if "u_s" not in free:
        not_measured["u_s"] = friction_law.NOT_SEEN["u_s"]

    law = friction_law.fit_law(bins, model["law_fixed"], start,
                               bound["lower_n"] if bound else None, free=free,
                               sensitivity=sens) if len(bins) else None
    if law is not None and f_break is not None:
        law = friction_law.with_measured(law, "f_s", f_break.stderr)
    if law is None:
        for n in friction_law.LAW_PARAMETERS:
            not_measured[n] = "too few friction-map bins (no force channel or no free motion)"
    else:
        own = []  # the law of each run's own bins: the spread over runs
        for r in recs:
            b = _pooled_bins([r])
            fit = friction_law.fit_law(b, model["law_fixed"], law["values"],
                                       bound["lower_n"] if bound else None,
                                       free=free) if len(b) else None
            if fit is not None:
                own.append(fit["values"])
        for n in friction_law.LAW_PARAMETERS:
            if n in not_measured or (n == "u_s" and n not in free):
                continue
            if n == "f_s" and f_break is not None:
                q[n] = f_break
                continue
            v, se = law["values"][n], law["stderr"][n]
            vals = [o[n] for o in own] or [v]
            q[n] = Quantity(v, se, float(np.percentile(vals, 16)), float(np.percentile(vals, 84)),
                            len(own), friction_law.LAW_UNITS[n])
    return {"bins": bins.to_dict("records"), "law": law, "stall_hold_bound": bound}
