"""What ``eer fit`` writes beside params.json from the force channel, and its fit-log lines.

``friction_map.csv``: the measured friction map (:mod:`pipeline.identify.friction_map`)
three times over, ``gains`` = ``raw`` (pressure readings as logged), ``end-stop`` (the
correction of identify.json: end-stop gains, offset, lag, m_p) and ``fit`` (params.json's
g_pa, g_pb and m_p). The direct identification itself (the former force_checks.json)
is ``eer identify``'s identify.json. Data analysis of every run given (fit and
held-out runs alike).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline import sensors
from pipeline.identify.end_stops import Geometry, offset_force_n
from pipeline.identify.friction_map import friction_map, write_friction_map
from pipeline.schema import FRICTION_MAP_FILE

#: Speeds at which the fit log compares the fitted curve with the map [m/s].
REPORT_SPEEDS = (0.05, 0.1, 0.2, 0.4)


def output_paths(params_path: str | Path) -> tuple[Path]:
    """``friction_map.csv`` beside ``params_path``."""
    return (Path(params_path).with_name(FRICTION_MAP_FILE),)


def _half_spread(summary: dict, key: str) -> float:
    return 0.5 * (summary[key]["p84"] - summary[key]["p16"])


def checks_correction(checks: dict) -> dict:
    """The end-stop correction of the friction map from :func:`end_stops.force_checks`:
    the pooled end-stop gains and zero offset, m_p (the runs' median) and the lag, with
    their uncertainties (the half 16-84 % spread of the runs' own gains, the force
    sensor's accuracy relative to the median stop force and the pooled fit's standard
    error, in quadrature). For a fit whose gains or friction are not all held at
    identify.json's values (its direct checks measure the fit runs alone)."""
    from pipeline.identify.identification import end_stop_correction

    s, pooled = checks["summary"], checks.get("pooled")
    src = pooled or {k: s[k]["median"] for k in ("g_pa", "g_pb", "stop_offset_n")}
    gains = {k: float(src[k]) for k in ("g_pa", "g_pb", "stop_offset_n")}
    gains.update({f"se_{g}": (pooled or {}).get(f"se_{g}", 0.0) for g in ("g_pa", "g_pb")})
    lag = checks.get("pressure_lag") or {}
    return end_stop_correction(
        gains,
        sensors.FORCE.accuracy / s["abs_force_n"]["median"],
        {g: _half_spread(s, g) for g in ("g_pa", "g_pb")},
        (float(s["m_p_kg"]["median"]), _half_spread(s, "m_p_kg")),
        {"lag_s": float(lag.get("lag_s", 0.0)), "se_lag_s": float(lag.get("se_lag_s", 0.0))},
    )


def corrections(ident: dict, doc: dict, geo: Geometry | None = None) -> dict[str, dict]:
    """The three pressure corrections of the map: ``raw`` (as logged), ``end-stop``
    (identify.json's ``correction``: the campaign's end-stop gains, offset, m_p and lag
    with their uncertainties) and ``fit`` (params.json ``doc``'s gains and m_p with their
    stderr; no offset unless the fit has zero offsets ``o_pa``, ``o_pb`` [Pa], which
    ``geo`` turns into a force, :func:`end_stops.offset_force_n`; no lag: the model's
    sensors have none). Without an end-stop correction only ``raw`` and ``fit``."""
    par = doc.get("parameters", {})

    def value(name, default=0.0):
        return float(par.get(name, {}).get("value", default))

    def stderr(name):
        se = par.get(name, {}).get("stderr")
        return float(se) if se is not None and math.isfinite(se) else 0.0

    out: dict[str, dict] = {"raw": {"m_p": value("m_p"), "se_m_p": stderr("m_p")}}
    if ident.get("correction"):
        out["end-stop"] = dict(ident["correction"])
        out["raw"] = {"m_p": out["end-stop"]["m_p"], "se_m_p": out["end-stop"]["se_m_p"]}
    out["fit"] = {
        "g_pa": value("g_pa"), "g_pb": value("g_pb"), "se_g_pa": stderr("g_pa"),
        "se_g_pb": stderr("g_pb"), "m_p": value("m_p"), "se_m_p": stderr("m_p"),
    }
    if geo is not None:
        out["fit"]["stop_offset_n"] = offset_force_n(
            geo, value("g_pa"), value("g_pb"), value("o_pa"), value("o_pb")
        )
    return out


def comparison_lines(doc: dict, ident: dict, fmap) -> list[str]:
    """Fit-log lines: the fitted or held values against the measured ones, the curve
    against the map."""
    par = doc.get("parameters", {})
    q = ident.get("quantities", {})
    lines = []
    for name, unit, scale in (("g_pa", "%", 100.0), ("g_pb", "%", 100.0), ("m_p", "kg", 1.0),
                              ("h_t", "W/(m^2 K)", 1.0)):
        if name in par and name in q:
            m = q[name]
            lines.append(
                f"{name}: params.json {scale * par[name]['value']:.4g} {unit} "
                f"({par[name].get('source', 'fit')}), measured {scale * m['value']:.4g} +- "
                f"{scale * m['stderr']:.2g} {unit} (runs 16-84 %: {scale * m['p16']:.4g} to "
                f"{scale * m['p84']:.4g})"
            )
    if "lag_s" in q:
        lag = q["lag_s"]
        lines.append(
            f"pressure sensors' lag behind the force sensor (settled end stops): "
            f"{1e3 * lag['value']:.3f} +- {1e3 * lag['stderr']:.3f} ms; the end-stop map is "
            "corrected for it"
        )
    if "load_mass_kg" in q:
        lm = q["load_mass_kg"]
        lines.append(f"load inertia from the force sensor: {lm['value']:.2f} +- "
                     f"{lm['stderr']:.2f} kg")
    curve = {round(r["v_m_s"], 6): r for r in doc.get("friction_curve", [])}
    for v in REPORT_SPEEDS:
        row = curve.get(round(v, 6))
        if row is None:
            continue
        band = f" [{row['lo_n']:.1f}, {row['hi_n']:.1f}]" if row.get("lo_n") is not None else ""
        meas = []
        for direction in ("extend", "retract"):
            sel = fmap[
                (fmap["gains"] == "end-stop")
                & (fmap["direction"] == direction)
                & np.isclose(fmap["v_m_s"], v)
            ]
            if len(sel):
                r = sel.iloc[0]
                meas.append(f"{direction} {r['force_n']:.1f} +- {r['sys_n']:.1f}")
        lines.append(
            f"friction at {v:g} m/s: params.json {row['force_n']:.1f} N{band}; map "
            f"(end-stop gains) {', '.join(meas) or 'no samples'} N"
        )
    return lines


def write_force_outputs(runs, doc: dict, params_path: str | Path, ident: dict,
                        log=None) -> None:
    """Write ``friction_map.csv`` beside ``params_path``: the map read raw, with the
    end-stop correction and with the fit's gains.

    Parameters
    ----------
    runs : list of Run
        The campaign's runs.
    doc : dict
        The params.json document just written (gains, m_p, friction curve).
    params_path : str or Path
        Where params.json is.
    ident : dict
        identify.json's document.
    log : callable or None
        Takes one line of the fit log.
    """
    ident = ident or {}
    corr = corrections(ident, doc, Geometry.of(runs[0].meta)) if ident.get("correction") else {}
    fmap = friction_map(runs if corr else [], corr)
    write_friction_map(output_paths(params_path)[0], fmap)
    for line in comparison_lines(doc, ident, fmap) if log else ():
        log(line)
